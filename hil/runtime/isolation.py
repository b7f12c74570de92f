"""Who else may run on the real-time loop's CPU: other threads, and interrupts routed there.

A SCHED_FIFO loop on a kernel with preemption ``none`` or ``voluntary`` (`hil.runtime.kernel`)
waits, once woken, until the task on its CPU leaves kernel code, so a real-time node wants a
CPU of its own (docs/deploy.md, "An isolated CPU"; what it changed on the development VM:
docs/performance.md, "Session 11").

`cpu_sharing` lists what shares a CPU, from ``/proc`` and ``/sys``: threads whose affinity
admits the CPU (``Cpus_allowed_list`` of ``/proc/<pid>/task/<tid>/status``), except the
per-CPU kernel threads bound to it (``ksoftirqd/1``, ``migration/1``) and the kernel threads
the kernel does not let anyone move; the unbound workqueues when their CPU mask includes it;
and interrupts routed to it (``/proc/irq/<n>/smp_affinity_list`` and
``effective_affinity_list``). ``tuna --cpus=N --isolate`` (Debian package ``tuna``) and the
workqueue mask, or the kernel's ``isolcpus=N irqaffinity=<others>`` boot options, give an
isolated CPU.
"""

from __future__ import annotations

import contextlib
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

    @property
    def isolated(self) -> bool:
        """No other thread may run on the CPU and no interrupt is routed to it."""
        return not self.threads and not self.irqs

    def describe(self) -> str:
        """One line: ``CPU 1: isolated`` or ``CPU 1: shared with 57 threads (bash[12], ...)
        and 2 interrupts (36 virtio1-req.0, ...)``."""
        if self.isolated:
            return f"CPU {self.cpu}: isolated (no other thread, no interrupt)"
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


def sharing_threads(cpu: int, proc: Path, exclude_pids: Iterable[int]) -> tuple[str, ...]:
    """Threads (other than those of ``exclude_pids``) whose affinity admits ``cpu``, except the
    kernel threads bound to it alone and those the kernel does not let anyone move."""
    skip = {str(p) for p in exclude_pids}
    found: list[str] = []
    for pid_dir in sorted(proc.glob("[0-9]*"), key=lambda p: int(p.name)):
        if pid_dir.name in skip:
            continue
        for task in sorted(pid_dir.glob("task/[0-9]*"), key=lambda p: int(p.name)):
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
    """Interrupts with a handler routed to ``cpu``: both their affinity and, where the kernel
    shows it, their effective affinity include it (an interrupt moved away keeps its old
    effective affinity until it next fires)."""
    found: list[str] = []
    for irq in sorted(proc.glob("irq/[0-9]*"), key=lambda p: int(p.name)):
        handlers = sorted(p.name for p in irq.iterdir() if p.is_dir())
        if not handlers:
            continue  # no handler: never raised
        try:  # routed there, and not moved away (a move takes effect at the next interrupt)
            routed = all(
                cpu in parse_cpu_list(text)
                for name in ("smp_affinity_list", "effective_affinity_list")
                if (text := _read(irq / name)) is not None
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


def cpu_sharing(
    cpu: int,
    *,
    proc: Path = Path("/proc"),
    sysfs: Path = Path("/sys"),
    exclude_pids: Iterable[int] = (),
) -> CpuSharing:
    """What shares ``cpu`` (module docstring), read from ``proc`` and ``sysfs``."""
    threads = sharing_threads(cpu, proc, exclude_pids) + sharing_workqueues(cpu, sysfs)
    return CpuSharing(cpu, threads, sharing_irqs(cpu, proc))
