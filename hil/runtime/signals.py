"""Stop signals turned into an event a loop checks, so a process told to go ends cleanly."""

from __future__ import annotations

import signal
import threading
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class StopSignals:
    """While entered, SIGINT, SIGTERM and SIGHUP set `event` instead of ending the process.

    A loop that checks `event` then ends between two cycles, and its caller leaves the
    valves safe and closes its logs (nothing logged is lost); `signum` says which signal came
    first. Entered from another thread it installs nothing (Python runs handlers in the main
    thread only): `event` is then set by whoever stops the loop.
    """

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signum: int | None = None
        self._old: dict[int, Any] = {}
        self._why = ""  # `stop`'s reason

    def _on_signal(self, signum: int, _frame: object) -> None:
        if self.signum is None and not self.event.is_set():
            self.signum = signum
        self.event.set()

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():  # elsewhere: event only
            self._old = {s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}
        return self

    def __exit__(self, *_exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)

    def stop(self, reason: str) -> None:
        """Stop as a signal would, for ``reason`` (a time limit, from any thread)."""
        if not self.event.is_set():
            self._why = reason
        self.event.set()

    @property
    def reason(self) -> str:
        """``"stopped by SIGTERM"``, `stop`'s reason, or empty if nothing stopped the loop."""
        if self.signum is not None:
            return f"stopped by {signal.Signals(self.signum).name}"
        return self._why
