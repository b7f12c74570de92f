"""Fixed-rate loop timer on absolute deadlines (after openpilot's ``Ratekeeper``).

Deadlines are ``t0 + k * period``: they never drift with the loop's own run time. A cycle that
finishes after its next deadline is an *overrun*. Missed deadlines are either skipped (the
schedule jumps to the next future deadline, default: a late controller should not burst) or
caught up (every deadline is served, back to back, while the loop is less than
``max_behind`` periods behind). Either way one stall is one overrun: while a catch-up gains
on the schedule (each late deadline served less late than the one before) its deadlines count
once, as the skip does; a late deadline that does not gain (the loop cannot keep up) counts
again, so a loop that is slower than its period counts every cycle in both modes.
"""

from __future__ import annotations

from hil.runtime.clock import Clock
from hil.runtime.stats import TimingStats


class Ratekeeper:
    """Keep a loop at ``period_ns`` on ``clock``; records lateness and cycle time.

    Parameters
    ----------
    period_ns : int
        Loop period in ns.
    clock : Clock
        Time source (`MonotonicClock` for real time, `ManualClock` in tests).
    catch_up : bool
        If True, serve every missed deadline; if False, skip to the next future one.
    max_behind : int
        With ``catch_up``: when the loop is more than this many periods behind, it skips to
        the next future deadline after all (counted in `skipped`), so a loop that cannot keep
        up does not fall further and further behind real time.
    """

    def __init__(
        self, period_ns: int, clock: Clock, *, catch_up: bool = False, max_behind: int = 10
    ) -> None:
        if period_ns <= 0:
            raise ValueError(f"period_ns must be > 0, got {period_ns}")
        if max_behind < 1:
            raise ValueError(f"max_behind must be >= 1, got {max_behind}")
        self.period_ns = period_ns
        self.clock = clock
        self.catch_up = catch_up
        self.max_behind = max_behind
        self.next_ns = clock.now_ns() + period_ns
        self.frame = 0
        self.overruns = 0
        self.skipped = 0
        self.lateness = TimingStats()
        self.cycle = TimingStats()
        self._cycle_start_ns: int | None = None
        self._catching_up = False  # the previous deadline was served late (catch-up only)
        self._behind_ns = 0  # how late, at the previous wait (while catching up)

    def start(self) -> int:
        """Restart the schedule: the first deadline is one period from now (returned, ns)."""
        self.next_ns = self.clock.now_ns() + self.period_ns
        self._cycle_start_ns = None
        return self.next_ns

    def wait(self) -> int:
        """End the current cycle, sleep to the next deadline, return the deadline (ns).

        The returned deadline is the time the cycle is *scheduled* at: pass it to the node's
        ``cycle(t_ns)`` so that timing logic sees the ideal schedule, while `lateness` records
        how late the wake-up really was.
        """
        now = self.clock.now_ns()
        if self._cycle_start_ns is not None:
            self.cycle.record(now - self._cycle_start_ns)
        if now > self.next_ns:
            late_ns = now - self.next_ns
            # a new stall, or a catch-up that lost ground: an overrun (a catch-up that gains
            # on the schedule is the same stall, counted once)
            if not self._catching_up or late_ns >= self._behind_ns:
                self.overruns += 1
            behind = late_ns // self.period_ns
            if not self.catch_up or behind >= self.max_behind:
                missed = behind + 1
                self.skipped += missed
                self.next_ns += missed * self.period_ns
                self._catching_up = False
            else:
                self._catching_up, self._behind_ns = True, late_ns
        else:
            self._catching_up = False
        deadline = self.next_ns
        self.clock.sleep_until(deadline)
        woke = self.clock.now_ns()
        self.lateness.record(woke - deadline)
        self._cycle_start_ns = woke
        self.next_ns = deadline + self.period_ns
        self.frame += 1
        return deadline
