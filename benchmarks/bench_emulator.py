"""Emulator speed: the plants' real-time factors and the node's cycle time.

Usage::

    .venv/bin/python benchmarks/bench_emulator.py [--duration S] [--node-duration S]

``Plant.advance`` over 2 ms periods (the 500 Hz loop's zero-order hold: RK4 substeps of
`integrator.stable_step` and the clamps), the paper rig, the spool swept by a 1 Hz
sinusoid and a 1 kN load force; the coupled plant (``--plant coupled``, the ``tilt``
scenario: 4 legs and the platform) with the same spool commands.

The node: the embedded pair of ``hil run --bus virtual --no-log`` (both nodes, in-process
`MemoryBus`) stepped in lockstep like `hil.session.run_embedded`, paper scenario; only the
emulator's part of each step is timed: its frames in (``wait_for``: parser checks, valve
commands) and `EmulatorNode.cycle` (drivers, faults, plant, sensor and status frames out).
"""

from __future__ import annotations

import argparse
import gc
import math
import time

import numpy as np
from _common import fmt, machine, summary_us

from controller.node import ControllerNode
from hil.can.membus import MemoryNetwork
from hil.config import load_rig
from hil.nodeconfig import NodeConfig, with_changes
from hil.runtime.loop import close_all, wait_for
from hil.scenario import load_scenario
from hil.session import design, memory_buses
from plant_emulator.integrator import Plant
from plant_emulator.node import EmulatorNode
from plant_emulator.platform import CoupledPlant

PERIOD_S = 0.002


def _plant_rtf(n: int, duration_s: float) -> tuple[float, int]:
    rig = load_rig(None)
    plant = Plant(rig, n_legs=n)
    lim = rig.valve.spool_limit
    steps = round(duration_s / PERIOD_S)
    u = np.zeros(n)
    F = np.zeros(n)
    t0 = time.perf_counter()
    for k in range(steps):
        u[:] = 0.2 * lim * math.sin(2.0 * math.pi * k * PERIOD_S)
        F[:] = 1000.0 * math.sin(2.0 * math.pi * 0.5 * k * PERIOD_S)
        plant.advance(u, F, PERIOD_S)
    wall = time.perf_counter() - t0
    sub = math.ceil(PERIOD_S / plant.dt_max_s * (1.0 - 1e-12))
    return duration_s / wall, sub


def _coupled_rtf(duration_s: float) -> tuple[float, int]:
    rig = load_rig(None)
    plant = CoupledPlant(rig)
    lim = rig.valve.spool_limit
    steps = round(duration_s / PERIOD_S)
    u = np.zeros(rig.n_legs)
    t0 = time.perf_counter()
    for k in range(steps):
        u[:] = 0.02 * lim * math.sin(2.0 * math.pi * k * PERIOD_S)
        plant.advance(u, PERIOD_S)
    wall = time.perf_counter() - t0
    sub = math.ceil(PERIOD_S / plant.dt_max_s * (1.0 - 1e-12))
    return duration_s / wall, sub


def _node_cycles(duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per step: the emulator's wall time (ns) with its frames in, and its cycle alone."""
    cfg = with_changes(NodeConfig(), loop={"mode": "lockstep"}, scenario={"duration": duration_s})
    rig = load_rig(None)
    scenario = load_scenario("paper", rig.n_legs, duration_s)
    params = design(cfg, rig)
    net = MemoryNetwork()
    emu_buses, ctl_buses = memory_buses(net, "emulator"), memory_buses(net, "controller")
    emu = EmulatorNode(rig, cfg, scenario, emu_buses)
    ctl = ControllerNode(rig, cfg, scenario, ctl_buses, params)
    period_ns = cfg.loop.period_ns
    n_max = round(duration_s * 1e9 / period_ns) + 10_000
    total = np.zeros(n_max, dtype=np.int64)
    cycle = np.zeros(n_max, dtype=np.int64)
    clock = time.perf_counter_ns
    gc.collect()
    gc.freeze()
    step = 0
    try:
        while not ctl.finished() and step < n_max:
            t_ns = step * period_ns
            t0 = clock()
            exp = emu.expected(step)
            if exp:
                wait_for(emu, exp, t_ns, 0.0)
            t1 = clock()
            emu.cycle(step, t_ns)
            t2 = clock()
            total[step], cycle[step] = t2 - t0, t2 - t1
            exp = ctl.expected(step)
            if exp:
                wait_for(ctl, exp, t_ns, 0.0)
            ctl.cycle(step, t_ns)
            step += 1
    finally:
        gc.unfreeze()
        close_all([*emu_buses.values(), *ctl_buses.values()])
    return total[:step], cycle[:step]


def main() -> None:
    """Print the plant's real-time factor for one and four legs, then the node's cycle."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per case")
    ap.add_argument(
        "--node-duration", type=float, default=10.0, help="simulated seconds of the node run"
    )
    args = ap.parse_args()
    print(f"bench_emulator: Plant.advance per {PERIOD_S * 1e3:g} ms, paper rig; {machine()}")
    for n in (1, 4):
        rtf, sub = _plant_rtf(n, args.duration)
        print(
            f"  plant, {n} leg{'s' if n > 1 else ' '}: real-time factor {rtf:6.1f}x "
            f"({sub} RK4 substeps per period, {PERIOD_S / rtf * 1e6:6.1f} us per period)"
        )
    rtf, sub = _coupled_rtf(args.duration)
    print(
        f"  coupled plant, 4 legs + platform: real-time factor {rtf:6.1f}x "
        f"({sub} RK4 substeps per period, {PERIOD_S / rtf * 1e6:6.1f} us per period)"
    )
    total, cycle = _node_cycles(args.node_duration)
    print(f"  node, {args.node_duration:g} s paper scenario, lockstep, no log:")
    print(f"    EmulatorNode.cycle:        {fmt(summary_us(cycle))}")
    print(f"    with its frames in:        {fmt(summary_us(total))}")


if __name__ == "__main__":
    main()
