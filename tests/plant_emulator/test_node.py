"""Tests of plant_emulator.node: what the emulator's cycle computes and sends."""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import can
import numpy as np
import pytest

from controller.reference import Sinusoid
from hil.can.database import load_bus
from hil.can.membus import MemoryNetwork
from hil.can.packer import Packer
from hil.config import load_rig
from hil.errors import ConfigError
from hil.nodeconfig import NodeConfig, with_changes
from hil.runtime.loop import close_all
from hil.runtime.recorder import MemoryRecorder
from hil.scenario import LegScenario, Scenario, load_scenario
from hil.session import memory_buses
from plant_emulator.faults import FaultPlan
from plant_emulator.hydraulics import P1, P2, XV, YDOT, Y
from plant_emulator.node import TRUTH_TOPIC, VALVE_MODES, EmulatorNode
from plant_emulator.valve_driver import DriverState, ValveCommand, ValveFault, ValveMode, ValveState

RIG = load_rig()
CFG = with_changes(NodeConfig(), loop={"mode": "lockstep"})


@contextmanager
def _node(
    scenario: Scenario, recorder: MemoryRecorder | None = None
) -> Iterator[tuple[EmulatorNode, dict[str, can.BusABC]]]:
    """An emulator on in-process buses and the controller's side of them (shut down after)."""
    net = MemoryNetwork()
    buses = memory_buses(net, "emulator")
    peer = memory_buses(net, "controller")
    try:
        yield EmulatorNode(RIG, CFG, scenario, buses, recorder), peer
    finally:
        close_all([*buses.values(), *peer.values()])


def test_load_forces_are_each_legs_sinusoid() -> None:
    loads = [
        Sinusoid(6000.0, math.pi / 4),
        Sinusoid(-2500.0, 3.1, phase_rad=0.7),
        Sinusoid(800.0, 12.0, phase_rad=-2.0, offset=-150.0),
        Sinusoid(0.0, 0.0, offset=321.5),
    ]
    legs = tuple(LegScenario(Sinusoid(0.0, 0.0), f, f) for f in loads)
    with _node(Scenario("loads", 10.0, legs)) as (node, _):
        for t_s in np.linspace(-1.0, 40.0, 997).tolist():
            want = [float(f.value(t_s)) for f in loads]
            np.testing.assert_allclose(node.load_forces(t_s), want, rtol=1e-15, atol=1e-12)


def test_load_forces_are_the_array_form_bit_for_bit() -> None:
    """math.sin per leg = numpy's sin on the legs' array (the node's former form) at the mid
    times of every cycle of the paper run, for a few scenario time zeros."""
    scenario = load_scenario("paper", RIG.n_legs, 40.0)
    loads = [leg.load for leg in scenario.legs]
    amp, omega, phase, offset = (
        np.array([getattr(f, name) for f in loads])
        for name in ("amplitude", "omega_rad_s", "phase_rad", "offset")
    )
    period_ns = CFG.loop.period_ns
    with _node(scenario) as (node, _):
        for t0_ns in (0, 3 * period_ns, 1_234_567_890):
            for k in range(1, round(40.0e9 / period_ns) + 1, 7):
                t_s = (k * period_ns - period_ns / 2 - t0_ns) / 1e9
                want = amp * np.sin(omega * t_s + phase) + offset
                got = np.array(node.load_forces(t_s))
                assert got.tobytes() == want.tobytes(), t_s


def test_frames_carry_the_state_saturated_at_the_signal_ranges() -> None:
    with _node(load_scenario("paper", RIG.n_legs, 1.0)) as (node, peer):
        lim = RIG.valve.spool_limit
        x = node.plant.x
        x[:, Y] = [0.5, -9.0, 9.0, -1.25]  # m; the sensor's range is +/-8 m
        x[:, YDOT] = [0.1, -4.0, 4.0, 0.0]  # m/s; +/-3.2 m/s
        x[:, P1] = [1e6, 2e6, 3e6, 4e6]
        x[:, P2] = [5e6, 6e6, 7e6, 8e6]
        x[:, XV] = [0.5 * lim, -lim, lim, -0.25 * lim]
        node.cycle(0, 0)
        got: dict[str, Any] = {}
        for role in ("valves", "sensors"):
            db = load_bus(role)
            bus = peer[role]
            while (msg := bus.recv(0.0)) is not None:
                m = db.get_message_by_frame_id(msg.arbitration_id)
                got[m.name] = m.decode(bytes(msg.data), decode_choices=False)
    for i in range(RIG.n_legs):
        pos, pres, status = got[f"POS_{i + 1}"], got[f"PRES_{i + 1}"], got[f"VALVE_STATUS_{i + 1}"]
        assert pos["Position"] == np.clip(x[i, Y], -8.0, 8.0)
        assert abs(pos["Velocity"] - np.clip(x[i, YDOT], -3.2, 3.2)) <= 0.5e-4
        assert abs(pres["P1"] - x[i, P1]) <= 1e3 and abs(pres["P2"] - x[i, P2]) <= 1e3
        assert abs(status["SpoolActual"] - 100.0 * x[i, XV] / lim) <= 0.005
        assert status["State"] == 0 and status["FaultCode"] == 0  # INIT before the first step
    assert got["ESTOP"]["StopRequest"] == 0


def test_valve_modes_cover_the_mode_signal_range() -> None:
    """Every value the parser lets through (the DBC range of ``Mode``) indexes its mode."""
    sig = load_bus("valves").get_message_by_name("VALVE_CMD_1").get_signal_by_name("Mode")
    assert sig.minimum == 0 and sig.maximum is not None
    for value in range(int(sig.maximum) + 1):
        assert VALVE_MODES[value] is ValveMode(value)


def _received(peer: dict[str, can.BusABC]) -> list[tuple[str, int, bytes]]:
    """The frames waiting on the controller's side, bus by bus, in order."""
    out = []
    for role in ("valves", "sensors"):
        while (msg := peer[role].recv(0.0)) is not None:
            out.append((role, msg.arbitration_id, bytes(msg.data)))
    return out


def test_frames_without_faults_are_those_of_the_fault_path() -> None:
    """With no fault planned the node takes its fast path (`EmulatorNode._write_plain`); the
    readable path through `FaultPlan.tamper` (an empty plan passes every frame as packed)
    sends and logs the same frames bit for bit, in the same order, also at, beyond and on
    both sides of zero of each signal's range (the clipping) and in every valve state."""
    scenario = load_scenario("paper", RIG.n_legs, 1.0)
    lim = RIG.valve.spool_limit
    (ylo, vlo, p1lo, p2lo), (yhi, vhi, p1hi, p2hi) = (-8.0, -3.2, -1e5, -1e5), (8.0, 3.2, 5e7, 5e7)
    cases = [  # per leg: y, ydot, p1, p2, x_v
        [[ylo, vlo, p1lo, p2lo, -lim], [yhi, vhi, p1hi, p2hi, lim], [0.0] * 5, [-0.0] * 5],
        [
            [ylo - 1e-9, vlo - 1.0, p1lo - 1.0, -math.inf, -1.5 * lim],
            [yhi + 1e-9, vhi + 1.0, p1hi + 1.0, math.inf, 1.5 * lim],
            [-math.inf, math.inf, 1e6, 2e6, -1e-300],
            [1.25, -0.5, 3e6, 4e6, 0.3 * lim],
        ],
    ]
    states = [
        DriverState(ValveState.ENABLED, ValveFault.NONE, 0, 0.001),
        DriverState(ValveState.FAULT, ValveFault.CMD_TIMEOUT, 0),
        DriverState(ValveState.DISABLED),
        DriverState(ValveState.SAFE, ValveFault.SUPPLY_LOW),
    ]
    logs: list[list[Any]] = []
    for readable in (False, True):
        rec = MemoryRecorder()
        with _node(scenario, rec) as (node, peer):
            assert node.tampering is False  # no fault planned: the fast path
            node.tampering = readable
            node.drivers[:] = states
            got: list[Any] = []
            for step in range(2 * node.estop_every + 1):  # the ESTOP frames too
                for leg, row in enumerate(cases[step % len(cases)]):
                    node.plant.x[leg, [Y, YDOT, P1, P2, XV]] = row
                node._write(step, step * CFG.loop.period_ns, node.plant.x.tolist())
                got += _received(peer)
            got += [(b, m.arbitration_id, bytes(m.data), t, tx) for b, m, t, tx in rec.frames]
            logs.append([got, node.counters.frames_sent])
    fast, readable_path = logs
    assert fast == readable_path
    assert fast[1] == 3 * 2 + 3 * RIG.n_legs * (2 * node.estop_every + 1)  # 3 ESTOP steps
    assert len(fast[0]) == 2 * fast[1]  # received once, logged once


def test_truth_names_each_valve_state_and_keeps_its_lists() -> None:
    """``/emulator/truth``'s ``valve_state`` is the drivers' states every step (INIT ->
    DISABLED -> ENABLED -> FAULT by the watchdog), and no list handed to the recorder
    changes afterwards (the log holds them until it is written)."""
    rec = MemoryRecorder()
    period_ns = CFG.loop.period_ns
    with _node(load_scenario("paper", RIG.n_legs, 1.0), rec) as (node, _):
        heartbeat = _Heartbeat(node)
        seen = []
        for step in range(40):
            heartbeat.send(step * period_ns)
            if 14 <= step < 20:  # valid commands (panel and heartbeat valid), then none
                node.pending[:] = [ValveCommand(0.0, True, ValveMode.SPOOL_POSITION)] * RIG.n_legs
            node.cycle(step, step * period_ns)
            seen.append([d.state.name for d in node.drivers])
        truth = [data for topic, _, data in rec.records if topic == TRUTH_TOPIC]
        snapshot = [{k: list(v) for k, v in r.items() if isinstance(v, list)} for r in truth]
        for step in range(40, 60):
            node.cycle(step, step * period_ns)
    assert [r["valve_state"] for r in truth] == seen[1:]  # step 0 has no update
    assert {"DISABLED", "ENABLED", "FAULT"} <= {name for names in seen for name in names}
    for r, before in zip(truth, snapshot, strict=True):
        assert {k: v for k, v in r.items() if isinstance(v, list)} == before


class _Heartbeat:
    """The controller's ``CTRL_HEARTBEAT`` as the emulator receives it (packed, checked)."""

    def __init__(self, node: EmulatorNode, state: int = 3) -> None:
        self.node, self.state = node, state
        self.packer = Packer(load_bus("valves"))

    def send(self, t_ns: int) -> None:
        values = {"State": self.state, "FaultCode": 0, "CycleOverruns": 0}
        self.node.on_frame("valves", self.packer.pack("CTRL_HEARTBEAT", values, t_ns), t_ns)


def _enable_all(node: EmulatorNode) -> None:
    node.pending[:] = [ValveCommand(1e-4, True, ValveMode.SPOOL_POSITION)] * RIG.n_legs


def _disable_all(node: EmulatorNode) -> None:
    node.pending[:] = [ValveCommand(0.0, False, ValveMode.DISABLED)] * RIG.n_legs


def _states(node: EmulatorNode) -> set[tuple[str, str]]:
    return {(d.state.name, d.fault.name) for d in node.drivers}


def test_drivers_do_not_enable_before_panel_and_heartbeat_are_valid() -> None:
    """Enable commands from the first step: the drivers stay DISABLED, reporting the cause as
    their fault code, until the panel's ESTOP frames (debounced) and a controller heartbeat
    are valid, then they enable."""
    period_ns = CFG.loop.period_ns
    with _node(load_scenario("paper", RIG.n_legs, 1.0)) as (node, _):
        heartbeat = _Heartbeat(node)
        enabled_at = None
        for step in range(30):
            t_ns = step * period_ns
            if step >= 20:
                heartbeat.send(t_ns)
            _enable_all(node)
            node.cycle(step, t_ns)
            if step < 20:
                assert node.stop_cause in (ValveFault.ESTOP, ValveFault.HEARTBEAT_LOST)
                # blocked, and the status says why: the panel first, then the heartbeat
                assert _states(node) <= {(name, "NONE") for name in ("INIT", "DISABLED")} | {
                    ("DISABLED", node.stop_cause.name)
                }
                assert node.spool_targets == [0.0] * RIG.n_legs
            if step == 19:
                assert _states(node) == {("DISABLED", "HEARTBEAT_LOST")}
            if enabled_at is None and _states(node) == {("ENABLED", "NONE")}:
                enabled_at = step
        assert node.stop_cause is ValveFault.NONE
        assert enabled_at is not None and enabled_at >= 21  # heartbeat valid after 3 frames


def _running(node: EmulatorNode, heartbeat: _Heartbeat, steps: range) -> None:
    for step in steps:
        t_ns = step * CFG.loop.period_ns
        heartbeat.send(t_ns)
        _enable_all(node)
        node.cycle(step, t_ns)


def test_heartbeat_lost_sends_enabled_drivers_safe_until_acknowledged() -> None:
    """Commands keep coming but the heartbeat stops: after ``heartbeat_timeout`` every driver
    goes SAFE (HEARTBEAT_LOST) with a null spool, enable commands do not leave it, and once
    the heartbeat is back a disable command does (DISABLED)."""
    period_ns = CFG.loop.period_ns
    timeout_steps = round(CFG.timeouts.heartbeat_timeout * 1e9 / period_ns)
    rec = MemoryRecorder()
    with _node(load_scenario("paper", RIG.n_legs, 1.0), rec) as (node, _):
        heartbeat = _Heartbeat(node)
        _running(node, heartbeat, range(30))
        assert _states(node) == {("ENABLED", "NONE")}
        last_hb_step = 29
        safe_at = None
        for step in range(30, 30 + timeout_steps + 5):  # commands, no heartbeat
            _enable_all(node)
            node.cycle(step, step * period_ns)
            if safe_at is None and _states(node) != {("ENABLED", "NONE")}:
                safe_at = step
        assert _states(node) == {("SAFE", "HEARTBEAT_LOST")}
        assert node.spool_targets == [0.0] * RIG.n_legs
        assert safe_at == last_hb_step + timeout_steps + 1  # the first step past the timeout
        k = 30 + timeout_steps + 5
        _running(node, heartbeat, range(k, k + 10))  # heartbeat back, enable: still SAFE
        assert _states(node) == {("SAFE", "HEARTBEAT_LOST")}
        _disable_all(node)
        node.cycle(k + 10, (k + 10) * period_ns)
        assert _states(node) == {("DISABLED", "NONE")}
        _running(node, heartbeat, range(k + 11, k + 13))
        assert _states(node) == {("ENABLED", "NONE")}
    assert node.counters.safe_stops == RIG.n_legs
    assert node.counters.watchdog_trips == 0
    events = [e for e in rec.events if "SAFE (HEARTBEAT_LOST)" in e[3]]
    assert len(events) == RIG.n_legs and all(e[1] == "WARNING" for e in events)


def test_estop_pressed_or_lost_sends_drivers_safe_until_released_and_acknowledged() -> None:
    """The panel's STOP (or its frame lost or corrupted on the valves bus) sends ENABLED
    drivers SAFE (ESTOP); they stay there while it lasts, and a disable command after the
    release brings them back to DISABLED."""
    period_ns = CFG.loop.period_ns
    for spec in ("estop@0.1-0.2", "dropout:ESTOP@0.1-0.2", "crc:ESTOP@0.1-0.2"):
        faults = FaultPlan.parse([spec])
        net = MemoryNetwork()
        buses = memory_buses(net, "emulator")
        try:
            scenario = load_scenario("paper", RIG.n_legs, 1.0)
            node = EmulatorNode(RIG, CFG, scenario, buses, None, faults)
            heartbeat = _Heartbeat(node)
            _running(node, heartbeat, range(50))  # 0.1 s
            assert _states(node) == {("ENABLED", "NONE")}, spec
            _running(node, heartbeat, range(50, 100))  # the window: pressed / lost
            assert _states(node) == {("SAFE", "ESTOP")}, spec
            assert node.spool_targets == [0.0] * RIG.n_legs
            _running(node, heartbeat, range(100, 140))  # released, enable: still SAFE
            assert _states(node) == {("SAFE", "ESTOP")}, spec
            _disable_all(node)
            node.cycle(140, 140 * period_ns)
            assert _states(node) == {("DISABLED", "NONE")}, spec
        finally:
            close_all(buses.values())


def test_a_fault_keeps_its_cause_under_an_estop() -> None:
    """A driver latched in FAULT by its watchdog stays FAULT (CMD_TIMEOUT) when the E-stop
    is pressed: the first cause stays; the disable acknowledgement still clears it."""
    period_ns = CFG.loop.period_ns
    faults = FaultPlan.parse(["estop@0.1"])
    net = MemoryNetwork()
    buses = memory_buses(net, "emulator")
    try:
        node = EmulatorNode(RIG, CFG, load_scenario("paper", RIG.n_legs, 1.0), buses, None, faults)
        heartbeat = _Heartbeat(node)
        _running(node, heartbeat, range(40))
        for step in range(40, 60):  # no commands: the watchdog trips before the E-stop
            heartbeat.send(step * period_ns)
            node.cycle(step, step * period_ns)
        assert _states(node) == {("FAULT", "CMD_TIMEOUT")}
        _disable_all(node)
        node.cycle(60, 60 * period_ns)
        assert _states(node) == {("DISABLED", "NONE")}
    finally:
        close_all(buses.values())


#: Sensor and command timeouts that also suit a 40 Hz loop (longer than its 25 ms period).
SLOW_OK = {"sensor_timeout": 0.06, "valve_watchdog": 0.06}


def test_a_heartbeat_timeout_shorter_than_two_heartbeats_is_refused() -> None:
    """``heartbeat_timeout = "2 ms"`` (within its plausible range) made every run end at once
    in VALVE_FAULT (SAFE, HEARTBEAT_LOST): the drivers timed out between two heartbeats."""
    net = MemoryNetwork()
    buses = memory_buses(net, "emulator")
    scenario = load_scenario("paper", RIG.n_legs, 1.0)
    try:
        for timeout_s, rate in ((0.002, 500.0), (0.019, 500.0), (0.030, 40.0)):
            cfg = with_changes(
                CFG, timeouts={"heartbeat_timeout": timeout_s, **SLOW_OK}, loop={"rate": rate}
            )
            with pytest.raises(ConfigError, match=r"timeouts\.heartbeat_timeout: .* less than two"):
                EmulatorNode(RIG, cfg, scenario, buses)
        for timeout_s, rate in ((0.020, 500.0), (0.050, 40.0)):
            cfg = with_changes(
                CFG, timeouts={"heartbeat_timeout": timeout_s, **SLOW_OK}, loop={"rate": rate}
            )
            EmulatorNode(RIG, cfg, scenario, buses)
    finally:
        close_all(buses.values())
