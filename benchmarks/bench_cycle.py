"""One full controller cycle over the virtual bus, logging on (median, p99, max; core share).

Usage::

    .venv/bin/python benchmarks/bench_cycle.py [--duration S] [--freeze-gc]
        [--writer {pumped,thread}] [--scenario NAME] [--cpu N]

The embedded pair of ``hil run --bus virtual`` (`hil.session`: both nodes, in-process
`MemoryBus`), stepped in lockstep like `hil.session.run_embedded`, paper scenario (or
``--scenario``, e.g. ``tilt``). Only the controller's part of each step is timed: frames in
(``wait_for``: receive, E2E/counter/range checks, decode) -> state machine and checks ->
control law -> safety supervisor -> frames out (pack, send) -> log queue (the controller's
`LogWriter`). The emulator's cycle is timed too, for comparison. Cycles of the RUNNING
state (the law runs) are reported separately from all cycles.

The log is forwarded to its writer process as in a real-time node (``hil controller``,
`hil.session.run_node`): by the loop after each cycle (``pumped``, `LogWriter.pump`, timed
on its own and reported as "pump"), or, with ``--writer thread``, by the writer's forwarding
thread, which then takes the GIL in between the loop's cycles (lockstep produces faster than
real time). The share of a core is the loop thread's CPU time per cycle times the rate
(500 Hz), with and without the pump; the writer process's serialisation is not in it (see
docs/performance.md). ``--cpu N`` pins the loop to CPU ``N`` and its log writer off it, as
``[realtime] cpu_affinity`` does, and prints what else shares that CPU.
"""

from __future__ import annotations

import argparse
import gc
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import fmt, machine, pin, summary_us

from controller.node import ControllerNode
from hil.can.membus import MemoryNetwork
from hil.config import load_rig
from hil.nodeconfig import NodeConfig, with_changes
from hil.runtime.loop import close_all, wait_for
from hil.scenario import load_scenario
from hil.session import close_logs, design, memory_buses, open_log
from plant_emulator.node import EmulatorNode


def main() -> None:
    """Run the pair for ``--duration`` simulated seconds and print the controller's figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds")
    ap.add_argument("--freeze-gc", action="store_true", help="gc.freeze() and disable first")
    ap.add_argument(
        "--writer",
        choices=("pumped", "thread"),
        default="pumped",
        help="who forwards the log to its writer process: the loop after each cycle, or a thread",
    )
    ap.add_argument("--scenario", default="paper", help="built-in scenario or scenario file")
    ap.add_argument("--cpu", type=int, help="pin the loop to this CPU (log writer off it)")
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="bench_cycle_"))
    cfg = with_changes(
        NodeConfig(),
        loop={"mode": "lockstep"},
        scenario={"duration": args.duration},
        log={"dir": str(out)},
    )
    rig = load_rig(None)
    scenario = load_scenario(args.scenario, rig.n_legs, args.duration)
    params = design(cfg, rig, scenario)
    net = MemoryNetwork()
    emu_buses, ctl_buses = memory_buses(net, "emulator"), memory_buses(net, "controller")
    pumped = args.writer == "pumped"
    log = open_log(
        cfg, "controller", out, None, {"mode": "lockstep", "bench": "true"}, pumped=pumped
    )
    pump = getattr(log, "pump", None) if pumped else None
    emu = EmulatorNode(rig, cfg, scenario, emu_buses)
    ctl = ControllerNode(rig, cfg, scenario, ctl_buses, params, log)
    where = pin(args.cpu, [log])
    period_ns = cfg.loop.period_ns
    n_max = round(args.duration * 1e9 / period_ns) + 10_000
    wall = np.zeros(n_max, dtype=np.int64)
    cpu = np.zeros(n_max, dtype=np.int64)
    running = np.zeros(n_max, dtype=bool)
    pump_wall = np.zeros(n_max, dtype=np.int64)
    pump_cpu = np.zeros(n_max, dtype=np.int64)
    emu_wall = np.zeros(n_max, dtype=np.int64)
    if args.freeze_gc:
        gc.collect()
        gc.freeze()
        gc.disable()
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    step = 0
    try:
        while not ctl.finished() and step < n_max:
            t_ns = step * period_ns
            t0 = clock()
            exp = emu.expected(step)
            if exp:
                wait_for(emu, exp, t_ns, 0.0)
            emu.cycle(step, t_ns)
            emu_wall[step] = clock() - t0
            calls = ctl.law_calls
            c0, t0 = cpu_clock(), clock()
            exp = ctl.expected(step)
            if exp:
                wait_for(ctl, exp, t_ns, 0.0)
            ctl.cycle(step, t_ns)
            wall[step] = clock() - t0
            cpu[step] = cpu_clock() - c0
            running[step] = ctl.law_calls > calls
            if pump is not None:
                c0, t0 = cpu_clock(), clock()
                pump()
                pump_wall[step] = clock() - t0
                pump_cpu[step] = cpu_clock() - c0
            step += 1
    finally:
        close_all([*emu_buses.values(), *ctl_buses.values()])
        error = close_logs([log])
        gc.enable()
    if error is not None:
        raise error
    rate = cfg.loop.rate
    w, c, r = wall[:step], cpu[:step], running[:step]
    print(
        f"bench_cycle: controller cycle, lockstep over MemoryBus, logging on "
        f"({'pumped by the loop' if pumped else 'forwarded by a thread'}), "
        f"{args.duration:g} s {args.scenario} scenario, gc {'frozen' if args.freeze_gc else 'on'}; "
        f"{machine()}"
    )
    print(f"  loop's CPU: {where}")
    print(
        f"  controller: final state {ctl.mode.name}, fault {ctl.fault.name}, "
        f"{ctl.law_calls} law ticks"
    )
    print(f"  RUNNING cycles: {fmt(summary_us(w[r]))}")
    print(f"  all cycles:     {fmt(summary_us(w))}")
    share = float(c[r].mean()) * 1e-9 * rate * 100.0
    print(
        f"  share of one core at {rate:g} Hz (loop thread CPU, RUNNING): {share:5.1f} %"
        f"  (wall-based: {float(w[r].mean()) * 1e-9 * rate * 100.0:5.1f} %)"
    )
    print(f"  emulator cycle (for comparison, RUNNING): {fmt(summary_us(emu_wall[:step][r]))}")
    if pump is not None:
        pw, pc = pump_wall[:step], pump_cpu[:step]
        print(f"  pump after each cycle: {fmt(summary_us(pw))}")
        both = float((c[r] + pc[r]).mean()) * 1e-9 * rate * 100.0
        print(f"  share of one core with the pump (RUNNING): {both:5.1f} %")


if __name__ == "__main__":
    main()
