"""Tests of `hil.runtime.isolation`: what shares a CPU, read from a /proc and /sys tree."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hil.runtime.isolation import (
    PF_KTHREAD,
    PF_NO_SETAFFINITY,
    CpuSharing,
    cpu_sharing,
    parse_cpu_list,
)


def test_parse_cpu_list_reads_the_kernels_list_format() -> None:
    assert parse_cpu_list("0-2,5\n") == {0, 1, 2, 5}
    assert parse_cpu_list("1") == {1}
    assert parse_cpu_list("") == frozenset()


@pytest.mark.parametrize("text", ["a", "3-1", "-1", "1-x"])
def test_parse_cpu_list_refuses_malformed_lists(text: str) -> None:
    with pytest.raises(ValueError):
        parse_cpu_list(text)


def _thread(proc: Path, pid: int, tid: int, comm: str, allowed: str, flags: int = 0) -> None:
    task = proc / str(pid) / "task" / str(tid)
    task.mkdir(parents=True)
    (task / "comm").write_text(comm + "\n")
    status = f"Name:\t{comm}\nCpus_allowed:\tff\nCpus_allowed_list:\t{allowed}\n"
    (task / "status").write_text(status)
    # the comm field may hold spaces and parentheses: the flags are field 9 of the whole line
    (task / "stat").write_text(f"{tid} ({comm}) S 2 0 0 0 -1 {flags} 0 0 0 0 1 2\n")


def _irq(proc: Path, n: int, handler: str | None, eff: str | None, smp: str = "0-1") -> None:
    d = proc / "irq" / str(n)
    d.mkdir(parents=True)
    (d / "smp_affinity_list").write_text(smp + "\n")
    if eff is not None:
        (d / "effective_affinity_list").write_text(eff + "\n")
    if handler is not None:
        (d / handler).mkdir()


@pytest.fixture
def tree(tmp_path: Path) -> tuple[Path, Path]:
    proc, sysfs = tmp_path / "proc", tmp_path / "sys"
    _thread(proc, 100, 100, "bash", "0-1")  # a user thread allowed anywhere: shares CPU 1
    _thread(proc, 100, 101, "bash worker", "0")  # moved to CPU 0: does not
    _thread(proc, 7, 7, "ksoftirqd/1", "1", PF_KTHREAD)  # per-CPU kernel thread: cannot move
    _thread(proc, 8, 8, "kworker/u8:1 (x)", "0-1", PF_KTHREAD | PF_NO_SETAFFINITY)  # refused
    _thread(proc, 9, 9, "kdamond.0", "0-1", PF_KTHREAD)  # a kernel thread that can be moved
    _thread(proc, 200, 200, "rt", "1")  # a user thread pinned to CPU 1: shares it
    _thread(proc, 300, 300, "self", "0-1")  # the caller, excluded
    _irq(proc, 24, "ACPI:Ged", eff="1")
    _irq(proc, 25, None, eff="1")  # no handler: never raised
    _irq(proc, 26, "ttyS0", eff="0", smp="0-1")  # effectively elsewhere (isolcpus=managed_irq)
    _irq(proc, 27, "virtio1-req.0", eff=None, smp="1")  # no effective file: the mask says
    _irq(proc, 28, "virtio0-inflate", eff="1", smp="0")  # moved away, not fired since
    wq = sysfs / "devices/virtual/workqueue"
    wq.mkdir(parents=True)
    (wq / "cpumask").write_text("3\n")
    (sysfs / "devices/system/cpu").mkdir(parents=True)
    (sysfs / "devices/system/cpu/online").write_text("0-3\n")
    return proc, sysfs


def test_cpu_sharing_lists_movable_threads_routed_irqs_and_workqueues(
    tree: tuple[Path, Path],
) -> None:
    proc, sysfs = tree
    s = cpu_sharing(1, proc=proc, sysfs=sysfs, exclude_pids=[300])
    assert s.threads == (
        "kdamond.0[9]",
        "bash[100]",
        "rt[200]",
        "unbound workqueues (cpumask 3)",
    )
    assert s.irqs == ("24 ACPI:Ged", "27 virtio1-req.0")
    assert not s.isolated
    assert s.describe() == (
        "CPU 1: shared with 4 threads (kdamond.0[9], bash[100], rt[200], ...) and 2 interrupts "
        "(24 ACPI:Ged, 27 virtio1-req.0)"
    )


def test_one_thread_of_a_process_can_be_left_out(tree: tuple[Path, Path]) -> None:
    """The loop's own thread is left out, not the rest of its process: `sched_setaffinity`
    pins the calling thread only, and a thread started before keeps every CPU."""
    proc, sysfs = tree
    _thread(proc, 300, 301, "self timer", "0-1")
    s = cpu_sharing(1, proc=proc, sysfs=sysfs, exclude_tids=[300])
    assert "self timer[301]" in s.threads and "self[300]" not in s.threads


def test_a_cpu_that_is_not_online_is_not_isolated(tree: tuple[Path, Path]) -> None:
    proc, sysfs = tree
    s = cpu_sharing(63, proc=proc, sysfs=sysfs)
    assert (s.online, s.isolated, s.describe()) == (False, False, "CPU 63: not online")


def test_a_process_gone_between_two_reads_is_skipped(tree: tuple[Path, Path]) -> None:
    """/proc/<pid> listed, its task folder gone (the process exited): skipped, no error."""
    import shutil

    proc, sysfs = tree
    shutil.rmtree(proc / "100" / "task")
    (proc / "irq" / "99").write_text("")  # not a folder: as an interrupt freed meanwhile
    s = cpu_sharing(1, proc=proc, sysfs=sysfs)
    assert not any(t.startswith("bash[") for t in s.threads)


def test_a_cpu_with_nothing_else_is_isolated(tree: tuple[Path, Path]) -> None:
    proc, sysfs = tree
    (sysfs / "devices/virtual/workqueue/cpumask").write_text("1\n")
    s = cpu_sharing(3, proc=proc, sysfs=sysfs)
    assert s == CpuSharing(3, (), ())
    assert s.isolated
    assert s.describe() == "CPU 3: isolated (only its own per-CPU kernel threads)"


def test_the_workqueue_mask_without_the_cpu_is_not_listed(tree: tuple[Path, Path]) -> None:
    proc, sysfs = tree
    (sysfs / "devices/virtual/workqueue/cpumask").write_text("1\n")  # CPU 0 only
    assert "unbound workqueues (cpumask 1)" not in cpu_sharing(1, proc=proc, sysfs=sysfs).threads
    assert "unbound workqueues (cpumask 1)" in cpu_sharing(0, proc=proc, sysfs=sysfs).threads


def test_this_machine_is_read_and_the_caller_left_out() -> None:
    import threading

    cpu = min(os.sched_getaffinity(0))
    tid = threading.get_native_id()
    s = cpu_sharing(cpu, exclude_tids=[tid])
    assert not any(t.endswith(f"[{tid}]") for t in s.threads)
    mine = cpu_sharing(cpu)  # not excluded: this very thread is allowed on the CPU
    assert f"[{tid}]" in " ".join(mine.threads)
