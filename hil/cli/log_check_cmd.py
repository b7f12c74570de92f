"""``hil log check-controller``: replay a controller log's inputs through the current
controller and compare its frames with the recorded ones (`hil.logs.process_replay`)."""

from __future__ import annotations

import argparse

from hil.cli.log_cmd import LogCommands, _common, _print, _progress
from hil.errors import LogFileError


def add_subparser(cmds: LogCommands) -> None:
    """Register ``hil log check-controller``."""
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
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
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
