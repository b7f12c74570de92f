"""The node loop: read -> update -> write, in real time or in lockstep.

A node (controller or emulator) implements `Node`. The same node code runs under two timing
modes:

- `run_realtime`: a `Ratekeeper` on the monotonic clock wakes the node every period; it drains
  whatever frames arrived (non-blocking) and runs its cycle for the scheduled time.
- `run_lockstep`: virtual time ``t = step * period``; before each cycle the node waits until it
  has received every frame its peer sends for that step (`Node.expected`), so a run is
  deterministic whatever the CPU speed. If the peer stays silent for ``timeout_s`` of wall time
  the node steps on without its frames (virtual time keeps running, as a real rig's would):
  its own checks then see the frames missing and react, exactly as they would in real time.
  After the first such timeout the peer counts as lost and later waits are short.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import can

from hil.runtime.clock import Clock, MonotonicClock
from hil.runtime.ratekeeper import Ratekeeper


class Node(Protocol):
    """What the loop drives."""

    buses: Mapping[str, can.BusABC]

    def on_frame(self, bus: str, msg: can.Message, t_ns: int) -> None:
        """Take one received frame (``t_ns``: the node's time when it was read)."""
        ...

    def expected(self, step: int) -> Mapping[str, frozenset[int]]:
        """Arbitration IDs per bus the peer sends for ``step`` (lockstep only)."""
        ...

    def cycle(self, step: int, t_ns: int) -> None:
        """Update and write for ``step`` at time ``t_ns``."""
        ...

    def finished(self) -> bool:
        """True when the node has nothing more to do."""
        ...


@dataclass
class LoopStats:
    """What a loop reports at the end."""

    steps: int = 0
    peer_timeouts: int = 0
    peer_lost: bool = False


def bus_failed(node: Node, name: str, err: BaseException, t_ns: int) -> None:
    """A ``recv`` that raised: the node's ``on_bus_error`` (the controller latches a fault),
    or, for a node without one, the error itself."""
    handler = getattr(node, "on_bus_error", None)
    if handler is None:
        raise err
    handler(name, "recv", err, t_ns)


def drain(node: Node, t_ns: int) -> int:
    """Hand every frame waiting on the node's buses to it, without blocking; returns the count.

    A bus whose ``recv`` raises (`can.CanError`, `OSError`) goes to `bus_failed`.
    """
    n = 0
    for name, bus in node.buses.items():
        try:
            while (msg := bus.recv(0.0)) is not None:
                node.on_frame(name, msg, t_ns)
                n += 1
        except (can.CanError, OSError) as err:
            bus_failed(node, name, err, t_ns)
    return n


#: Longest single blocking read of `wait_for` when it also watches a stop event, s.
WAIT_SLICE_S = 0.1


def wait_for(
    node: Node,
    expected: Mapping[str, frozenset[int]],
    t_ns: int,
    timeout_s: float,
    stop: threading.Event | None = None,
) -> bool:
    """Receive until every expected ID arrived on its bus or ``timeout_s`` passed (wall time).

    Every frame received meanwhile is handed to the node. Returns True if all arrived. With
    ``stop``, the wait is read in slices of `WAIT_SLICE_S` and ends (False) once it is set:
    a node told to stop does not sit out a long lockstep timeout first.
    """
    deadline = time.monotonic() + timeout_s
    for name, ids in expected.items():
        missing = set(ids)
        bus = node.buses[name]
        while missing:
            # past the deadline this is still a non-blocking read: a frame already waiting
            # is never missed because the process was descheduled
            remaining = deadline - time.monotonic()
            wait = max(0.0, remaining if stop is None else min(remaining, WAIT_SLICE_S))
            try:
                msg = bus.recv(wait)
            except (can.CanError, OSError) as err:
                bus_failed(node, name, err, t_ns)
                return False
            if msg is None:
                if stop is not None and remaining > WAIT_SLICE_S and not stop.is_set():
                    continue  # a slice of the wait, not its end
                return False
            node.on_frame(name, msg, t_ns)
            missing.discard(msg.arbitration_id)
    drain(node, t_ns)
    return True


def run_lockstep(
    node: Node,
    period_ns: int,
    *,
    timeout_s: float = 2.0,
    lost_timeout_s: float = 0.05,
    start_timeout_s: float = 60.0,
    stop: threading.Event | None = None,
    max_steps: int | None = None,
) -> LoopStats:
    """Run ``node`` in lockstep virtual time until it is finished or ``stop`` is set.

    Until the peer has been heard once, waits last up to ``start_timeout_s`` (a peer still
    starting up: imports take tens of seconds on a slow machine), so neither node runs ahead
    in virtual time alone. Start the controller first: its first cycle then sees the
    emulator's first frames, exactly as in an in-process run.
    """
    stats = LoopStats()
    step = 0
    heard = False
    while not node.finished() and not (stop is not None and stop.is_set()):
        if max_steps is not None and step >= max_steps:
            break
        t_ns = step * period_ns
        expected = node.expected(step)
        wait = timeout_s
        if not heard:
            wait = start_timeout_s  # the peer may still be starting up
        elif stats.peer_lost:
            wait = lost_timeout_s
        if expected and not wait_for(node, expected, t_ns, wait, stop):
            stats.peer_timeouts += 1
            stats.peer_lost = True
        elif expected:
            stats.peer_lost = False
            heard = True
        node.cycle(step, t_ns)
        step += 1
    stats.steps = step
    return stats


def run_realtime(
    node: Node,
    period_ns: int,
    *,
    clock: Clock | None = None,
    stop: threading.Event | None = None,
    max_steps: int | None = None,
    idle: Sequence[Callable[[], None]] = (),
) -> Ratekeeper:
    """Run ``node`` on absolute deadlines every ``period_ns``; returns the loop's `Ratekeeper`.

    The node's time is the scheduled deadline relative to the start, so a node sees the same
    ``t_ns`` sequence as in lockstep; lateness and cycle times are in the Ratekeeper's stats.
    ``idle`` calls run after each cycle, in the period's slack (the log's `LogWriter.pump`).
    """
    rk = Ratekeeper(period_ns, clock or MonotonicClock())
    t0 = rk.start()  # the first deadline is t = 0
    step = 0
    while not node.finished() and not (stop is not None and stop.is_set()):
        if max_steps is not None and step >= max_steps:
            break
        deadline = rk.wait()
        t_ns = deadline - t0
        note = getattr(node, "note_overruns", None)
        if note is not None:
            note(rk.overruns)
        drain(node, t_ns)
        node.cycle(round(t_ns / period_ns), t_ns)
        for call in idle:
            call()
        step += 1
    return rk


def close_all(buses: Iterable[can.BusABC]) -> None:
    """Shut every bus down, ignoring errors from ones already gone."""
    for bus in buses:
        with contextlib.suppress(Exception):  # shutting down: nothing left to report to
            bus.shutdown()
