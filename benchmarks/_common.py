"""Shared helpers of the benchmark scripts: machine description and percentile summaries.

Not a test module: the scripts are run by ``make bench`` (see docs/performance.md).
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import threading
from collections.abc import Iterable, Sequence

import numpy as np

from hil.runtime.isolation import cpu_sharing
from hil.runtime.realtime import RealtimeSettings, apply_realtime


def machine() -> str:
    """``nproc``, CPU model, Python version and which kernels run compiled, one line."""
    model = platform.processor() or "?"
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    from hil.native import describe

    return f"{os.cpu_count()} CPUs, {model}, Python {sys.version.split()[0]}; {describe()}"


def pin(cpu: int | None, logs: Iterable[object]) -> str:
    """Pin this process to ``cpu`` as ``[realtime] cpu_affinity`` does (the logs' writer
    processes moved off it) and say what else shares that CPU; ``"not pinned"`` for None."""
    if cpu is None:
        return "not pinned"
    helpers = [p for log in logs if (p := getattr(log, "writer_pid", None)) is not None]
    for rep in apply_realtime(RealtimeSettings(cpu_affinity=(cpu,)), helpers):
        if not rep.applied:
            raise SystemExit(f"{rep.setting}: {rep.detail}")
    return cpu_sharing(cpu, exclude_tids=[threading.get_native_id()]).describe()


def summary_us(samples_ns: Sequence[int] | np.ndarray) -> dict[str, float]:
    """Median, p99, max and mean of durations given in ns, in us."""
    v = np.asarray(samples_ns, dtype=np.float64) / 1e3
    return {
        "median_us": float(np.median(v)),
        "p99_us": float(np.percentile(v, 99)),
        "max_us": float(v.max()),
        "mean_us": float(v.mean()),
        "count": float(v.size),
    }


def fmt(s: dict[str, float]) -> str:
    """``median / p99 / max`` in us, one string."""
    return (
        f"median {s['median_us']:8.1f} us  p99 {s['p99_us']:8.1f} us  max {s['max_us']:8.1f} us"
        f"  (n={int(s['count'])})"
    )
