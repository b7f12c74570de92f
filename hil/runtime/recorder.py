"""What a node's loop hands to the log, behind a small interface.

Nodes call a `Recorder` from their loop; the MCAP log writer implements it off the control
thread (bounded queue, never blocking). `NullRecorder` drops everything (logging off);
`MemoryRecorder` keeps everything in lists (tests).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import can


class Recorder(Protocol):
    """Sink for raw frames, structured records and events; must never block the caller."""

    def frame(self, bus: str, msg: can.Message, t_ns: int, tx: bool) -> None:
        """A raw frame seen (``tx=False``) or sent (``tx=True``) on ``bus`` at ``t_ns``."""
        ...

    def record(self, topic: str, t_ns: int, data: dict[str, Any]) -> None:
        """One JSON-able record on ``topic`` (e.g. ``/controller/state``)."""
        ...

    def event(self, t_ns: int, level: str, name: str, message: str) -> None:
        """A state change, fault or check failure (``level``: DEBUG/INFO/WARNING/ERROR)."""
        ...


class NullRecorder:
    """Drops everything."""

    def frame(self, bus: str, msg: can.Message, t_ns: int, tx: bool) -> None:
        """Drop."""

    def record(self, topic: str, t_ns: int, data: dict[str, Any]) -> None:
        """Drop."""

    def event(self, t_ns: int, level: str, name: str, message: str) -> None:
        """Drop."""


@dataclass
class MemoryRecorder:
    """Keeps everything in memory (for tests)."""

    frames: list[tuple[str, can.Message, int, bool]] = field(default_factory=list)
    records: list[tuple[str, int, dict[str, Any]]] = field(default_factory=list)
    events: list[tuple[int, str, str, str]] = field(default_factory=list)

    def frame(self, bus: str, msg: can.Message, t_ns: int, tx: bool) -> None:
        """Keep the frame."""
        self.frames.append((bus, msg, t_ns, tx))

    def record(self, topic: str, t_ns: int, data: dict[str, Any]) -> None:
        """Keep the record."""
        self.records.append((topic, t_ns, data))

    def event(self, t_ns: int, level: str, name: str, message: str) -> None:
        """Keep the event."""
        self.events.append((t_ns, level, name, message))


class EventEcho:
    """Forwards everything to ``inner`` and also prints each event as one stdout line.

    ``HIL-EVENT <t_s> <LEVEL> <name>: <message>``: how an operator (and the supervisor or a
    test) sees state changes and faults as they happen. Events are rare (transitions, faults,
    rejected frames), never one per cycle, so this is no I/O in the steady-state loop.
    """

    PREFIX = "HIL-EVENT"

    def __init__(self, inner: Recorder, max_per_name: int = 20) -> None:
        self.inner = inner
        self.max_per_name = max_per_name
        self._printed: dict[str, int] = {}
        self._echo = True  # until stdout fails

    def frame(self, bus: str, msg: can.Message, t_ns: int, tx: bool) -> None:
        """Forward."""
        self.inner.frame(bus, msg, t_ns, tx)

    def record(self, topic: str, t_ns: int, data: dict[str, Any]) -> None:
        """Forward."""
        self.inner.record(topic, t_ns, data)

    def event(self, t_ns: int, level: str, name: str, message: str) -> None:
        """Forward and print; a stdout that fails (its reader gone: a closed ssh session, a
        restarted journald, a killed ``| tee``) ends the echo, never the caller's cycle."""
        self.inner.event(t_ns, level, name, message)
        n = self._printed.get(name, 0) + 1
        self._printed[name] = n
        if n <= self.max_per_name and self._echo:
            more = " (further such events only in the log)" if n == self.max_per_name else ""
            try:
                print(f"{self.PREFIX} {t_ns / 1e9:.6f} {level} {name}: {message}{more}", flush=True)
            except (OSError, ValueError) as err:  # BrokenPipeError; a closed stdout
                self._echo = False
                self.inner.event(t_ns, "WARNING", "echo", f"stdout failed, echo stopped: {err}")
