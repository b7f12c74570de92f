"""Who else may run on the real-time loop's CPU: other threads, and interrupts routed there.

A SCHED_FIFO loop on a kernel with preemption ``none`` or ``voluntary`` (`hil.runtime.kernel`)
waits, once woken, until the task on its CPU leaves kernel code, so a real-time node wants a
CPU of its own (docs/deploy.md, "An isolated CPU"; what it changed on the development VM:
docs/performance.md, "Session 11").

`cpu_sharing` lists what shares a CPU, from ``/proc`` and ``/sys``: threads whose affinity
admits the CPU (``Cpus_allowed_list`` of ``/proc/<pid>/task/<tid>/status``), except the
per-CPU kernel threads bound to it (``ksoftirqd/1``, ``migration/1``) and the kernel threads
the kernel does not let anyone move; the unbound workqueues when their CPU mask includes it;
and interrupts routed to it (``smp_affinity_list`` and ``effective_affinity_list`` of
``/proc/irq/<n>``). ``tuna
--cpus=N --isolate`` (Debian package ``tuna``) and the workqueue mask, or the kernel's
``isolcpus=managed_irq,domain,N irqaffinity=<others>`` boot options, give an isolated CPU.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Final

#: ``PF_KTHREAD`` in the flags field of ``/proc/<pid>/stat``: a kernel thread.
PF_KTHREAD: Final = 0x00200000
#: ``PF_NO_SETAFFINITY``: the kernel refuses to move the thread (workqueue workers among them;
#: the unbound ones follow ``/sys/devices/virtual/workqueue/cpumask`` instead).
PF_NO_SETAFFINITY: Final = 0x04000000


def parse_cpu_list(text: str) -> frozenset[int]:
    """``"0-2,5"`` -> {0, 1, 2, 5} (the kernel's list format); ValueError if malformed."""
    cpus: set[int] = set()
    for part in text.strip().split(","):
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        first = int(lo)
        last = int(hi) if sep else first
        if first < 0 or last < first:
            raise ValueError(f"bad CPU range {part!r}")
        cpus.update(range(first, last + 1))
    return frozenset(cpus)


@dataclass(frozen=True)
class CpuSharing:
    """What may run on ``cpu`` besides the caller: ``threads`` as ``"comm[tid]"``, ``irqs``
    as ``"36 virtio1-req.0"``."""

    cpu: int
    threads: tuple[str, ...]
    irqs: tuple[str, ...]
    online: bool = True

    @property
    def isolated(self) -> bool:
        """The CPU is online, no other thread may run on it and no interrupt is routed to it
        (its own per-CPU kernel threads, timer and inter-processor interrupts aside)."""
        return self.online and not self.threads and not self.irqs

    def describe(self) -> str:
        """One line: ``CPU 1: isolated (...)``, ``CPU 1: shared with 57 threads (bash[12],
        ...) and 2 interrupts (36 virtio1-req.0, ...)`` or ``CPU 9: not online``."""
        if not self.online:
            return f"CPU {self.cpu}: not online"
        if self.isolated:
            return f"CPU {self.cpu}: isolated (only its own per-CPU kernel threads)"
        parts = []
        for what, names in (("thread", self.threads), ("interrupt", self.irqs)):
            if names:
                plural = "" if len(names) == 1 else "s"
                parts.append(f"{len(names)} {what}{plural} ({_first(names)})")
        return f"CPU {self.cpu}: shared with " + " and ".join(parts)


def _first(names: tuple[str, ...], n: int = 3) -> str:
    return ", ".join(names[:n]) + (", ..." if len(names) > n else "")


def _read(path: Path) -> str | None:
    with contextlib.suppress(OSError, UnicodeDecodeError):
        return path.read_text()
    return None


def _allowed(status: str) -> frozenset[int] | None:
    for line in status.splitlines():
        if line.startswith("Cpus_allowed_list:"):
            with contextlib.suppress(ValueError):
                return parse_cpu_list(line.split(":", 1)[1])
    return None


def _flags(stat: str) -> int:
    # pid (comm) state ppid ... : comm may hold spaces and parentheses, so split after the last ")"
    fields = stat.rpartition(")")[2].split()
    try:
        return int(fields[6])  # field 9 of the whole line
    except (IndexError, ValueError):
        return 0


def _numbered(folder: Path) -> list[Path]:
    """The numbered entries of a /proc folder, by number; [] when it is gone (a process or
    an interrupt can go between any two reads)."""
    try:
        with os.scandir(folder) as it:
            names = [e.name for e in it if e.name.isdigit()]
    except OSError:
        return []
    return [folder / n for n in sorted(names, key=int)]


def sharing_threads(
    cpu: int, proc: Path, exclude_pids: Iterable[int] = (), exclude_tids: Iterable[int] = ()
) -> tuple[str, ...]:
    """Threads (other than those of ``exclude_pids``) whose affinity admits ``cpu``, except the
    kernel threads bound to it alone and those the kernel does not let anyone move."""
    skip, skip_tids = {str(p) for p in exclude_pids}, {str(t) for t in exclude_tids}
    found: list[str] = []
    for pid_dir in _numbered(proc):
        if pid_dir.name in skip:
            continue
        for task in _numbered(pid_dir / "task"):  # none if the process is gone meanwhile
            if task.name in skip_tids:
                continue
            status = _read(task / "status")
            allowed = None if status is None else _allowed(status)
            if allowed is None or cpu not in allowed:
                continue  # gone meanwhile, or not allowed there
            flags = _flags(_read(task / "stat") or "")
            if flags & PF_KTHREAD and (allowed == {cpu} or flags & PF_NO_SETAFFINITY):
                continue  # a per-CPU kernel thread, or one the kernel will not move
            comm = (_read(task / "comm") or "?").strip()
            found.append(f"{comm}[{task.name}]")
    return tuple(found)


def sharing_irqs(cpu: int, proc: Path) -> tuple[str, ...]:
    """Interrupts with a handler routed to ``cpu``: their affinity (``smp_affinity_list``)
    and, where the kernel shows it, their effective affinity include it. So an interrupt moved
    away (its effective affinity changes when it next fires) and a managed one that
    ``isolcpus=managed_irq,N`` keeps off the CPU (its mask unchanged) are not counted; one
    that irqbalance could move there later is not either (ban the CPU there:
    ``IRQBALANCE_BANNED_CPULIST``)."""
    found: list[str] = []
    for irq in _numbered(proc / "irq"):
        try:
            with os.scandir(irq) as it:
                handlers = sorted(e.name for e in it if e.is_dir())
        except OSError:
            continue  # freed meanwhile
        if not handlers:
            continue  # no handler: never raised
        lists = [_read(irq / f) for f in ("smp_affinity_list", "effective_affinity_list")]
        try:  # routed there: allowed there, and (where the kernel says) effectively there
            routed = lists[0] is not None and all(
                cpu in parse_cpu_list(text) for text in lists if text is not None
            )
        except ValueError:
            continue
        if routed:
            found.append(f"{irq.name} {','.join(handlers)}")
    return tuple(found)


def sharing_workqueues(cpu: int, sysfs: Path) -> tuple[str, ...]:
    """The unbound workqueues' CPU mask (``devices/virtual/workqueue/cpumask``, hexadecimal)
    when it includes ``cpu``: their kernel workers (writeback, ext4, ...) may run there."""
    text = _read(sysfs / "devices/virtual/workqueue/cpumask")
    if text is None:
        return ()
    try:
        mask = int(text.strip().replace(",", ""), 16)
    except ValueError:
        return ()
    return (f"unbound workqueues (cpumask {text.strip()})",) if mask >> cpu & 1 else ()


def cpu_online(cpu: int, sysfs: Path) -> bool:
    """``cpu`` is in ``devices/system/cpu/online`` (True when that file cannot be read)."""
    text = _read(sysfs / "devices/system/cpu/online")
    try:
        return text is None or cpu in parse_cpu_list(text)
    except ValueError:
        return True


def cpu_sharing(
    cpu: int,
    *,
    proc: Path = Path("/proc"),
    sysfs: Path = Path("/sys"),
    exclude_pids: Iterable[int] = (),
    exclude_tids: Iterable[int] = (),
) -> CpuSharing:
    """What shares ``cpu`` (module docstring), read from ``proc`` and ``sysfs``; leave out
    the processes ``exclude_pids`` and the threads ``exclude_tids`` (the loop's own)."""
    if not cpu_online(cpu, sysfs):
        return CpuSharing(cpu, (), (), online=False)
    threads = sharing_threads(cpu, proc, exclude_pids, exclude_tids)
    return CpuSharing(cpu, threads + sharing_workqueues(cpu, sysfs), sharing_irqs(cpu, proc))
