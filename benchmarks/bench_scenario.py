"""The whole paper scenario in lockstep over the virtual bus, logging on: wall vs simulated.

Usage::

    .venv/bin/python benchmarks/bench_scenario.py [--duration S] [--no-log] [--out DIR]
        [--writer {pumped,process,thread}]

Exactly ``hil run --bus virtual --duration 40 --out DIR`` without the CLI: both nodes in this
process (`hil.session.run_embedded`, lockstep, in-process buses), four legs, both MCAP logs
(`hil.session.open_log`), each serialised in a child process. ``--writer pumped`` (default,
as ``hil run``): the loop hands the logs to their processes every
`hil.session.LOCKSTEP_PUMP_STEPS` steps; ``process``: a forwarding thread per log does (as
before); ``thread``: the logs serialise in their thread, no child process. Wall time from the
start of the loop to the last log closed (file finished), and to the end of the loop; the
logs' dropped items (must be 0).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

from _common import machine

from hil.config import load_rig
from hil.nodeconfig import NodeConfig, with_changes
from hil.runtime.recorder import Recorder
from hil.scenario import load_scenario
from hil.session import close_logs, open_log, run_embedded


def _thread_writers() -> None:
    """Make `open_log`'s writers serialise in their thread (``process=False``)."""
    import hil.logs.writer as lw

    base = lw.LogWriter

    class ThreadWriter(base):  # type: ignore[valid-type, misc]
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **{**kwargs, "process": False})

    lw.LogWriter = ThreadWriter  # type: ignore[misc]


def main() -> None:
    """Run the scenario once and print wall time, simulated time and their ratio."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--duration", type=float, default=40.0, help="simulated seconds")
    ap.add_argument("--no-log", action="store_true", help="logging off")
    ap.add_argument("--out", default=None, help="folder for the logs (default: a tmp dir)")
    ap.add_argument(
        "--writer",
        choices=("pumped", "process", "thread"),
        default="pumped",
        help="child process per log fed by the loop (hil run) or by a thread; or in-thread",
    )
    args = ap.parse_args()
    if args.writer == "thread":
        _thread_writers()
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_scenario_"))
    cfg = with_changes(
        NodeConfig(),
        loop={"mode": "lockstep"},
        scenario={"duration": args.duration},
        log={"dir": str(out), "enabled": not args.no_log},
    )
    rig = load_rig(None)
    scenario = load_scenario("paper", rig.n_legs, args.duration)
    logs: dict[str, Recorder] = {}
    if not args.no_log:
        for name in ("emulator", "controller"):
            logs[name] = open_log(
                cfg,
                name,
                out,
                None,
                {"mode": "lockstep", "bench": "true"},
                pumped=args.writer == "pumped",
            )
    t0 = time.perf_counter()
    try:
        result = run_embedded(cfg, rig, scenario, logs)
        t_loop = time.perf_counter() - t0
    finally:
        error = close_logs(logs.values())
    if error is not None:
        raise error
    wall = time.perf_counter() - t0
    ctl = result["controller"]
    steps = ctl["loop"]["steps"]
    sim = steps * cfg.loop.period_ns / 1e9
    size = sum((out / f"{n}.mcap").stat().st_size for n in logs)
    print(
        f"bench_scenario: paper scenario {args.duration:g} s, 4 legs, lockstep, in-process buses, "
        f"logging {'off' if args.no_log else 'on'}; {machine()}"
    )
    print(
        f"  {steps} steps ({sim:.2f} s simulated incl. start-up and stop), final state "
        f"{ctl['mode']}, fault {ctl['fault']}"
    )
    print(f"  wall to end of loop   {t_loop:6.2f} s  ({sim / t_loop:5.2f}x real time)")
    print(f"  wall to logs closed   {wall:6.2f} s  ({sim / wall:5.2f}x real time)")
    if not args.no_log:
        dropped = {name: getattr(log, "dropped", 0) for name, log in logs.items()}
        print(f"  logs ({args.writer} writers): {size / 1e6:.1f} MB in {out}, dropped {dropped}")


if __name__ == "__main__":
    main()
