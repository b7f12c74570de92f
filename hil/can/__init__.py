"""The rig's CAN layer: DBC loading and rules, bus load, E2E packer and parser, bus factory.

Modules: `hil.can.database` (strict DBC load, rule checks, `load_bus`), `hil.can.busload`
(worst-case frame lengths and bus load), `hil.can.e2e` (AUTOSAR E2E profile 2 CRC),
`hil.can.packer` (`Packer`), `hil.can.parser` (`Parser`, `FrameResult`), `hil.can.bus`
(`BusConfig`, `open_bus`, `start_periodic`). See docs/can.md.

`codec_kernel` (the codec's fast path) is compiled with mypyc where the build could
(`hil.native`); this binds the compiled module only while it matches its source.
"""

from hil.native import use_checked

use_checked(__name__, "codec_kernel")
