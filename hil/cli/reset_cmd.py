"""``hil reset``: send the fault-reset request (``CTRL_RESET``, a press of the reset button).

The controller leaves a latched FAULT on a reset request once the fault's cause is gone
(`controller.states.transition`). A request is a press: a valid ``ResetRequest = 0`` and then
a valid 1 (the DBC: "the rising edge 0 -> 1"), so a stuck button or a panel that repeats its
last value never resets anything. Its parser hands a message's values over only after
``debounce`` (3) consecutive OK frames, so the press goes out as that many frames with 0 (the
button released), ``count`` with 1 (pressed) and one with 0 (released again), with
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
#: At most this many pressed frames: a reset is one press, and CTRL_RESET (ID 0x011) outranks
#: every valve command on the bus, so a long burst would be a flood.
MAX_COUNT = 10


def add_subparser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``hil reset``."""
    p = sub.add_parser(
        "reset",
        help="ask the controller to leave a latched FAULT (CTRL_RESET frame)",
        description="Press the reset button as the operator panel does: send CTRL_RESET on the "
        "valves bus of the configuration with ResetRequest 0 (3 frames, so the controller has "
        "the released button), then 1 (the press), then 0 again, and exit.",
    )
    p.add_argument("--config", metavar="TOML", required=True, help="node configuration file")
    p.add_argument(
        "--count",
        type=int,
        default=1,
        help=f"frames of the press (ResetRequest=1), 1..{MAX_COUNT} (default %(default)s)",
    )
    p.add_argument(
        "--interval",
        type=float,
        metavar="S",
        help="time between the frames, s (default: the DBC cycle time of CTRL_RESET)",
    )
    p.set_defaults(func=_run)


def press_sequence(count: int = 1) -> list[int]:
    """The ``ResetRequest`` values of one press: released (the debounce), pressed, released."""
    return [0] * DEBOUNCE + [1] * count + [0]


def send_reset(config: str, count: int = 1, interval_s: float | None = None) -> str:
    """Press the reset button once (`press_sequence`); returns what was done (one line)."""
    if not 1 <= count <= MAX_COUNT:
        raise ConfigError(f"--count: must be 1..{MAX_COUNT} (frames of the press), got {count}")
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
    sequence = press_sequence(count)
    try:
        for k, value in enumerate(sequence):
            if k:
                time.sleep(gap)
            msg = packer.pack("CTRL_RESET", {"ResetRequest": value}, time.monotonic_ns())
            try:
                bus.send(msg, timeout=0.1)
            except Exception as err:  # drivers raise CanError, OSError, ...
                raise BusError(f"cannot send CTRL_RESET on {cfg.buses.valves.name}: {err}") from err
    finally:
        close_all([bus])
    values = " ".join(map(str, sequence))
    return (
        f"pressed reset: sent {len(sequence)} CTRL_RESET frames (ResetRequest {values}) "
        f"on {cfg.buses.valves.name}"
    )


def _run(args: argparse.Namespace) -> int:
    print(send_reset(args.config, args.count, args.interval))
    return 0
