"""Tests of the fixed-rate loop timer on a manual clock (deterministic, no sleeping)."""

from __future__ import annotations

import pytest

from hil.runtime.clock import ManualClock
from hil.runtime.ratekeeper import Ratekeeper

PERIOD = 2_000_000


def test_deadlines_are_absolute() -> None:
    clock = ManualClock(1_000)
    rk = Ratekeeper(PERIOD, clock)
    rk.start()
    deadlines = []
    for _ in range(5):
        deadlines.append(rk.wait())
        clock.advance(300_000)  # the cycle's own work
    assert deadlines == [1_000 + k * PERIOD for k in range(1, 6)]
    assert rk.overruns == 0
    assert rk.cycle.summary().max_us == pytest.approx(300.0)


def test_overrun_skips_missed_deadlines() -> None:
    clock = ManualClock(0)
    rk = Ratekeeper(PERIOD, clock)
    rk.start()
    assert rk.wait() == PERIOD
    clock.advance(5 * PERIOD + 10)  # a very long cycle
    t = rk.wait()
    assert rk.overruns == 1
    assert rk.skipped == 5  # 2P..6P passed while the cycle ran
    assert t == 7 * PERIOD  # next future deadline on the original grid
    assert t % PERIOD == 0


def test_overrun_catch_up_serves_every_deadline() -> None:
    clock = ManualClock(0)
    rk = Ratekeeper(PERIOD, clock, catch_up=True)
    rk.start()
    rk.wait()
    clock.advance(3 * PERIOD)
    served = [rk.wait(), rk.wait(), rk.wait()]
    assert served == [2 * PERIOD, 3 * PERIOD, 4 * PERIOD]
    assert rk.skipped == 0
    assert rk.overruns == 1  # one stall, however many deadlines it served late


def test_each_stall_is_one_overrun_in_both_modes() -> None:
    """Three stalls of 4 periods each, with time to recover between them: three overruns,
    whether the missed deadlines are skipped or caught up."""
    for catch_up in (False, True):
        clock = ManualClock(0)
        rk = Ratekeeper(PERIOD, clock, catch_up=catch_up)
        rk.start()
        for k in range(60):
            rk.wait()
            clock.advance(100_000)  # the cycle's own work
            if k in (10, 30, 50):
                clock.advance(4 * PERIOD)
        assert rk.overruns == 3, catch_up
        assert rk.skipped == (0 if catch_up else 12), catch_up


def test_bad_period() -> None:
    with pytest.raises(ValueError, match="period_ns"):
        Ratekeeper(0, ManualClock())


def test_catch_up_gives_up_beyond_max_behind() -> None:
    clock = ManualClock(0)
    rk = Ratekeeper(PERIOD, clock, catch_up=True, max_behind=3)
    rk.start()
    rk.wait()
    clock.advance(2 * PERIOD + 10)  # 2 periods behind: caught up
    assert [rk.wait(), rk.wait()] == [2 * PERIOD, 3 * PERIOD]
    assert rk.skipped == 0
    clock.advance(10 * PERIOD)  # far behind: back on the next future deadline
    t = rk.wait()
    assert t > clock.now_ns() - PERIOD and t % PERIOD == 0
    assert rk.skipped >= 8
    with pytest.raises(ValueError, match="max_behind"):
        Ratekeeper(PERIOD, clock, catch_up=True, max_behind=0)


def test_a_loop_slower_than_its_period_counts_every_cycle_in_both_modes() -> None:
    """Every cycle takes 1.05 periods: no catch-up ever gains, so each late deadline is an
    overrun, skipped or caught up (counting a catch-up once let such a loop run 100 ms
    behind with 5 overruns in 5000 cycles, and the budget never acted)."""
    for catch_up in (False, True):
        clock = ManualClock(0)
        rk = Ratekeeper(PERIOD, clock, catch_up=catch_up, max_behind=50)
        rk.start()
        for _ in range(500):
            rk.wait()
            clock.advance(PERIOD + PERIOD // 20)
        assert rk.overruns >= 495, (catch_up, rk.overruns)


def test_a_catch_up_that_gains_is_one_overrun_one_that_loses_ground_counts() -> None:
    """A 10-period stall, caught up at 0.5 periods a cycle: one overrun; a cycle in the
    middle of it that takes 1.5 periods (the loop loses ground) is one more."""
    for slow_cycle, expected in ((False, 1), (True, 2)):
        clock = ManualClock(0)
        rk = Ratekeeper(PERIOD, clock, catch_up=True, max_behind=50)
        rk.start()
        rk.wait()
        clock.advance(10 * PERIOD)  # the stall
        for k in range(40):
            rk.wait()
            clock.advance(PERIOD * 3 // 2 if slow_cycle and k == 5 else PERIOD // 2)
        assert rk.skipped == 0
        assert rk.overruns == expected, slow_cycle
