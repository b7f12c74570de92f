"""Missed loop deadlines counted over a sliding window of the loop's schedule.

The safety supervisor (`controller.safety.check`, fault ``CYCLE_OVERRUN``) budgets missed
deadlines. Counted since the start, a long deployment would fault after any ``budget`` misses
however far apart (a few a day from host stalls add up); counted over a window, the fault
means what it is for: the loop does not keep up *now*. `OverrunWindow` turns the loop's running
total (`hil.runtime.ratekeeper.Ratekeeper.overruns`) into the number of misses within the last
``window_ns`` of schedule time. Time is passed in (the cycle's ``t_ns``), never read.
"""

from __future__ import annotations

from collections import deque


class OverrunWindow:
    """Missed deadlines within the last ``window_ns`` of schedule time (0: since the start).

    Parameters
    ----------
    window_ns : int
        Window length in ns; 0 counts every miss since the start (or the last `reset`).

    Notes
    -----
    `update` appends only when the total grew (one entry per cycle that saw new misses) and
    drops entries that left the window, so a loop without overruns allocates nothing.
    A miss seen at ``t`` counts while ``t > t_now - window_ns``.
    """

    def __init__(self, window_ns: int) -> None:
        if window_ns < 0:
            raise ValueError(f"window_ns must be >= 0, got {window_ns}")
        self.window_ns = window_ns
        self._seen: deque[tuple[int, int]] = deque()  # (t_ns, misses new at t_ns)
        self._total = 0  # the loop's total at the last update
        self._in_window = 0

    def reset(self) -> None:
        """Forget every miss (a new loop: its total starts again from 0)."""
        self._seen.clear()
        self._total = 0
        self._in_window = 0

    def update(self, total: int, t_ns: int) -> int:
        """Take the loop's running total at schedule time ``t_ns``; misses in the window.

        Parameters
        ----------
        total : int
            Missed deadlines since the loop started (non-decreasing; a smaller value means a
            new loop and restarts the count).
        t_ns : int
            The cycle's schedule time in ns (non-decreasing between calls).

        Returns
        -------
        int
            Misses within ``(t_ns - window_ns, t_ns]``, or all of them when ``window_ns`` is 0.
        """
        if total < self._total:
            self.reset()
        new = total - self._total
        self._total = total
        if self.window_ns == 0:
            return total
        if new:
            self._seen.append((t_ns, new))
            self._in_window += new
        seen = self._seen
        oldest = t_ns - self.window_ns
        while seen and seen[0][0] <= oldest:
            self._in_window -= seen.popleft()[1]
        return self._in_window
