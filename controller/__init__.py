"""The LQR tracking controller: the paper's law (`law`), its safety supervisor and the node.

`law_kernel` is compiled with mypyc where the build could (`hil.native`); this binds the
compiled module only while it matches its source, the ``.py`` otherwise.
"""

from hil.native import use_checked

use_checked(__name__, "law_kernel")
