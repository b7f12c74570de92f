"""``hil log export``: the JSON topics as CSV files, the raw frames as ``candump -L``, Vector
ASC or BLF (one channel per bus)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from hil.cli.log_cmd import (
    LogCommands,
    _common,
    _decoder,
    _frame_count,
    _known_buses,
    _output_dir,
    _output_file,
    _print,
    _progress,
)
from hil.errors import LogFileError

if TYPE_CHECKING:
    from hil.logs.export import VectorFormat
    from hil.logs.reader import LogFile


def add_subparser(cmds: LogCommands) -> None:
    """Register ``hil log export``."""
    p = cmds.add_parser(
        "export",
        help="JSON topics as CSV (--csv DIR), raw frames as candump -L, Vector ASC or BLF",
    )
    p.add_argument("file", metavar="FILE", help="MCAP log")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--csv", metavar="DIR", help="one CSV per decoded message / JSON topic")
    what.add_argument("--candump", metavar="OUT.log", help="raw frames in candump -L format")
    what.add_argument(
        "--asc",
        metavar="OUT.asc",
        help="raw frames as Vector ASC (CANalyzer/CANoe), one channel per bus",
    )
    what.add_argument(
        "--blf",
        metavar="OUT.blf",
        help="raw frames as Vector BLF (CANalyzer/CANoe), one channel per bus",
    )
    p.add_argument(
        "--bus",
        action="append",
        metavar="BUS",
        help="candump/asc/blf: only this bus (repeatable; default all)",
    )
    p.add_argument(
        "--channel",
        action="append",
        default=[],
        metavar="BUS=N",
        help="asc/blf: put BUS on channel N, 1..255 (repeatable); the other buses get 1, 2, "
        "... in the order of the run's bus table (sorted names without one), skipping N",
    )
    _common(p, dbc=True)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from hil.logs.export import (
        bus_order,
        channel_map,
        export_candump,
        export_csv,
        export_vector,
        parse_channel_args,
    )
    from hil.logs.reader import open_log

    vector: VectorFormat | None = (
        "asc" if args.asc is not None else "blf" if args.blf is not None else None
    )
    _output_dir(args.csv, args.file, "--csv", "*.csv")
    for flag in ("candump", "asc", "blf"):
        _output_file(getattr(args, flag), args.file, f"--{flag}")
    if args.csv is not None and args.bus:
        raise LogFileError(
            "--bus: export --csv writes every topic (a decoded message's CSV is its bus's); "
            "--bus picks the buses of --candump/--asc/--blf"
        )
    if args.csv is None and args.dbc:
        raise LogFileError("--dbc: --candump/--asc/--blf write the raw frames, no DBC is used")
    if args.channel and vector is None:
        raise LogFileError("--channel: only for --asc or --blf (candump names the bus)")
    given = parse_channel_args(args.channel)
    with open_log(args.file) as log:
        if args.csv is not None and args.dbc and _has_decoded(log):
            raise LogFileError(
                "--dbc: this log has decoded topics, which export --csv writes as the run "
                "logged them; to decode with another DBC use `hil log decode --dbc BUS=FILE`"
            )
        if args.csv is not None:
            prog = _progress(args, "export", log.message_count)
            counts = export_csv(log, args.csv, decoder=_decoder(args, log), tick=prog)
            figures: dict[str, Any] = {"dir": args.csv, "files": counts}
        elif vector is not None:
            _known_buses(log, args.bus, "--bus")
            _known_buses(log, list(given), "--channel")
            _exported_channels(args.channel, given, args.bus)
            channels = channel_map(bus_order(log), given)
            prog = _progress(args, "export", _frame_count(log, args.bus))
            out = args.asc if vector == "asc" else args.blf
            figures = export_vector(
                log, out, vector, channels=channels, buses=args.bus, tick=prog
            ).as_dict()
        else:
            _known_buses(log, args.bus, "--bus")
            prog = _progress(args, "export", _frame_count(log, args.bus))
            n = export_candump(log, args.candump, buses=args.bus, tick=prog)
            figures = {"out": args.candump, "frames": n}
        prog.done()
    _print(args, figures, lambda: _format_export(figures))
    return 0


def _has_decoded(log: LogFile) -> bool:
    """The log holds ``/decoded/...`` topics (then export --csv writes those, no DBC used)."""
    from hil.logs.schemas import DECODED_PREFIX

    return any(t.topic.startswith(DECODED_PREFIX) for t in log.topics())


def _exported_channels(specs: list[str], given: dict[str, int], buses: list[str] | None) -> None:
    """Refuse a ``--channel`` for a bus that ``--bus`` leaves out (it was silently ignored)."""
    if buses is None:
        return
    for spec, bus in zip(specs, given, strict=True):
        if bus not in buses:
            raise LogFileError(
                f"--channel {spec}: bus {bus} is not exported (--bus {' '.join(buses)})"
            )


def _format_export(figures: dict[str, Any]) -> str:
    if "files" in figures:
        rows = [f"{n:40s} {c:>10d} rows" for n, c in figures["files"].items()]
        return "\n".join([f"wrote {len(rows)} CSV files to {figures['dir']}:", *rows])
    if "channels" in figures:
        mapping = ", ".join(
            f"{b} -> channel {n} ({figures['frames'][b]} frames)"
            for b, n in figures["channels"].items()
        )
        start = "" if figures["start_utc"] is None else f"; t = 0 is {figures['start_utc']}"
        return (
            f"wrote {figures['total']} frames to {figures['out']} "
            f"({figures['format'].upper()}): {mapping}{start}"
        )
    return f"wrote {figures['frames']} frames to {figures['out']}"
