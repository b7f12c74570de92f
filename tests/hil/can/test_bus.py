"""The bus factory over python-can's virtual interface (hil/can/bus.py)."""

from __future__ import annotations

import time

import can
import pytest

from hil.can.bus import BusConfig, can_filters, open_bus, start_periodic
from hil.can.packer import Packer
from hil.can.parser import FrameResult, Parser
from hil.errors import BusError, ConfigError
from hil.runtime.loop import close_all
from hil.units import load_dataclass


def frame(i: int) -> can.Message:
    return can.Message(arbitration_id=i, data=b"\x01\x02", is_extended_id=i > 0x7FF)


def test_two_buses_on_one_channel_exchange_frames() -> None:
    """On an interface that filters in software (python-can's virtual) the bus is opened
    unfiltered (see the drain test below): every frame arrives, the node picks its own."""
    with (
        open_bus(BusConfig("virtual", "t-exchange"), []) as tx,
        open_bus(BusConfig("virtual", "t-exchange"), [0x101, 0x1ABCDE]) as rx,
    ):
        assert rx.filters is None
        for i in (0x100, 0x101, 0x102, 0x1ABCDE):
            tx.send(frame(i))
        got = [rx.recv(0.2) for _ in range(4)]
        assert [(m.arbitration_id, m.is_extended_id) for m in got if m] == [
            (0x100, False),
            (0x101, False),
            (0x102, False),
            (0x1ABCDE, True),
        ]
        assert rx.recv(0.05) is None


def test_receive_own_messages():
    with open_bus(BusConfig("virtual", "t-own", receive_own_messages=True), [0x10]) as bus:
        bus.send(frame(0x10))
        msg = bus.recv(0.2)
        assert msg is not None and msg.arbitration_id == 0x10


def test_filters_match_exactly():
    assert can_filters([0x101]) == [{"can_id": 0x101, "can_mask": 0x7FF, "extended": False}]
    assert can_filters([0x800])[0]["extended"] is True
    assert can_filters([])[0]["extended"] is True  # matches nothing the rig sends
    with pytest.raises(BusError, match="out of range"):
        can_filters([-1])


def test_bad_interface_name_is_one_line_bus_error():
    with pytest.raises(BusError) as info:
        open_bus(BusConfig("nosuchcan", "x"), [1])
    text = str(info.value)
    assert "\n" not in text and "unknown CAN interface 'nosuchcan'" in text
    assert "socketcan" in text and "virtual" in text


def test_unavailable_interface_is_one_line_bus_error():
    # no SocketCAN in this kernel / no device can9: either way one line naming the bus
    with pytest.raises(BusError) as info:
        open_bus(BusConfig("socketcan", "can9"), [1])
    assert "\n" not in str(info.value)
    assert str(info.value).startswith("cannot open CAN bus socketcan:can9: ")


def test_config_validation_and_toml_loading():
    cfg = load_dataclass(
        BusConfig,
        {"interface": "socketcan", "channel": "can0", "fd": True, "data_bitrate": 5_000_000},
        "bus.valves",
    )
    assert cfg == BusConfig("socketcan", "can0", fd=True, data_bitrate=5_000_000)
    with pytest.raises(ConfigError, match=r"bus\.valves\.data_bitrate: only valid with fd"):
        load_dataclass(
            BusConfig, {"interface": "x", "channel": "y", "data_bitrate": 2}, "bus.valves"
        )
    with pytest.raises(ConfigError, match="bitrate: must be in"):
        open_bus(BusConfig("virtual", "x", bitrate=0), [])
    with pytest.raises(ConfigError, match="unknown key 'baud'"):
        load_dataclass(BusConfig, {"interface": "x", "channel": "y", "baud": 1}, "bus.valves")


def test_fd_virtual_bus():
    cfg = BusConfig("virtual", "t-fd", fd=True, data_bitrate=5_000_000)
    with open_bus(cfg, [0x10]) as a, open_bus(cfg, [0x10]) as b:
        assert a.protocol is can.CanProtocol.CAN_FD
        a.send(
            can.Message(
                arbitration_id=0x10,
                data=b"\x00\x01",
                is_extended_id=False,
                is_fd=True,
                bitrate_switch=True,
            )
        )
        msg = b.recv(0.2)
        assert msg is not None and msg.is_fd


def test_periodic_send_with_refresher_keeps_counter_and_crc_valid(valves_db):
    packer = Packer(valves_db)
    parser = Parser(valves_db, ["ESTOP"], debounce=1, timeouts_s={"ESTOP": 10.0})
    with (
        open_bus(BusConfig("virtual", "t-periodic"), []) as tx,
        open_bus(BusConfig("virtual", "t-periodic"), [0x010]) as rx,
    ):
        msg = packer.pack("ESTOP", {"StopRequest": 0}, 0)
        task = start_periodic(
            tx, msg, 0.005, modifier=packer.refresher("ESTOP", lambda: {"StopRequest": 0})
        )
        results: list[FrameResult] = []
        deadline = time.monotonic() + 2.0
        while len(results) < 5 and time.monotonic() < deadline:
            got = rx.recv(0.1)
            if got is not None:
                results.append(parser.update(got, len(results)))
        task.stop()
    assert results == [FrameResult.OK] * 5
    with pytest.raises(BusError, match="period must be > 0"):
        start_periodic(tx, msg, 0.0)


def test_a_non_blocking_drain_reaches_every_queued_frame_on_a_software_filtering_bus() -> None:
    """python-can filters in software on most interfaces (pcan, virtual, ...): `recv(0)`
    returned None at the first foreign frame it dropped, with the node's frames still queued
    behind it (review: 1000 foreign frames/s left the controller ~1 s behind on PCAN). Such
    buses are opened unfiltered; the node ignores foreign IDs itself."""
    import uuid

    from hil.runtime.loop import drain

    channel = f"drain-{uuid.uuid4().hex[:8]}"
    rx = open_bus(BusConfig("virtual", channel), [0x201])
    tx = can.Bus(interface="virtual", channel=channel)
    try:
        assert rx.filters is None
        for _ in range(5):
            tx.send(can.Message(arbitration_id=0x123, data=b"\0" * 8, is_extended_id=False))
        tx.send(can.Message(arbitration_id=0x201, data=b"\1" * 8, is_extended_id=False))

        class Node:
            def __init__(self) -> None:
                self.buses = {"sensors": rx}
                self.got: list[int] = []

            def on_frame(self, bus: str, msg: can.Message, t_ns: int) -> None:
                self.got.append(msg.arbitration_id)

        node = Node()
        drain(node, 0)  # type: ignore[arg-type]
        assert 0x201 in node.got
    finally:
        close_all([rx, tx])
