"""``hil log replay``: send a log's recorded frames at their timing, on one bus or each
recorded bus on its own (`hil.logs.replay`)."""

from __future__ import annotations

import argparse
import contextlib
from typing import TYPE_CHECKING, Any

from hil.cli.log_cmd import LogCommands, _common, _frame_count, _known_buses, _print, _progress
from hil.errors import LogFileError

if TYPE_CHECKING:
    import can


def add_subparser(cmds: LogCommands) -> None:
    """Register ``hil log replay``."""
    p = cmds.add_parser(
        "replay",
        help="send the recorded frames at their timing, on one bus or each bus on its own",
    )
    p.add_argument("file", metavar="FILE", help="MCAP log")
    p.add_argument(
        "--bus",
        required=True,
        action="append",
        metavar="[BUS=]CHANNEL",
        help="destination: CHANNEL (e.g. vcan0) for every frame, or BUS=CHANNEL (repeatable) "
        "to send each recorded bus to its own channel (frames of a bus without one are "
        "not sent)",
    )
    p.add_argument(
        "--interface",
        default="socketcan",
        choices=("socketcan", "virtual"),
        help="python-can interface of the destination (default socketcan)",
    )
    p.add_argument(
        "--direction",
        default="both",
        choices=("tx", "rx", "both"),
        help="only the frames the logging node sent (tx, e.g. to stand in for the "
        "controller with a controller log) or received (rx); default both",
    )
    p.add_argument(
        "--speed",
        type=_speed,
        default=1.0,
        metavar="X",
        help="time scale, 0.001..1000 (2 = twice as fast; default %(default)s)",
    )
    p.add_argument(
        "--source", action="append", metavar="BUS", help="only frames recorded on this bus"
    )
    p.add_argument("--error-frames", action="store_true", help="also send error frames")
    _common(p)
    p.set_defaults(func=_run)


def _speed(text: str) -> float:
    """``--speed``: a time scale within 1e-3..1e3."""
    v = float(text)
    if not 1e-3 <= v <= 1e3:
        raise argparse.ArgumentTypeError(f"must be 0.001..1000, got {text}")
    return v


def _run(args: argparse.Namespace) -> int:
    from hil.logs.reader import open_log, with_progress
    from hil.logs.replay import open_bus, open_buses, parse_bus_args, replay_buses
    from hil.logs.schemas import frame_topic_bus

    dest = parse_bus_args(args.bus)
    with open_log(args.file) as log:
        _known_buses(log, args.source, "--source")
        if isinstance(dest, dict):
            _known_buses(log, list(dest), "--bus")
            _mapped_sources(args.source, dest)
        prog = _progress(args, "replay", _frame_count(log, args.source))
        frames = with_progress(log.frames(args.source), prog, every=256)
        with contextlib.ExitStack() as stack:
            if isinstance(dest, dict):
                routes: can.BusABC | dict[str, can.BusABC] = open_buses(dest, args.interface, stack)
                labels = dest
            else:
                routes = stack.enter_context(open_bus(dest, args.interface))
                names = (frame_topic_bus(t) for t in log.frame_topics())
                labels = {b: dest for b in names if b is not None}
            report = replay_buses(
                frames,
                routes,
                speed=args.speed,
                error_frames=args.error_frames,
                direction=args.direction,
                channels=labels,
            )
        prog.done()
    why = report.nothing_sent("mapped buses" if isinstance(dest, dict) else "replayed buses")
    if why is not None:
        raise LogFileError(f"nothing to replay: {why}")
    figures = report.as_dict()
    _print(args, figures, lambda: _format_replay(figures))
    return 0


def _mapped_sources(sources: list[str] | None, dest: dict[str, str]) -> None:
    """Refuse a ``--source`` bus without a ``--bus BUS=CHANNEL`` (none of it would be sent)."""
    unmapped = [b for b in sources or [] if b not in dest]
    if unmapped:
        raise LogFileError(
            f"--source {', '.join(unmapped)}: no --bus {unmapped[0]}=CHANNEL to send it to "
            f"(mapped: {', '.join(dest)})"
        )


def _format_replay(d: dict[str, Any]) -> str:
    lines = [
        f"sent {d['sent']} frames ({d['skipped']} error frames skipped), "
        f"max lateness {d['max_late_s'] * 1e3:.3g} ms"
    ]
    other = "rx" if d["direction"] == "tx" else "tx"
    for name, b in d["buses"].items():
        if b["channel"] is None:
            lines.append(f"  {name}: {b['unmapped']} frames not sent (no --bus {name}=CHANNEL)")
            continue
        parts = [f"  {name} -> {b['channel']}: sent {b['sent']}"]
        if b["other_direction"]:
            parts.append(f"{b['other_direction']} {other} frames left out (--direction)")
        if b["error_frames"]:
            parts.append(f"{b['error_frames']} error frames skipped")
        lines.append(", ".join(parts))
    return "\n".join(lines)
