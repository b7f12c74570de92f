"""Tests of the real-time settings: every requested setting is reported, applied or not."""

from __future__ import annotations

import gc
import os
import subprocess
import sys

import pytest

from hil.runtime.realtime import RealtimeSettings, apply_realtime


def test_nothing_requested_reports_nothing() -> None:
    assert apply_realtime(RealtimeSettings()) == []


def test_each_requested_setting_is_reported() -> None:
    cpus = tuple(sorted(os.sched_getaffinity(0)))
    try:
        reports = apply_realtime(RealtimeSettings(cpu_affinity=cpus[:1], freeze_gc=True))
        assert [r.setting.split()[0] for r in reports] == ["CPU", "garbage"]
        assert all(r.applied for r in reports)
        assert os.sched_getaffinity(0) == set(cpus[:1])
        assert not gc.isenabled()
    finally:
        os.sched_setaffinity(0, set(cpus))
        gc.unfreeze()
        gc.enable()


def test_impossible_setting_is_reported_not_raised() -> None:
    (report,) = apply_realtime(RealtimeSettings(cpu_affinity=(4096,)))
    assert not report.applied
    assert "not applied" in report.detail


def _two_cpus() -> tuple[int, int]:
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        pytest.skip("needs two CPUs to move a helper off one of them")
    return cpus[0], cpus[1]


def test_helpers_are_kept_off_the_loops_cpus() -> None:
    loop_cpu, other = _two_cpus()
    mine = os.sched_getaffinity(0)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        reports = apply_realtime(RealtimeSettings(cpu_affinity=(loop_cpu,)), [child.pid])
        assert [(r.setting, r.applied) for r in reports] == [
            (f"CPU affinity {loop_cpu}", True),
            (f"log writers kept off CPU {loop_cpu}", True),
        ]
        assert os.sched_getaffinity(child.pid) == mine - {loop_cpu}
        assert other in os.sched_getaffinity(child.pid)
        assert os.sched_getaffinity(0) == {loop_cpu}
    finally:
        os.sched_setaffinity(0, mine)
        child.kill()
        child.wait()


def test_a_helper_with_no_other_cpu_is_reported_not_moved() -> None:
    loop_cpu, _ = _two_cpus()
    mine = os.sched_getaffinity(0)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        os.sched_setaffinity(child.pid, {loop_cpu})
        reports = apply_realtime(RealtimeSettings(cpu_affinity=(loop_cpu,)), [child.pid])
        assert not reports[1].applied
        assert reports[1].detail == "not applied: no other CPU for them"
        assert os.sched_getaffinity(child.pid) == {loop_cpu}
    finally:
        os.sched_setaffinity(0, mine)
        child.kill()
        child.wait()


def test_helpers_are_left_alone_without_cpu_affinity() -> None:
    assert apply_realtime(RealtimeSettings(freeze_gc=False), [os.getpid()]) == []
