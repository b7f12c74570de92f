"""``hil log``: review MCAP logs (info, decode, export, plot, replay, dbc, recover,
check-controller).

Every command takes ``--json`` for machine-readable figures and ``--progress`` to force the
progress line on stderr (shown by default only on a terminal). A corrupt, truncated or foreign
file gives ``error: <one line>`` (`LogFileError`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

from hil.errors import LogFileError
from hil.logs.progress import Progress

if TYPE_CHECKING:
    import can

    from hil.logs.dbcs import FrameDecoder
    from hil.logs.export import VectorFormat
    from hil.logs.reader import LogFile

_Sub: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"


def add_subparser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``hil log`` and its subcommands."""
    p = sub.add_parser(
        "log",
        help="review MCAP logs (info, decode, export, plot, replay, dbc, recover, "
        "check-controller)",
    )
    cmds = p.add_subparsers(title="log commands", metavar="LOGCMD", parser_class=type(p))
    cmds.required = True
    for add in (
        _add_info,
        _add_decode,
        _add_export,
        _add_plot,
        _add_replay,
        _add_dbc,
        _add_recover,
        _add_check_controller,
    ):
        add(cmds)


def _seconds_after(text: str) -> float:
    """``--after``: a finite time >= 0 s."""
    v = float(text)
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite time >= 0 s, got {text}")
    return v


def _speed(text: str) -> float:
    """``--speed``: a time scale within 1e-3..1e3."""
    v = float(text)
    if not 1e-3 <= v <= 1e3:
        raise argparse.ArgumentTypeError(f"must be 0.001..1000, got {text}")
    return v


def _not_the_input(out: str | None, src: str, flag: str) -> None:
    """Refuse an output path that is the input log (it would be truncated before reading)."""
    if out is None:
        return
    if not out:
        raise LogFileError(f"{flag}: empty path")
    same = Path(out).resolve() == Path(src).resolve()
    with contextlib.suppress(OSError):
        same = same or os.path.samefile(out, src)
    if same:
        raise LogFileError(f"{flag}: {out} is the input log {src}; give another file")


def _known_buses(log: LogFile, names: list[str] | None, flag: str) -> None:
    """Refuse bus names the log has no frames of (it gave 'sent 0 frames' and exit 0)."""
    if not names:
        return
    from hil.logs.schemas import frame_topic_bus

    known = sorted(b for t in log.frame_topics() if (b := frame_topic_bus(t)) is not None)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise LogFileError(
            f"{flag}: no frames of bus {', '.join(unknown)} in {log.path} "
            f"(buses: {', '.join(known) or 'none'})"
        )


def _common(p: argparse.ArgumentParser, dbc: bool = False) -> None:
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument(
        "--progress", action="store_true", help="show progress on stderr even when not a tty"
    )
    if dbc:
        p.add_argument(
            "--dbc",
            action="append",
            default=[],
            metavar="[BUS=]DBC",
            help="DBC file to decode with: BUS=FILE replaces the attached DBC of that bus "
            "(the others keep theirs), FILE alone replaces all; default: the DBC files "
            "attached to the log",
        )


def _progress(args: argparse.Namespace, label: str, total: int) -> Progress:
    return Progress(label, total, enabled=True if args.progress else None)


def _decoder(args: argparse.Namespace, log: LogFile) -> FrameDecoder:
    """The attached DBCs, with ``--dbc`` over them (`hil.logs.dbcs.overlay_dbc_args`)."""
    from hil.logs.dbcs import decoder_from_attachments, overlay_dbc_args
    from hil.logs.schemas import frame_topic_bus

    if args.dbc:
        buses = [b for t in log.frame_topics() if (b := frame_topic_bus(t)) is not None]
        return overlay_dbc_args(args.dbc, log.attachments(), buses)
    return decoder_from_attachments(log.attachments())


def _print(args: argparse.Namespace, figures: Any, text: Callable[[], str]) -> None:
    print(json.dumps(figures, indent=2) if args.json else text())


# ---------------------------------------------------------------- info
def _add_info(cmds: _Sub) -> None:
    p = cmds.add_parser("info", help="duration, topics, frame rates vs DBC, events, tracking")
    p.add_argument("file", metavar="FILE", help="MCAP log")
    p.add_argument(
        "--after",
        type=_seconds_after,
        default=0.0,
        metavar="S",
        help="tracking error only from S seconds after the first message on [s]",
    )
    _common(p, dbc=True)
    p.set_defaults(func=_run_info)


def _run_info(args: argparse.Namespace) -> int:
    from hil.logs.info import format_summary, summarize
    from hil.logs.reader import open_log

    with open_log(args.file) as log:
        prog = _progress(args, "info", log.message_count)
        decoder = _decoder(args, log) if args.dbc else None
        figures = summarize(log, decoder=decoder, after_s=args.after, tick=prog)
        prog.done()
    _print(args, figures, lambda: format_summary(figures))
    return 0


# ---------------------------------------------------------------- decode
def _add_decode(cmds: _Sub) -> None:
    p = cmds.add_parser("decode", help="decode the raw frames again (JSON lines); --compare")
    p.add_argument("file", metavar="FILE", help="MCAP log")
    p.add_argument("--out", metavar="JSONL", help="write the JSON lines here (default stdout)")
    p.add_argument(
        "--compare",
        action="store_true",
        help="check the re-decoded signals equal the logged /decoded topics (exit 1 if not)",
    )
    _common(p, dbc=True)
    p.set_defaults(func=_run_decode)


def _run_decode(args: argparse.Namespace) -> int:
    from hil.logs.decode import compare, decode_log
    from hil.logs.reader import open_log

    _not_the_input(args.out, args.file, "--out")
    with open_log(args.file) as log:
        decoder = _decoder(args, log)
        prog = _progress(args, "decode", log.count(log.frame_topics()))
        if args.compare:
            result = compare(log, decoder, tick=prog)
            prog.done()
            d = result.as_dict()
            _print(args, d, lambda: _format_compare(d))
            return 0 if result.ok else 1
        counts: dict[str, int] = {}
        errors = 0
        out = open(args.out, "w") if args.out else sys.stdout  # noqa: SIM115
        try:
            for rec in decode_log(log, decoder, tick=prog):
                out.write(json.dumps(rec) + "\n")
                if "error" in rec:
                    errors += 1
                else:
                    counts[rec["message"]] = counts.get(rec["message"], 0) + 1
        finally:
            if args.out:
                out.close()
        prog.done()
    if args.out:
        figures = {"out": args.out, "decode_errors": errors, "messages": counts}
        _print(args, figures, lambda: _format_counts(figures))
    return 0


def _format_compare(d: dict[str, Any]) -> str:
    lines = [
        f"{'message':20s} {'logged':>8s} {'redecoded':>9s} {'matched':>8s} "
        f"{'mismatch':>8s} {'no frame':>8s} {'not logged':>10s}"
    ]
    for name, m in d["messages"].items():
        if not m["logged"] and not m["redecoded"]:
            continue
        lines.append(
            f"{name:20s} {m['logged']:>8d} {m['redecoded']:>9d} {m['matched']:>8d} "
            f"{m['mismatched']:>8d} {m['unmatched_logged']:>8d} {m['not_logged']:>10d}"
        )
    lines.append(f"decode errors: {d['decode_errors']}")
    if d["first_mismatch"]:
        lines.append(f"first mismatch: {json.dumps(d['first_mismatch'])}")
    lines.append("OK: logged decoded topics equal the re-decoded frames" if d["ok"] else "MISMATCH")
    return "\n".join(lines)


def _format_counts(figures: dict[str, Any]) -> str:
    lines = [f"{n:24s} {c:>10d}" for n, c in sorted(figures["messages"].items())]
    lines.append(f"decode errors: {figures['decode_errors']}; written to {figures['out']}")
    return "\n".join(lines)


# ---------------------------------------------------------------- export
def _add_export(cmds: _Sub) -> None:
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
    p.set_defaults(func=_run_export)


def _run_export(args: argparse.Namespace) -> int:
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
    for flag in ("csv", "candump", "asc", "blf"):
        _not_the_input(getattr(args, flag), args.file, f"--{flag}")
    if args.csv is not None and args.dbc:
        raise LogFileError(
            "--dbc: export --csv writes the decoded topics as the run logged them; to decode "
            "with another DBC use `hil log decode --dbc BUS=FILE`"
        )
    if args.csv is None and args.dbc:
        raise LogFileError("--dbc: --candump/--asc/--blf write the raw frames, no DBC is used")
    if args.channel and vector is None:
        raise LogFileError("--channel: only for --asc or --blf (candump names the bus)")
    given = parse_channel_args(args.channel)
    with open_log(args.file) as log:
        if args.csv is not None:
            prog = _progress(args, "export", log.message_count)
            counts = export_csv(log, args.csv, decoder=_decoder(args, log), tick=prog)
            figures: dict[str, Any] = {"dir": args.csv, "files": counts}
        elif vector is not None:
            _known_buses(log, args.bus, "--bus")
            _known_buses(log, list(given), "--channel")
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


def _frame_count(log: LogFile, buses: list[str] | None) -> int:
    """Raw frames of ``buses`` (all if None), for the progress line."""
    from hil.logs.schemas import frame_topic

    topics = log.frame_topics() if buses is None else [frame_topic(b) for b in buses]
    return log.count(topics)


def _format_export(figures: dict[str, Any]) -> str:
    if "files" in figures:
        rows = [f"{n:40s} {c:>10d} rows" for n, c in figures["files"].items()]
        return "\n".join([f"wrote {len(rows)} CSV files to {figures['dir']}:", *rows])
    if "channels" in figures:
        mapping = ", ".join(
            f"{b} -> channel {n} ({figures['frames'][b]} frames)"
            for b, n in figures["channels"].items()
        )
        return (
            f"wrote {figures['total']} frames to {figures['out']} "
            f"({figures['format'].upper()}): {mapping}"
        )
    return f"wrote {figures['frames']} frames to {figures['out']}"


# ---------------------------------------------------------------- plot
def _add_plot(cmds: _Sub) -> None:
    p = cmds.add_parser("plot", help="tracking/error per leg (Figs. 7/8), spool, pressures, timing")
    p.add_argument("file", metavar="FILE", help="MCAP log")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for the PNG files")
    _common(p)
    p.set_defaults(func=_run_plot)


def _run_plot(args: argparse.Namespace) -> int:
    from hil.logs.plots import plot_log
    from hil.logs.reader import open_log

    with open_log(args.file) as log:
        prog = _progress(args, "plot", log.message_count)
        paths = plot_log(log, args.out, tick=prog)
        prog.done()
    figures = {"files": [str(p) for p in paths]}
    _print(args, figures, lambda: "\n".join(figures["files"]))
    return 0


# ---------------------------------------------------------------- replay
def _add_replay(cmds: _Sub) -> None:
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
    p.set_defaults(func=_run_replay)


def _run_replay(args: argparse.Namespace) -> int:
    from hil.logs.reader import open_log, with_progress
    from hil.logs.replay import open_bus, open_buses, parse_bus_args, replay_buses
    from hil.logs.schemas import frame_topic_bus

    dest = parse_bus_args(args.bus)
    with open_log(args.file) as log:
        _known_buses(log, args.source, "--source")
        if isinstance(dest, dict):
            _known_buses(log, list(dest), "--bus")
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
    figures = report.as_dict()
    _print(args, figures, lambda: _format_replay(figures))
    return 0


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


# ---------------------------------------------------------------- dbc
def _add_dbc(cmds: _Sub) -> None:
    p = cmds.add_parser("dbc", help="list the DBC files a log carries, or extract them (--out DIR)")
    p.add_argument("file", metavar="FILE", help="MCAP log")
    p.add_argument(
        "--out",
        metavar="DIR",
        help="write each DBC as DIR/<bus>.dbc, byte for byte (DIR is created if missing)",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing files in DIR")
    _common(p)
    p.set_defaults(func=_run_dbc)


def _run_dbc(args: argparse.Namespace) -> int:
    from hil.logs.dbcs import attached_dbcs, extract_dbcs
    from hil.logs.reader import open_log

    if args.force and args.out is None:
        raise LogFileError("--force: only with --out DIR")
    if args.out is not None and not args.out:
        raise LogFileError("--out: empty path")
    with open_log(args.file) as log:
        dbcs = attached_dbcs(log.attachments())
    if not dbcs:
        raise LogFileError(f"{args.file}: no DBC attached to the log")
    rows = [d.as_dict() for d in dbcs]
    if args.out is None:
        figures: dict[str, Any] = {"dbcs": rows}
        _print(args, figures, lambda: _format_dbcs(rows))
        return 0
    for d in dbcs:
        _not_the_input(str(Path(args.out) / d.file), args.file, "--out")
    paths = extract_dbcs(dbcs, args.out, force=args.force)
    for row, path in zip(rows, paths, strict=True):
        row["path"] = str(path)
    figures = {"dir": args.out, "dbcs": rows}
    _print(
        args,
        figures,
        lambda: "\n".join(
            f"wrote {r['path']} ({r['size']} bytes, sha256 {r['sha256']})" for r in rows
        ),
    )
    return 0


def _format_dbcs(rows: list[dict[str, Any]]) -> str:
    width = max(len(r["name"]) for r in rows)
    lines = [f"{'bus':10s} {'name':{width}s} {'bytes':>8s}  sha256"]
    lines += [
        f"{r['bus'] or '(all)':10s} {r['name']:{width}s} {r['size']:>8d}  {r['sha256']}"
        for r in rows
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------- recover
def _add_recover(cmds: _Sub) -> None:
    p = cmds.add_parser("recover", help="rebuild a readable log from a truncated one")
    p.add_argument("infile", metavar="IN", help="truncated MCAP log")
    p.add_argument("outfile", metavar="OUT", help="rebuilt MCAP log")
    _common(p)
    p.set_defaults(func=_run_recover)


def _run_recover(args: argparse.Namespace) -> int:
    import os

    from hil.logs.recover import recover

    prog = _progress(args, "recover", os.path.getsize(args.infile))
    report = recover(args.infile, args.outfile, tick=prog)
    prog.done()
    d = report.as_dict()

    def text() -> str:
        span = (
            f", {(d['last_ns'] - d['first_ns']) / 1e9:.3f} s"
            if d["first_ns"] is not None and d["last_ns"] is not None
            else ""
        )
        state = "complete file" if d["complete"] else "truncated file"
        return (
            f"{state}: kept {d['messages']} messages in {d['chunks']} chunks{span}, "
            f"{d['bad_chunks']} bad chunks skipped, {d['orphan_messages']} orphan messages, "
            f"read {d['bytes_read']} of {d['bytes_total']} bytes -> {args.outfile}"
        )

    _print(args, d, text)
    return 0


# ---------------------------------------------------------------- check-controller
def _add_check_controller(cmds: _Sub) -> None:
    p = cmds.add_parser(
        "check-controller",
        help="replay a controller log's inputs through the current controller and compare",
    )
    p.add_argument("file", metavar="FILE", help="a controller log (controller.mcap)")
    p.add_argument(
        "--tolerance",
        type=float,
        default=0.0,
        metavar="PCT",
        help="allowed spool setpoint difference, %% of the stroke (default 0: bytes equal)",
    )
    _common(p)
    p.set_defaults(func=_run_check_controller)


def _run_check_controller(args: argparse.Namespace) -> int:
    from hil.errors import LogFileError
    from hil.logs.process_replay import check_controller
    from hil.logs.reader import open_log

    if not args.tolerance >= 0:
        raise LogFileError(f"--tolerance: must be >= 0 %, got {args.tolerance:g}")
    with open_log(args.file) as log:
        prog = _progress(args, "replay", log.count(log.frame_topics()))
        report = check_controller(log, tolerance_pct=args.tolerance, progress=prog)
        prog.done()
    figures = report.as_dict()

    def text() -> str:
        lines = [
            f"check-controller {args.file}: {'PASS' if report.ok else 'FAIL'}",
            f"  cycles replayed {report.cycles}, frames compared {report.frames}, "
            f"identical {report.identical}, max spool difference "
            f"{report.max_spool_diff_pct:.4g} % (tolerance {report.tolerance_pct:g} %)",
        ]
        for m in report.mismatches[:10]:
            lines.append(f"  t={m.t_s:.3f} s {m.message}: recorded {m.recorded}, now {m.replayed}")
        if len(report.mismatches) > 10:
            lines.append(f"  ... {len(report.mismatches) - 10} more mismatches")
        return "\n".join(lines)

    _print(args, figures, text)
    return 0 if report.ok else 1
