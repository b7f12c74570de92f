"""``hil rig``: show the rig parameters in force (shipped values overlaid by ``--rig``), each
with its SI unit, the paper's symbol, its plausible range and its source."""

from __future__ import annotations

import argparse
import json

from hil.config import describe, load_rig


def add_subparser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``hil rig``."""
    p = sub.add_parser(
        "rig", help="show the rig parameters (SI units, symbol, plausible range, source)"
    )
    p.add_argument("--rig", metavar="TOML", help="rig file overlaid on the shipped parameters")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    rows = describe(load_rig(args.rig))
    if args.json:
        keys = ("key", "symbol", "value", "unit", "source", "plausible")
        print(json.dumps([dict(zip(keys, r, strict=True)) for r in rows], indent=2))
        return 0
    for key, symbol, value, unit, source, plausible in rows:
        span = f"{plausible[0]} .. {plausible[1]}" if plausible else "-"
        print(f"{key:30s} {symbol:10s} {value:<12.6g} {unit:12s} {span:26s} {source}")
    return 0
