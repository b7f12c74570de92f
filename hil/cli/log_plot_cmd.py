"""``hil log plot``: PNG figures of a log (tracking and error per leg as the paper's Figs. 7/8,
spool, pressures, loop timing)."""

from __future__ import annotations

import argparse

from hil.cli.log_cmd import LogCommands, _common, _output_dir, _print, _progress


def add_subparser(cmds: LogCommands) -> None:
    """Register ``hil log plot``."""
    p = cmds.add_parser("plot", help="tracking/error per leg (Figs. 7/8), spool, pressures, timing")
    p.add_argument("file", metavar="FILE", help="MCAP log")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for the PNG files")
    _common(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from hil.logs.plots import plot_log
    from hil.logs.reader import open_log

    _output_dir(args.out, args.file, "--out", "*.png")
    with open_log(args.file) as log:
        prog = _progress(args, "plot", log.message_count)
        paths = plot_log(log, args.out, tick=prog)
        prog.done()
    figures = {"files": [str(p) for p in paths]}
    _print(args, figures, lambda: "\n".join(figures["files"]))
    return 0
