"""What the host does to a fixed piece of Python work run once per 2 ms period.

Usage::

    .venv/bin/python benchmarks/bench_host.py [--cycles N] [--work-loops K]

The same pure-Python workload (``K`` float additions, ~300 us here) at 500 Hz, three ways of
waiting between two runs: a busy spin on the monotonic clock (no system call), a spin of
``time.sleep(0)`` calls (what `hil.runtime.clock.MonotonicClock` does in its last 200 us), and
a plain ``time.sleep``. The workload's own time is reported: it does not change, so any spread
is the machine's (preemption, and CPU state lost across system calls and idle periods). This
separates the host's share of the real-time figures from the nodes' own.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
from _common import machine

PERIOD_NS = 2_000_000


def _work(loops: int) -> float:
    s = 0.0
    for i in range(loops):
        s += i * 0.5
    return s


def _busy(until_ns: int) -> None:
    while time.monotonic_ns() < until_ns:
        pass


def _sleep0(until_ns: int) -> None:
    while time.monotonic_ns() < until_ns:
        time.sleep(0)


def _sleep(until_ns: int) -> None:
    rem = until_ns - time.monotonic_ns()
    if rem > 0:
        time.sleep(rem / 1e9)


def _run(wait: Callable[[int], None], cycles: int, loops: int) -> np.ndarray:
    out = np.empty(cycles)
    deadline = time.monotonic_ns() + PERIOD_NS
    for k in range(cycles):
        wait(deadline)
        t0 = time.perf_counter_ns()
        _work(loops)
        out[k] = (time.perf_counter_ns() - t0) / 1e3
        deadline += PERIOD_NS
    return out


def main() -> None:
    """Print the workload's time per way of waiting."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--cycles", type=int, default=5000, help="periods per way of waiting")
    ap.add_argument("--work-loops", type=int, default=6000, help="float additions per cycle")
    args = ap.parse_args()
    print(f"bench_host: fixed work at 500 Hz, {args.cycles} cycles each; {machine()}")
    for name, wait in (("busy spin", _busy), ("sleep(0) spin", _sleep0), ("sleep", _sleep)):
        d = _run(wait, args.cycles, args.work_loops)
        p50 = float(np.median(d))
        print(
            f"  {name:14s} work median {p50:7.1f} us  p99 {np.percentile(d, 99):7.1f} us  "
            f"max {d.max():8.1f} us  cycles > 3x median: {int((d > 3 * p50).sum())}"
        )


if __name__ == "__main__":
    main()
