"""``hil reset``: send the fault-reset request (``CTRL_RESET``, ``ResetRequest = 1``).

The controller leaves a latched FAULT on a valid reset request once the fault's cause is gone
(`controller.states.transition`). Its parser hands a message's values over only after
``debounce`` (3) consecutive OK frames, so the request is sent as that many frames with
consecutive alive counters, one ``CTRL_RESET`` cycle time (DBC ``GenMsgCycleTime``) apart.
"""

from __future__ import annotations

import argparse
import time

from hil.can.bus import open_bus
from hil.can.database import frame_spec, load_bus
from hil.can.packer import Packer
from hil.errors import BusError, ConfigError
from hil.nodeconfig import load_node_config
from hil.runtime.loop import close_all

#: Consecutive OK frames the controller's parser needs (`hil.can.parser.Parser` debounce).
DEBOUNCE = 3
#: At most this many frames: a reset is one press, and CTRL_RESET (ID 0x011) outranks every
#: valve command on the bus, so a long burst would be a flood.
MAX_COUNT = 10


def add_subparser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``hil reset``."""
    p = sub.add_parser(
        "reset",
        help="ask the controller to leave a latched FAULT (CTRL_RESET frame)",
        description="Send CTRL_RESET with ResetRequest=1 on the valves bus of the "
        "configuration, as the operator panel does, then exit.",
    )
    p.add_argument("--config", metavar="TOML", required=True, help="node configuration file")
    p.add_argument(
        "--count",
        type=int,
        default=DEBOUNCE,
        help=f"frames to send, {DEBOUNCE}..{MAX_COUNT} (default %(default)s: the controller's "
        "debounce; fewer would never reach it)",
    )
    p.add_argument(
        "--interval",
        type=float,
        metavar="S",
        help="time between the frames, s (default: the DBC cycle time of CTRL_RESET)",
    )
    p.set_defaults(func=_run)


def send_reset(config: str, count: int = DEBOUNCE, interval_s: float | None = None) -> str:
    """Send ``count`` CTRL_RESET frames with ResetRequest=1; returns what was done (one line)."""
    if not DEBOUNCE <= count <= MAX_COUNT:
        raise ConfigError(
            f"--count: must be {DEBOUNCE}..{MAX_COUNT} (the controller needs {DEBOUNCE} "
            f"consecutive frames), got {count}"
        )
    cfg = load_node_config(config)
    db = load_bus("valves")
    spec = frame_spec(db, db.get_message_by_name("CTRL_RESET"))
    gap = interval_s if interval_s is not None else (spec.cycle_time_s or 0.1)
    if not 0 <= gap < 2.5 * (spec.cycle_time_s or 0.1):
        raise ConfigError(
            f"--interval: must be in [0, {2.5 * (spec.cycle_time_s or 0.1):g}) s "
            f"(the controller's CTRL_RESET timeout), got {gap:g}"
        )
    packer = Packer(db, fd=cfg.buses.valves.fd)
    bus = open_bus(cfg.buses.valves, ())
    try:
        for k in range(count):
            if k:
                time.sleep(gap)
            msg = packer.pack("CTRL_RESET", {"ResetRequest": 1}, time.monotonic_ns())
            try:
                bus.send(msg, timeout=0.1)
            except Exception as err:  # drivers raise CanError, OSError, ...
                raise BusError(f"cannot send CTRL_RESET on {cfg.buses.valves.name}: {err}") from err
    finally:
        close_all([bus])
    return f"sent {count} CTRL_RESET frame(s) with ResetRequest=1 on {cfg.buses.valves.name}"


def _run(args: argparse.Namespace) -> int:
    print(send_reset(args.config, args.count, args.interval))
    return 0
