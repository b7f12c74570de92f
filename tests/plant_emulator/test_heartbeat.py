"""The emulated drivers' heartbeat consumer: its age is that of the last heartbeat received."""

from __future__ import annotations

import can
import pytest

from controller.node import ControllerNode
from hil.can.membus import MemoryNetwork
from hil.runtime.loop import close_all
from hil.scenario import load_scenario
from hil.session import design, memory_buses
from plant_emulator.node import EmulatorNode
from tests.controller.test_node import CFG, RIG, _step


class _CorruptHeartbeats(can.BusABC):
    """The controller's valves bus, with the heartbeats numbered in ``which`` corrupted."""

    def __init__(self, inner: can.BusABC, which: set[int]) -> None:
        self.inner, self.which, self.n = inner, which, 0
        self.channel_info = "corrupt-hb"
        super().__init__(channel="corrupt-hb")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == 0x080:
            self.n += 1
            if self.n in self.which:
                data = bytes([msg.data[0] ^ 1]) + bytes(msg.data[1:])  # the CRC byte
                msg = can.Message(arbitration_id=0x080, data=data, is_extended_id=False)
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.inner.recv(timeout), False

    def shutdown(self) -> None:
        super().shutdown()
        self.inner.shutdown()


@pytest.mark.parametrize(("corrupted", "stops"), [(3, 0), (4, 0), (5, RIG.n_legs)])
def test_a_bad_heartbeat_is_one_not_received(corrupted: int, stops: int) -> None:
    """Heartbeats every 10 ms, timeout 50 ms. 3 corrupted (40 ms without one) sent the drivers
    SAFE: the debounce after the bad frames held the next two good ones back too. Now only
    more than 50 ms without a good heartbeat does (5 corrupted: 60 ms)."""
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 2.0)
    emu = EmulatorNode(RIG, CFG, scenario, memory_buses(net, "emulator"))
    buses = memory_buses(net, "controller")
    bad = _CorruptHeartbeats(buses["valves"], set(range(60, 60 + corrupted)))
    ctl = ControllerNode(
        RIG, CFG, scenario, {"valves": bad, "sensors": buses["sensors"]}, design(CFG, RIG)
    )
    try:
        for k in range(500):
            _step(k, emu, ctl)
    finally:
        close_all([*emu.buses.values(), bad, buses["sensors"]])
    assert emu.counters.safe_stops == stops
    assert emu.counters.rejected_by_reason.get("CRC") == corrupted
