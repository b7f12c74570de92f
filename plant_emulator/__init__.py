"""The plant emulator: the rig's hydraulics and platform, the valve drivers and the node.

`rk4_kernel` is compiled with mypyc where the build could (`hil.native`); this binds the
compiled module only while it matches its source, the ``.py`` otherwise.
"""

from hil.native import use_checked

use_checked(__name__, "rk4_kernel")
