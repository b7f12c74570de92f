"""``hil log``: review MCAP logs (info, decode, export, plot, replay, dbc, recover,
check-controller).

This module registers the ``hil log`` parser and holds what its commands share (the
``--json``/``--progress``/``--dbc`` options, the DBC decoder, the checks of bus names and
output paths); each command is a module of its own, listed in `LOG_COMMANDS`, with
``add_subparser(cmds)`` and ``_run(args)``.

Every command takes ``--json`` for machine-readable figures and ``--progress`` to force the
progress line on stderr (shown by default only on a terminal). A corrupt, truncated or foreign
file gives ``error: <one line>`` (`LogFileError`).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

from hil.errors import LogFileError
from hil.logs.progress import Progress

if TYPE_CHECKING:
    from hil.logs.dbcs import FrameDecoder
    from hil.logs.reader import LogFile

#: The ``hil log`` subparsers, what each command module's ``add_subparser`` is given.
LogCommands: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"

#: Command modules of ``hil log``, registered in this order (``hil.cli.<name>``).
LOG_COMMANDS: tuple[str, ...] = (
    "log_info_cmd",
    "log_decode_cmd",
    "log_export_cmd",
    "log_plot_cmd",
    "log_replay_cmd",
    "log_dbc_cmd",
    "log_recover_cmd",
    "log_check_cmd",
)


def add_subparser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``hil log`` and its subcommands."""
    p = sub.add_parser(
        "log",
        help="review MCAP logs (info, decode, export, plot, replay, dbc, recover, "
        "check-controller)",
    )
    cmds = p.add_subparsers(title="log commands", metavar="LOGCMD", parser_class=type(p))
    cmds.required = True
    for name in LOG_COMMANDS:
        importlib.import_module(f"hil.cli.{name}").add_subparser(cmds)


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


def _output_file(out: str | None, src: str, flag: str) -> None:
    """Refuse a FILE output that is the input log, any MCAP log, a folder or in a missing
    folder (`hil.logs.outputs.check_output_file`); None: no such output."""
    from hil.logs.outputs import check_output_file

    if out is None:
        return
    _not_the_input(out, src, flag)
    check_output_file(out, flag)


def _output_dir(out: str | None, src: str, flag: str, pattern: str) -> None:
    """Refuse a DIR output that is the input log or a file, or holds an MCAP log matching
    ``pattern`` (`hil.logs.outputs.check_output_dir`); None: no such output."""
    from hil.logs.outputs import check_output_dir

    if out is None:
        return
    _not_the_input(out, src, flag)
    check_output_dir(out, flag, pattern)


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


def _frame_count(log: LogFile, buses: list[str] | None) -> int:
    """Raw frames of ``buses`` (all if None), for the progress line."""
    from hil.logs.schemas import frame_topic

    topics = log.frame_topics() if buses is None else [frame_topic(b) for b in buses]
    return log.count(topics)


def _print(args: argparse.Namespace, figures: Any, text: Callable[[], str]) -> None:
    print(json.dumps(figures, indent=2) if args.json else text())
