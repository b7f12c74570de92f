"""``hil log recover``: rebuild a readable MCAP log from a truncated one (`hil.logs.recover`)."""

from __future__ import annotations

import argparse
import os

from hil.cli.log_cmd import LogCommands, _common, _output_file, _print, _progress


def add_subparser(cmds: LogCommands) -> None:
    """Register ``hil log recover``."""
    p = cmds.add_parser("recover", help="rebuild a readable log from a truncated one")
    p.add_argument("infile", metavar="IN", help="truncated MCAP log")
    p.add_argument("outfile", metavar="OUT", help="rebuilt MCAP log")
    _common(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from hil.logs.recover import recover

    _output_file(args.outfile, args.infile, "OUT")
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
