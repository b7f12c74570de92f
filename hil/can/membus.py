"""An in-process CAN bus for running both nodes in one process: a python-can `BusABC`.

python-can's ``virtual`` interface deep-copies every frame for every receiver, which costs
more than the whole control law when both nodes of a lockstep run share one process.
`MemoryBus` delivers the sent `can.Message` object itself to every other bus of its
`MemoryNetwork` channel (senders never touch a frame after sending it), through thread-safe
`queue.SimpleQueue`s. Acceptance filters act at delivery, like a kernel filter
(`BusABC._apply_filters`): a frame a bus does not accept never enters its queue, and exact-ID
filters (the nodes' own, `hil.can.bus.can_filters`) are a set lookup.

No module-level state: a `MemoryNetwork` owns its channels, so tests and runs never meet.
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Any

import can
from can import BusABC


class MemoryNetwork:
    """A set of named channels; buses on the same channel see each other's frames."""

    def __init__(self) -> None:
        self._channels: dict[str, list[MemoryBus]] = {}
        self._lock = threading.Lock()

    def bus(self, channel: str, can_filters: Any = None) -> MemoryBus:
        """A new bus on ``channel`` (created on first use)."""
        b = MemoryBus(self, channel, can_filters=can_filters)
        with self._lock:
            self._channels.setdefault(channel, []).append(b)
        return b

    def peers(self, channel: str) -> list[MemoryBus]:
        """The buses on ``channel``."""
        with self._lock:
            return list(self._channels.get(channel, ()))

    def remove(self, bus: MemoryBus) -> None:
        """Detach ``bus`` from its channel."""
        with self._lock:
            members = self._channels.get(bus.channel_info, [])
            if bus in members:
                members.remove(bus)


class MemoryBus(BusABC):
    """One node's connection to a `MemoryNetwork` channel."""

    def __init__(self, network: MemoryNetwork, channel: str, can_filters: Any = None) -> None:
        self.network = network
        self.channel_info = channel
        self._queue: queue.SimpleQueue[can.Message] = queue.SimpleQueue()
        self._accept_all = True
        self._exact: frozenset[tuple[int, bool]] | None = None
        super().__init__(channel=channel, can_filters=can_filters)

    def _apply_filters(self, filters: Any) -> None:
        """Filter at delivery (python-can's hook for interfaces that filter themselves)."""
        self._accept_all = not filters
        self._exact = None
        if filters and all(_is_exact(f) for f in filters):
            self._exact = frozenset((f["can_id"], bool(f["extended"])) for f in filters)

    def accepts(self, msg: can.Message) -> bool:
        """True when ``msg`` passes this bus's acceptance filters."""
        if self._accept_all:
            return True
        if self._exact is not None:
            return (msg.arbitration_id, msg.is_extended_id) in self._exact
        return self._matches_filters(msg)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver ``msg`` to every other bus on the channel that accepts it (no copy)."""
        msg.timestamp = time.time()
        msg.channel = self.channel_info
        # membership changes only when a bus is opened or shut down; iterating the live list
        # without the lock is safe in CPython (a bus joining meanwhile just misses this frame)
        for peer in self.network._channels.get(self.channel_info, ()):
            if peer is not self and peer.accepts(msg):
                peer._queue.put(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """Next queued frame (already filtered at delivery)."""
        try:
            if timeout is None:
                return self._queue.get(), True
            if timeout <= 0:
                return self._queue.get_nowait(), True
            return self._queue.get(timeout=timeout), True
        except queue.Empty:
            return None, True

    def shutdown(self) -> None:
        """Leave the channel."""
        self.network.remove(self)
        super().shutdown()


def _is_exact(f: Any) -> bool:
    """A filter that matches one ID exactly: full mask and the ID type given."""
    if "extended" not in f:
        return False
    full = 0x1FFFFFFF if f["extended"] else 0x7FF
    return (f["can_mask"] & full) == full and f["can_id"] <= full
