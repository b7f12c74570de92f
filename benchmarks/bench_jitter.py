"""Real-time loop jitter at the default rate: lateness histogram, p99, max, overruns.

Usage::

    .venv/bin/python benchmarks/bench_jitter.py [--duration S] [--threads] [--log] [--freeze-gc]
        [--cpu N]

Default (one loop): what ``hil run --mode realtime`` runs without vcan
(`hil.session.serve_both`): one `Ratekeeper` (absolute deadlines on the monotonic clock, 500 Hz,
missed deadlines caught up) serves both nodes at every deadline, emulator then controller.
``--threads``: the former shape, for comparison: each node in its own thread on its own
Ratekeeper. Paper scenario, in-process buses, logging off unless
``--log``. Lateness is wake-up time minus deadline of every controller cycle; an
overrun is a cycle that ended after the next deadline. Non-RT kernel, no SCHED_FIFO (``chrt -f
50`` in front for it). ``--cpu N`` pins the process to CPU ``N`` (as ``[realtime] cpu_affinity``
does, log writers kept off it) and prints what else shares that CPU (`hil.runtime.isolation`).
"""

from __future__ import annotations

import argparse
import gc
import tempfile
import threading
from pathlib import Path
from typing import Any

import numpy as np
from _common import machine, pin

from controller.node import ControllerNode
from hil.can.membus import MemoryNetwork
from hil.config import load_rig
from hil.nodeconfig import NodeConfig, with_changes
from hil.runtime.clock import MonotonicClock
from hil.runtime.loop import close_all, run_realtime
from hil.runtime.ratekeeper import Ratekeeper
from hil.runtime.recorder import Recorder
from hil.runtime.stats import TimingStats
from hil.scenario import load_scenario
from hil.session import close_logs, design, memory_buses, open_log, ready_logs, serve_both
from plant_emulator.node import EmulatorNode

EDGES_US = (0, 50, 100, 200, 500, 1000, 2000, 5000, 10**9)


def _report(name: str, rk: Ratekeeper) -> None:
    late = rk.lateness.values_ns() / 1e3
    cyc = rk.cycle.values_ns() / 1e3
    print(f"  {name}: {rk.frame} cycles, overruns {rk.overruns}, skipped deadlines {rk.skipped}")
    print(
        f"    lateness median {np.median(late):7.1f} us  p99 {np.percentile(late, 99):7.1f} us"
        f"  max {rk.lateness.max_ns / 1e3:8.1f} us"
    )
    print(
        f"    cycle    median {np.median(cyc):7.1f} us  p99 {np.percentile(cyc, 99):7.1f} us"
        f"  max {rk.cycle.max_ns / 1e3:8.1f} us"
    )
    hist, _ = np.histogram(late, bins=np.array(EDGES_US, dtype=float))
    parts = []
    for lo, hi, n in zip(EDGES_US[:-1], EDGES_US[1:], hist, strict=True):
        label = f">={lo}" if hi >= 10**9 else f"{lo}-{hi}"
        parts.append(f"{label}: {n}")
    print(f"    lateness histogram [us]: {', '.join(parts)}")


def _one_loop(
    emu: EmulatorNode, ctl: ControllerNode, period_ns: int, clock: MonotonicClock
) -> Ratekeeper:
    """Both nodes on one Ratekeeper exactly as `hil run --mode realtime` runs them
    (`hil.session.serve_both`, missed deadlines caught up)."""
    rk = Ratekeeper(period_ns, clock, catch_up=True)
    serve_both(emu, ctl, period_ns, rk, TimingStats())
    return rk


def main() -> None:
    """Run both nodes in real time for ``--duration`` s and print the loops' timing."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of real time")
    ap.add_argument("--threads", action="store_true", help="one thread per node (former shape)")
    ap.add_argument("--log", action="store_true", help="MCAP logging on (both nodes)")
    ap.add_argument("--freeze-gc", action="store_true", help="gc.freeze() and disable first")
    ap.add_argument("--cpu", type=int, help="pin the loop to this CPU (log writers off it)")
    ap.add_argument(
        "--spin-us",
        type=float,
        default=MonotonicClock().spin_ns / 1e3,
        help="spin this long before each deadline instead of sleeping (default: the loop's)",
    )
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="bench_jitter_"))
    cfg = with_changes(
        NodeConfig(),
        loop={"mode": "realtime"},
        scenario={"duration": args.duration},
        log={"dir": str(out), "enabled": args.log},
    )
    rig = load_rig(None)
    scenario = load_scenario("paper", rig.n_legs, args.duration)
    params = design(cfg, rig)
    net = MemoryNetwork()
    emu_buses, ctl_buses = memory_buses(net, "emulator"), memory_buses(net, "controller")
    logs: dict[str, Recorder] = {}
    if args.log:
        for name in ("emulator", "controller"):
            logs[name] = open_log(cfg, name, out, None, {"mode": "realtime", "bench": "true"})
    emu = EmulatorNode(rig, cfg, scenario, emu_buses, logs.get("emulator"))
    ctl = ControllerNode(rig, cfg, scenario, ctl_buses, params, logs.get("controller"))
    ready_logs(logs.values())  # as hil run: the writer processes started before the loop
    where = pin(args.cpu, logs.values())  # as hil run's [realtime] cpu_affinity
    if args.freeze_gc:
        gc.collect()
        gc.freeze()
        gc.disable()
    stop = threading.Event()
    res: dict[str, Any] = {}
    th = threading.Thread(
        target=lambda: res.update(emu=run_realtime(emu, cfg.loop.period_ns, stop=stop)),
        daemon=True,
    )
    try:
        if args.threads:
            th.start()
            rk = run_realtime(ctl, cfg.loop.period_ns)
            stop.set()
            th.join(5)
        else:
            rk = _one_loop(emu, ctl, cfg.loop.period_ns, MonotonicClock(round(args.spin_us * 1e3)))
    finally:
        close_all([*emu_buses.values(), *ctl_buses.values()])
        error = close_logs(logs.values())
        gc.enable()
    if error is not None:
        raise error
    print(
        f"bench_jitter: real-time loops at {cfg.loop.rate:g} Hz for {args.duration:g} s, both "
        f"nodes in one process ({'two threads' if args.threads else 'one loop'}), logging "
        f"{'on' if args.log else 'off'}, gc "
        f"{'frozen' if args.freeze_gc else 'on'}, spin {args.spin_us:g} us; final state "
        f"{ctl.mode.name}; {machine()}"
    )
    print(f"  loop's CPU: {where}")
    if ctl.fault_detail:
        print(f"  fault: {ctl.fault.name} ({ctl.fault_detail})")
    _report("controller", rk)
    if "emu" in res:
        _report("emulator", res["emu"])


if __name__ == "__main__":
    main()
