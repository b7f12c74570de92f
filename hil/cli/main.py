"""Entry point of the ``hil`` console script.

Each subcommand lives in its own module of this package with ``add_subparser(subparsers)``
registering an argparse parser whose ``func`` default is the module's ``_run(args) -> int``.
Any `HilError` (and any `OSError` from the file system) becomes ``error: <one line>`` and exit
status 1; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
from collections.abc import Sequence

from hil import __version__
from hil.errors import HilError

#: Subcommand modules, registered in this order (``hil.cli.<name>``).
SUBCOMMANDS: tuple[str, ...] = (
    "rig_cmd",
    "log_cmd",
    "dbc_cmd",
    "controller_cmd",
    "emulator_cmd",
    "run_cmd",
    "demo_cmd",
    "design_cmd",
    "simulate_cmd",
    "doctor_cmd",
    "reset_cmd",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        """Bad arguments: one line naming the problem, exit status 2."""
        self.exit(2, f"error: {self.prog}: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (also used by tests and the docs)."""
    parser = _Parser(
        prog="hil",
        description="Hardware-in-the-loop CAN stack for the hydraulic 4-SPS/S manipulator: "
        "controller and plant-emulator nodes, DBC tools, MCAP log review.",
    )
    parser.add_argument("--version", action="version", version=f"hil {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(title="commands", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in SUBCOMMANDS:
        importlib.import_module(f"hil.cli.{name}").add_subparser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``hil`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `hil log decode X | head`: the reader has all it wanted
        _quiet_stdout()
        return 128 + signal.SIGPIPE  # what a shell reports for a tool its pipe ended
    except (HilError, OSError) as err:
        if args.debug:
            raise
        print(f"error: {err}", file=sys.stderr)
        return 1
    except Exception as err:  # a CAN driver's error (python-can's CanError) and the like
        if args.debug or not _is_bus_error(err):
            raise
        print(f"error: CAN bus: {type(err).__name__}: {err}", file=sys.stderr)
        return 1


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush of the closed pipe does
    not print its own error (Python's documented way, `signal` module notes on SIGPIPE)."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def _is_bus_error(err: Exception) -> bool:
    """python-can's `CanError` family, without importing python-can for every command."""
    can = sys.modules.get("can")
    return can is not None and isinstance(err, can.CanError)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
