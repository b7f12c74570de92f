"""A python-can bus in front of another, for tests that tamper with what one node sends."""

from __future__ import annotations

import can


class WrappedBus(can.BusABC):
    """Forwards to ``inner``; a subclass changes `send` (drop, corrupt) to play a fault."""

    def __init__(self, inner: can.BusABC, name: str) -> None:
        self.inner = inner
        self.channel_info = name
        super().__init__(channel=name)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.inner.recv(timeout), False

    def shutdown(self) -> None:
        super().shutdown()
        self.inner.shutdown()
