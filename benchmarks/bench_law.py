"""The control law for four legs per cycle: `controller.law.step` (median, p99).

Usage::

    .venv/bin/python benchmarks/bench_law.py [--calls N] [--rate HZ] [--method M]
        [--reference | --rows]

The paper rig, its default design (``"discrete"``, one sample of delay, second-order spool;
``--method naive`` for the paper's continuous design sampled), and inputs that move along the
paper's reference (steady pressures of the rig with a sinusoidal stroke error), so every branch
the law takes in a run is exercised. ``--reference`` times `law.reference_step`, the array form
that `law.step` equals bit for bit; ``--rows`` times `law.step_rows`, the list form `law.step`
is built on and the controller node calls each cycle (no array conversions).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from _common import fmt, machine, summary_us

from controller import law
from hil.config import load_rig
from plant_emulator.integrator import Plant


def main() -> None:
    """Time ``--calls`` consecutive calls of `law.step` and print the summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--calls", type=int, default=20_000, help="law calls to time")
    ap.add_argument("--rate", type=float, default=500.0, help="controller rate, Hz")
    ap.add_argument("--method", choices=law.METHODS, default="discrete", help="law design")
    form = ap.add_mutually_exclusive_group()
    form.add_argument(
        "--reference", action="store_true", help="time law.reference_step (the array form)"
    )
    form.add_argument("--rows", action="store_true", help="time law.step_rows (the node's call)")
    args = ap.parse_args()
    rig = load_rig(None)
    n = 4
    params = law.controller_params(rig, args.rate, delay_samples=1, method=args.method)
    fn = law.reference_step if args.reference else law.step
    state = law.initial_state(n, params)
    rows = law.initial_rows(n, params)
    x = Plant(rig, n_legs=n).x
    p1, p2 = x[:, 2].copy(), x[:, 3].copy()
    y = np.zeros(n)
    ydot = np.zeros(n)
    F = np.zeros(n)
    dF = np.zeros(n)
    samples = np.empty(args.calls, dtype=np.int64)
    Ts = 1.0 / args.rate
    clock = time.perf_counter_ns
    for k in range(args.calls):
        t = k * Ts
        y_ref = np.full(n, 0.05 * math.sin(2.0 * math.pi * 0.5 * t))
        y[:] = y_ref - 1e-3 * math.cos(t)
        if args.rows:
            lists = [a.tolist() for a in (y, ydot, p1, p2, y_ref, F, dF)]
            t0 = clock()
            rows, _out = law.step_rows(params, rows, *lists)
            samples[k] = clock() - t0
            continue
        t0 = clock()
        state, _u, _ = fn(params, state, y, ydot, p1, p2, y_ref, F, dF, t)
        samples[k] = clock() - t0
    name = "step_rows" if args.rows else fn.__name__
    print(f"bench_law: law.{name}, {n} legs, {args.method} {args.rate:g} Hz design; {machine()}")
    print(f"  per call: {fmt(summary_us(samples))}")


if __name__ == "__main__":
    main()
