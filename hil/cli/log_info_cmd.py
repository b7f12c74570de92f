"""``hil log info``: duration, topics, frame rates against the DBC, events, tracking error."""

from __future__ import annotations

import argparse
import math

from hil.cli.log_cmd import LogCommands, _common, _decoder, _print, _progress


def add_subparser(cmds: LogCommands) -> None:
    """Register ``hil log info``."""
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
    p.set_defaults(func=_run)


def _seconds_after(text: str) -> float:
    """``--after``: a finite time >= 0 s."""
    v = float(text)
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite time >= 0 s, got {text}")
    return v


def _run(args: argparse.Namespace) -> int:
    from hil.logs.info import format_summary, summarize
    from hil.logs.reader import open_log

    with open_log(args.file) as log:
        prog = _progress(args, "info", log.message_count)
        decoder = _decoder(args, log) if args.dbc else None
        figures = summarize(log, decoder=decoder, after_s=args.after, tick=prog)
        prog.done()
    _print(args, figures, lambda: format_summary(figures))
    return 0
