"""Tests of hil.can.membus: the in-process bus of embedded runs."""

from __future__ import annotations

import can

from hil.can.bus import can_filters
from hil.can.membus import MemoryNetwork


def _msg(i: int, extended: bool = False) -> can.Message:
    return can.Message(arbitration_id=i, is_extended_id=extended, data=b"\x01")


def test_frames_reach_every_other_bus_not_the_sender() -> None:
    net = MemoryNetwork()
    a, b, c = net.bus("x"), net.bus("x"), net.bus("x")
    other = net.bus("y")
    m = _msg(0x101)
    a.send(m)
    assert b.recv(0.0) is m and c.recv(0.0) is m  # the object itself, no copy
    assert a.recv(0.0) is None and other.recv(0.0) is None
    assert b.recv(0.01) is None  # a timeout gives None


def test_exact_filters_drop_other_ids_at_delivery() -> None:
    net = MemoryNetwork()
    tx = net.bus("x")
    rx = net.bus("x", can_filters([0x201, 0x18FF0001]))
    for i, ext in ((0x101, False), (0x201, False), (0x201, True), (0x18FF0001, True)):
        tx.send(_msg(i, ext))
    got = [(m.arbitration_id, m.is_extended_id) for m in iter(lambda: rx.recv(0.0), None)]
    assert got == [(0x201, False), (0x18FF0001, True)]
    assert rx._queue.empty()  # filtered frames never entered the queue


def test_masked_filters_and_no_filters() -> None:
    net = MemoryNetwork()
    tx = net.bus("x")
    masked = net.bus("x", [{"can_id": 0x200, "can_mask": 0x700}])  # 0x200..0x2FF, any type
    everything = net.bus("x")
    for i in (0x1FF, 0x210, 0x2FF, 0x300):
        tx.send(_msg(i))
    assert [m.arbitration_id for m in iter(lambda: masked.recv(0.0), None)] == [0x210, 0x2FF]
    assert len(list(iter(lambda: everything.recv(0.0), None))) == 4
    masked.set_filters(None)  # filters can change at run time, as on any python-can bus
    tx.send(_msg(0x1FF))
    assert masked.recv(0.0) is not None


def test_shutdown_leaves_the_channel() -> None:
    net = MemoryNetwork()
    a, b = net.bus("x"), net.bus("x")
    b.shutdown()
    assert net.peers("x") == [a]
    a.send(_msg(1))
    assert b._queue.empty()
