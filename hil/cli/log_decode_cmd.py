"""``hil log decode``: the raw frames decoded again as JSON lines, or ``--compare``d with the
logged ``/decoded`` topics."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from hil.cli.log_cmd import LogCommands, _common, _decoder, _output_file, _print, _progress
from hil.errors import LogFileError


def add_subparser(cmds: LogCommands) -> None:
    """Register ``hil log decode``."""
    p = cmds.add_parser("decode", help="decode the raw frames again (JSON lines); --compare")
    p.add_argument("file", metavar="FILE", help="MCAP log")
    p.add_argument("--out", metavar="JSONL", help="write the JSON lines here (default stdout)")
    p.add_argument(
        "--compare",
        action="store_true",
        help="check the re-decoded signals equal the logged /decoded topics (exit 1 if not)",
    )
    _common(p, dbc=True)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from hil.logs.decode import compare, decode_log
    from hil.logs.reader import open_log

    if args.compare and args.out:
        raise LogFileError("--out: --compare writes no JSON lines, only its verdict")
    _output_file(args.out, args.file, "--out")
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
