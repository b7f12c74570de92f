"""``hil log dbc``: list the DBC files a log carries, or write them out (``--out DIR``)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from hil.cli.log_cmd import LogCommands, _common, _not_the_input, _output_dir, _print
from hil.errors import LogFileError


def add_subparser(cmds: LogCommands) -> None:
    """Register ``hil log dbc``."""
    p = cmds.add_parser("dbc", help="list the DBC files a log carries, or extract them (--out DIR)")
    p.add_argument("file", metavar="FILE", help="MCAP log")
    p.add_argument(
        "--out",
        metavar="DIR",
        help="write each DBC as DIR/<bus>.dbc, byte for byte (DIR is created if missing)",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing files in DIR")
    _common(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from hil.logs.dbcs import attached_dbcs, extract_dbcs
    from hil.logs.reader import open_log

    if args.force and args.out is None:
        raise LogFileError("--force: only with --out DIR")
    _output_dir(args.out, args.file, "--out", "*.dbc")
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
