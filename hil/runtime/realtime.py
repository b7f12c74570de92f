"""Linux real-time settings for a node process, each optional and each reported.

`apply_realtime(settings)` tries every requested setting and returns one `RealtimeReport` line
per setting: applied, or not applied with the reason (typically: not root / no CAP_SYS_NICE).
Nothing is ever silently ignored; the caller logs the report and decides (``hil doctor`` fails
on a setting that was asked for and cannot be applied).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
from collections.abc import Sequence
from dataclasses import dataclass

MCL_CURRENT = 1
MCL_FUTURE = 2


@dataclass(frozen=True, kw_only=True)
class RealtimeSettings:
    """What to apply; ``None``/False means "do not touch"."""

    fifo_priority: int | None = None
    cpu_affinity: tuple[int, ...] | None = None
    lock_memory: bool = False
    freeze_gc: bool = False


@dataclass(frozen=True)
class RealtimeReport:
    """Outcome of one setting."""

    setting: str
    applied: bool
    detail: str


def _set_fifo(priority: int) -> RealtimeReport:
    name = f"SCHED_FIFO priority {priority}"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return RealtimeReport(name, False, "permission denied (needs root or CAP_SYS_NICE)")
    except (OSError, AttributeError, ValueError, OverflowError) as err:
        return RealtimeReport(name, False, f"not applied: {err}")
    return RealtimeReport(name, True, "applied")


def _set_affinity(cpus: tuple[int, ...]) -> RealtimeReport:
    name = f"CPU affinity {','.join(map(str, cpus))}"
    try:
        os.sched_setaffinity(0, set(cpus))
    except (OSError, ValueError, OverflowError) as err:
        return RealtimeReport(name, False, f"not applied: {err}")
    return RealtimeReport(name, True, "applied")


def _keep_off(pids: Sequence[int], cpus: tuple[int, ...]) -> RealtimeReport:
    """Move the helper processes ``pids`` (the log writers) off ``cpus``, onto the rest of
    the CPUs each may use: they start before the loop is pinned, so they would share its CPU
    and, under a kernel with preemption ``none``, hold it in their write calls."""
    name = f"log writers kept off CPU {','.join(map(str, cpus))}"
    moved: set[int] = set()
    try:
        for pid in pids:
            rest = os.sched_getaffinity(pid) - set(cpus)
            if not rest:
                return RealtimeReport(name, False, "not applied: no other CPU for them")
            os.sched_setaffinity(pid, rest)
            moved |= rest
    except (OSError, ValueError, OverflowError) as err:
        return RealtimeReport(name, False, f"not applied: {err}")
    return RealtimeReport(name, True, f"applied (CPU {','.join(map(str, sorted(moved)))})")


def _lock_memory() -> RealtimeReport:
    name = "mlockall(MCL_CURRENT|MCL_FUTURE)"
    libc_name = ctypes.util.find_library("c")
    if libc_name is None:
        return RealtimeReport(name, False, "libc not found")
    libc = ctypes.CDLL(libc_name, use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        errno = ctypes.get_errno()
        return RealtimeReport(name, False, f"not applied: {os.strerror(errno)}")
    return RealtimeReport(name, True, "applied")


def _freeze_gc() -> RealtimeReport:
    gc.collect()
    gc.freeze()
    gc.disable()
    return RealtimeReport("garbage collector frozen and disabled", True, "applied")


def apply_realtime(
    settings: RealtimeSettings, helper_pids: Sequence[int] = ()
) -> list[RealtimeReport]:
    """Apply each requested setting to the calling process; one report per requested setting.

    ``helper_pids``: processes that serve the loop at normal priority (the log writers); with
    ``cpu_affinity`` they are moved off the loop's CPUs (one more report).
    """
    reports: list[RealtimeReport] = []
    if settings.cpu_affinity:
        reports.append(_set_affinity(settings.cpu_affinity))
        if helper_pids and reports[-1].applied:
            reports.append(_keep_off(helper_pids, settings.cpu_affinity))
    if settings.lock_memory:
        reports.append(_lock_memory())
    if settings.fifo_priority is not None:
        reports.append(_set_fifo(settings.fifo_priority))
    if settings.freeze_gc:
        reports.append(_freeze_gc())
    return reports
