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
from tests.wrapped_bus import WrappedBus


class _CorruptHeartbeats(WrappedBus):
    """The controller's valves bus, with the heartbeats numbered in ``which`` corrupted."""

    def __init__(self, inner: can.BusABC, which: set[int]) -> None:
        super().__init__(inner, "corrupt-hb")
        self.which, self.n = which, 0

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == 0x080:
            self.n += 1
            if self.n in self.which:
                data = bytes([msg.data[0] ^ 1]) + bytes(msg.data[1:])  # the CRC byte
                msg = can.Message(arbitration_id=0x080, data=data, is_extended_id=False)
        self.inner.send(msg, timeout)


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


class _DropHeartbeats(_CorruptHeartbeats):
    """The heartbeats numbered in ``which`` are lost (not sent)."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == 0x080:
            self.n += 1
            if self.n in self.which:
                return
        self.inner.send(msg, timeout)


def test_one_heartbeat_after_an_estop_does_not_revive_a_lost_one() -> None:
    """The heartbeat lost from 0.56 s, the E-stop pressed 0.5-1.0 s, one lone heartbeat at
    about 1.02 s: the consumer, never told of the loss while the E-stop was the cause, took
    that one frame as a live heartbeat (52 ms of no stop cause). It stays lost."""
    from plant_emulator.faults import FaultPlan
    from plant_emulator.valve_driver import ValveFault

    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 2.0)
    emu = EmulatorNode(
        RIG, CFG, scenario, memory_buses(net, "emulator"), None, FaultPlan.parse(["estop@0.5-1.0"])
    )
    buses = memory_buses(net, "controller")
    drop = _DropHeartbeats(buses["valves"], set(range(57, 121)) - {103})
    ctl = ControllerNode(
        RIG, CFG, scenario, {"valves": drop, "sensors": buses["sensors"]}, design(CFG, RIG)
    )
    causes = set()
    try:
        for k in range(560):
            _step(k, emu, ctl)
            if k >= 501:  # the E-stop released
                causes.add(emu.stop_cause)
    finally:
        close_all([*emu.buses.values(), drop, buses["sensors"]])
    assert causes == {ValveFault.HEARTBEAT_LOST}, causes
