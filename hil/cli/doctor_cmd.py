"""``hil doctor``: preflight of a deployment (config, DBCs, buses, devices, log, real time)."""

from __future__ import annotations

import argparse
import json

from hil.doctor import DEFAULT_MIN_FREE_BYTES, run_doctor
from hil.errors import ConfigError

_MARK = {"pass": "PASS", "fail": "FAIL", "warn": "WARN", "skip": "SKIP"}


def add_subparser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``hil doctor``."""
    p = sub.add_parser(
        "doctor",
        help="preflight a node configuration: buses, devices, log folder, real time",
        description="Check everything the controller node needs before it starts: the config "
        "and rig files, the DBC files, each bus (SocketCAN: up, bit rate), every device heard "
        "with valid frames, the log folder, the real-time settings. Exit status 1 on any FAIL.",
    )
    p.add_argument("--config", metavar="TOML", required=True, help="node configuration file")
    p.add_argument(
        "--listen",
        type=float,
        metavar="S",
        help="how long to listen for the devices, s (default: 5 cycles of the slowest frame)",
    )
    p.add_argument(
        "--min-free",
        type=float,
        metavar="MB",
        default=DEFAULT_MIN_FREE_BYTES / 1e6,
        help="free space the log folder needs, MB (default %(default)g)",
    )
    p.add_argument("--no-realtime", action="store_true", help="do not try the [realtime] settings")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.listen is not None and not 0 < args.listen <= 3600:
        raise ConfigError(f"--listen: must be > 0 and <= 3600 s, got {args.listen:g}")
    if not args.min_free >= 0:
        raise ConfigError(f"--min-free: must be >= 0 MB, got {args.min_free:g}")
    report = run_doctor(
        args.config,
        listen_s=args.listen,
        min_free_bytes=round(args.min_free * 1e6),
        realtime=not args.no_realtime,
    )
    if args.json:
        print(json.dumps(report.as_dict(), indent=2))
    else:
        width = max(len(c.name) for c in report.checks)
        for c in report.checks:
            print(f"{_MARK[c.status]}  {c.name:{width}s}  {c.detail}")
        failed = sum(c.status == "fail" for c in report.checks)
        verdict = "ok" if report.ok else f"FAIL ({failed} of {len(report.checks)} checks failed)"
        print(f"hil doctor {args.config}: {verdict}")
    return 0 if report.ok else 1
