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
