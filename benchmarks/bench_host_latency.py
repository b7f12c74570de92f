"""The host's own latency floor: cyclictest, a C loop with no work, at the loop's period.

Usage::

    .venv/bin/python benchmarks/bench_host_latency.py [--duration S] [--cpu N] [--priority P]
        [--no-idle]

Runs ``cyclictest -m -p P -i 2000 -D S -q -t 1 -a N -v --laptop`` (Debian package
``rt-tests``; needs root for SCHED_FIFO and mlockall): one thread, absolute 2 ms deadlines,
locked memory, pinned to CPU ``N``, and, like our loop, the CPU left free to idle between
wake-ups (``--laptop``). ``--no-idle`` runs cyclictest's default instead, which writes 0 to
``/dev/cpu_dma_latency`` so the CPU polls rather than idles: on a VM the host then sees a
vCPU that never sleeps (docs/performance.md, "Session 11"). Whatever wakes such a loop late
wakes ours late too, so its stalls are the floor of `bench_jitter.py`'s overruns on the same
minutes. Prints the wake-up lateness (median, p99, max), the stalls (runs of consecutive
wake-ups at least 1 ms late, and, counted apart, at least a whole period late: such a stall is
an overrun of any loop at that period, however little it does; ours, ~0.3 ms of work a
cycle, overruns from ~1.7 ms on), the CPU's steal time over the run (``/proc/stat``: time the
hypervisor ran something else) and what shares the CPU (`hil.runtime.isolation`).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from _common import machine

from hil.runtime.isolation import cpu_sharing

#: USER_HZ: /proc/stat counts in 1/100 s on Linux.
USER_HZ = 100


def steal_ticks(cpu: int, stat: str) -> int:
    """The ``steal`` column of ``cpuN`` in a ``/proc/stat`` text (1/100 s)."""
    for line in stat.splitlines():
        fields = line.split()
        if fields and fields[0] == f"cpu{cpu}":
            return int(fields[8])
    raise ValueError(f"no cpu{cpu} line in /proc/stat")


def latencies_us(verbose_output: str) -> list[int]:
    """Per-wake-up latencies of ``cyclictest -v`` (lines ``  0:   1234:      33``)."""
    out: list[int] = []
    for line in verbose_output.splitlines():
        parts = line.replace(":", " ").split()
        if len(parts) == 3 and all(p.isdigit() for p in parts):
            out.append(int(parts[2]))
    return out


def stalls(lat_us: list[int], threshold_us: int) -> int:
    """Runs of consecutive wake-ups at least ``threshold_us`` late."""
    n, prev = 0, False
    for x in lat_us:
        cur = x >= threshold_us
        n += cur and not prev
        prev = cur
    return n


def main() -> int:
    """Run cyclictest and print its lateness, stalls, steal time and the CPU's sharing."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--duration", type=int, default=60, help="seconds (default 60)")
    ap.add_argument("--cpu", type=int, default=(os.cpu_count() or 1) - 1, help="CPU to pin to")
    ap.add_argument("--priority", type=int, default=50, help="SCHED_FIFO priority (default 50)")
    ap.add_argument("--period-us", type=int, default=2000, help="period (default 2000: 500 Hz)")
    ap.add_argument(
        "--no-idle", action="store_true", help="cyclictest's default: /dev/cpu_dma_latency 0"
    )
    args = ap.parse_args()
    exe = shutil.which("cyclictest")
    if exe is None:
        print("bench_host_latency: cyclictest not found (Debian: apt install rt-tests)")
        return 2
    stat = Path("/proc/stat")
    try:
        before = steal_ticks(args.cpu, stat.read_text())
    except (OSError, ValueError) as err:
        print(f"bench_host_latency: --cpu {args.cpu}: {err}")
        return 2
    sharing = cpu_sharing(args.cpu, exclude_pids=[os.getpid()])
    cmd = [exe, "-m", "-p", str(args.priority), "-i", str(args.period_us), "-D", str(args.duration)]
    proc = subprocess.run(
        [*cmd, "-q", "-t", "1", "-a", str(args.cpu), "-v", *([] if args.no_idle else ["--laptop"])],
        capture_output=True,
        text=True,
        check=False,
    )
    steal = steal_ticks(args.cpu, stat.read_text()) - before
    lat = latencies_us(proc.stdout)
    if proc.returncode != 0 or not lat:
        why = (proc.stderr.strip().splitlines() or ["no samples"])[-1]
        print(f"bench_host_latency: cyclictest failed (exit {proc.returncode}): {why}")
        return 1
    v = np.asarray(lat, dtype=np.float64)
    print(
        f"bench_host_latency: cyclictest, SCHED_FIFO {args.priority}, mlockall, CPU {args.cpu},"
        f" {args.period_us} us period, {args.duration} s, "
        f"{'/dev/cpu_dma_latency 0 (no idle)' if args.no_idle else 'idle allowed'}; {machine()}"
    )
    print(f"  {sharing.describe()}")
    print(
        f"  wake-ups {len(lat)}: lateness median {np.median(v):.0f} us, p99 "
        f"{np.percentile(v, 99):.0f} us, max {v.max():.0f} us"
    )
    print(
        f"  stalls: {stalls(lat, 1000)} at least 1 ms late, {stalls(lat, args.period_us)} at "
        f"least a period ({args.period_us} us) late; steal time on CPU {args.cpu}: "
        f"{steal * 1000 // USER_HZ} ms"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
