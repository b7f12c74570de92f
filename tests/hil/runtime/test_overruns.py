"""Tests of hil.runtime.overruns: missed deadlines over a sliding window of schedule time."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hil.runtime.overruns import OverrunWindow

MS = 1_000_000


def test_window_zero_counts_since_the_start() -> None:
    w = OverrunWindow(0)
    assert [w.update(total, k * MS) for k, total in enumerate([0, 1, 1, 3, 3])] == [0, 1, 1, 3, 3]
    assert w.update(3, 10_000 * MS) == 3  # never forgets


def test_misses_leave_the_window_after_window_ns() -> None:
    w = OverrunWindow(10 * MS)
    assert w.update(1, 0) == 1
    assert w.update(3, 5 * MS) == 3  # two more at 5 ms
    assert w.update(3, 9 * MS) == 3
    assert w.update(3, 10 * MS) == 2  # the one at 0 is out: (0, 10] ms holds only 5 ms
    assert w.update(4, 14 * MS) == 3
    assert w.update(4, 15 * MS) == 1  # 5 ms left; the one at 14 ms stays
    assert w.update(4, 24 * MS) == 0


def test_a_smaller_total_is_a_new_loop() -> None:
    w = OverrunWindow(10 * MS)
    w.update(5, 0)
    assert w.update(1, 2 * MS) == 1
    assert w.update(1, 20 * MS) == 0


def test_negative_window_is_refused() -> None:
    with pytest.raises(ValueError, match="window_ns must be >= 0"):
        OverrunWindow(-1)


@given(
    st.integers(1, 50).map(lambda n: n * MS),
    st.lists(st.tuples(st.integers(0, 3), st.integers(0, 4)), min_size=1, max_size=200),
)
def test_count_equals_brute_force_over_the_history(
    window_ns: int, steps: list[tuple[int, int]]
) -> None:
    """Against a recount of every miss in (t - window, t], at every update."""
    w = OverrunWindow(window_ns)
    t, total = 0, 0
    history: list[tuple[int, int]] = []  # (t_ns, new misses)
    for dt_ms, new in steps:
        t += dt_ms * MS
        total += new
        history.append((t, new))
        expected = sum(n for tk, n in history if tk > t - window_ns)
        assert w.update(total, t) == expected
