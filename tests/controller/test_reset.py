"""Resetting a latched fault: a press is a valid 0 then a valid 1, and only with the cause gone.

Review findings of session 10, each a way the rig restarted with no real press or with its
cause still there: a held 1 after one bad CTRL_RESET frame or after a silence of the panel,
a reset accepted while the ESTOP frame was lost on one bus (the rig started when the frame
came back), a reset accepted while a measurement was over its limit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import can
import pytest

from controller.node import ControllerNode
from controller.states import Fault, Mode
from hil.can.membus import MemoryNetwork
from hil.can.packer import Packer
from hil.nodeconfig import with_changes
from hil.runtime.loop import close_all
from hil.runtime.recorder import MemoryRecorder
from hil.scenario import load_scenario
from hil.session import design, memory_buses
from plant_emulator.faults import FaultPlan
from plant_emulator.node import EmulatorNode
from tests.controller.test_node import CFG as NODE_CFG
from tests.controller.test_node import PERIOD, RIG, _step
from tests.wrapped_bus import WrappedBus

#: These tests are about the press: a restart after a reset may begin wherever the fault left
#: the legs (the start position's own tests: test_start_position.py).
CFG = with_changes(NODE_CFG, limits={"start_tolerance": 5.0})

#: The panel: the ResetRequest to send before step k, or None for no frame.
Panel = Callable[[int], int | None]


class _DropOnSensors(WrappedBus):
    """The emulator's sensors bus with its ESTOP frames dropped while ``dropping`` is set."""

    def __init__(self, inner: can.BusABC) -> None:
        super().__init__(inner, "drop-estop")
        self.dropping = False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not (self.dropping and msg.arbitration_id == 0x010):
            self.inner.send(msg, timeout)


def _run(
    panel: Panel,
    steps: int,
    faults: list[str] | None = None,
    *,
    corrupt_at: frozenset[int] = frozenset(),
    estop_lost: range = range(0),
    rec: MemoryRecorder | None = None,
) -> tuple[Mode, Fault, list[str], int]:
    """The paper pair with a panel on the valves bus; returns the final mode and fault, the
    modes entered and how many runs began."""
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 30.0)
    emu = EmulatorNode(
        RIG, CFG, scenario, memory_buses(net, "emulator"), None, FaultPlan.parse(faults or [])
    )
    drop = _DropOnSensors(emu.buses["sensors"])
    emu.buses = {"valves": emu.buses["valves"], "sensors": drop}
    ctl = ControllerNode(RIG, CFG, scenario, memory_buses(net, "controller"), design(CFG, RIG), rec)
    tx = net.bus("valves")
    packer = Packer(ctl.db["valves"])
    try:
        for k in range(steps):
            value = panel(k)
            if value is not None:
                msg = packer.pack("CTRL_RESET", {"ResetRequest": value}, k * PERIOD)
                if k in corrupt_at:
                    msg.data[0] ^= 0x01  # one bit flipped on the wire: the CRC fails
                tx.send(msg)
            drop.dropping = k in estop_lost
            _step(k, emu, ctl)
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values(), tx])
    return ctl.mode, ctl.fault, [m for _, m, _ in ctl.transitions], ctl.runs


def _every_100ms(values: Callable[[int], int]) -> Panel:
    return lambda k: values(k) if k % 50 == 0 else None


def test_a_held_press_stays_held_through_a_bad_frame() -> None:
    """A stuck button (1 every 100 ms from the start), the E-stop at 0.5-0.7 s, one frame with
    a bad CRC at 1.0 s: the debounce after it made the held 1 a new press (RUNNING again)."""
    mode, fault, _, runs = _run(
        _every_100ms(lambda k: 1), 900, ["estop@0.5-0.7"], corrupt_at=frozenset({500})
    )
    assert (mode, fault, runs) == (Mode.FAULT, Fault.ESTOP, 1)


def test_a_held_press_stays_held_through_a_silence_of_the_panel() -> None:
    """The stuck panel silent for 300 ms (a reboot) and back with 1: no press, no restart."""
    panel = _every_100ms(lambda k: 1)
    mode, fault, _, runs = _run(
        lambda k: None if 500 <= k < 650 else panel(k), 900, ["estop@0.5-0.7"]
    )
    assert (mode, fault, runs) == (Mode.FAULT, Fault.ESTOP, 1)


def test_a_press_needs_a_valid_zero_first_then_resets() -> None:
    """The same panel, released (0) at 1.2 s and pressed at 1.4 s: that one resets."""
    mode, fault, modes, runs = _run(
        _every_100ms(lambda k: 0 if 600 <= k < 700 else 1), 900, ["estop@0.5-0.7"]
    )
    assert (mode, fault, runs) == (Mode.RUNNING, Fault.NONE, 2), modes


def test_a_reset_is_refused_while_the_estop_frame_is_lost_on_one_bus() -> None:
    """ESTOP lost on the sensors bus only, 0.5-2.0 s (the drivers, on the valves bus, see
    nothing wrong); one press at 1.0 s. The reset was accepted and the rig started by itself
    when the frame came back at 2.0 s. Now refused, naming the bus, and FAULT stays."""
    rec = MemoryRecorder()
    mode, fault, modes, runs = _run(
        _every_100ms(lambda k: int(500 <= k < 600)), 1500, estop_lost=range(250, 1000), rec=rec
    )
    assert (mode, fault, runs) == (Mode.FAULT, Fault.ESTOP, 1), modes
    refused = [e[3] for e in rec.events if e[2] == "reset"]
    assert refused == ["reset refused: ESTOP frame lost on the sensors bus (TIMEOUT)"], refused


def test_a_reset_is_refused_while_a_measurement_is_over_its_limit() -> None:
    """A pressure reading drifting up for good: PRESSURE_LIMIT, and a press later is refused
    (it went READY and faulted again in the same cycle), naming the reading."""
    rec = MemoryRecorder()
    mode, fault, modes, runs = _run(
        _every_100ms(lambda k: int(600 <= k < 700)), 900, ["drift:PRES_2.P1=1e9@0.5"], rec=rec
    )
    assert (mode, fault, runs) == (Mode.FAULT, Fault.PRESSURE_LIMIT, 1), modes
    assert modes.count("READY") == 1  # never READY again
    refused = [e[3] for e in rec.events if e[2] == "reset"]
    assert len(refused) == 1 and refused[0].startswith("reset refused: leg 2: p1 "), refused


def _deaf_driver(monkeypatch: pytest.MonkeyPatch, leg: int = 0) -> None:
    """Driver ``leg`` ignores Enable = 0 once enabled: it stays ENABLED, holding its spool."""
    import plant_emulator.node as emulator_node
    from plant_emulator.valve_driver import DriverState, ValveState, driver_step

    calls = [0]

    def step(state: DriverState, *args: Any) -> tuple[DriverState, float]:
        new, target = driver_step(state, *args)
        this, calls[0] = calls[0] % RIG.n_legs, calls[0] + 1
        if (
            this == leg
            and state.state is ValveState.ENABLED
            and new.state is not ValveState.ENABLED
        ):
            return DriverState(
                state.state, state.fault, new.last_cmd_ns, state.setpoint
            ), state.setpoint
        return new, target

    monkeypatch.setattr(emulator_node, "driver_step", step)


def test_a_driver_that_ignores_the_disable_commands_refuses_the_reset(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A CRC fault at 0.5 s: FAULT sends disable commands, driver 1 stays ENABLED. It was
    not named, a reset was accepted and WAIT_SENSORS waited silently; now it is an ERROR
    event once `enable_timeout` (200 ms) has passed, and a press is refused naming it."""
    _deaf_driver(monkeypatch)
    rec = MemoryRecorder()
    mode, fault, modes, _ = _run(
        _every_100ms(lambda k: int(500 <= k < 550)), 700, ["crc:POS_2@0.5-0.51"], rec=rec
    )
    assert (mode, fault) == (Mode.FAULT, Fault.SENSOR_INVALID), modes
    said = [(e[0], e[1], e[3]) for e in rec.events if e[2] in ("valve", "reset")]
    assert len(said) == 2, said
    (t_valve, level, text), (t_reset, _, refused) = said
    assert level == "ERROR" and 0.7 < t_valve / 1e9 < 0.71, said
    assert text.startswith("VALVE_STATUS_1: ENABLED (NONE): still ENABLED 2")
    assert text.endswith(" ms after the disable commands")
    assert refused.startswith("reset refused: VALVE_STATUS_1: ENABLED (NONE): still ENABLED ")
    assert 1.0 <= t_reset / 1e9 < 1.01, said  # the press, refused


def test_a_driver_still_enabled_after_the_run_latches_valve_fault(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The run ends (SAFE) and driver 1 stays ENABLED: FAULT VALVE_FAULT from SAFE."""
    _deaf_driver(monkeypatch)
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 0.3)
    emu = EmulatorNode(RIG, CFG, scenario, memory_buses(net, "emulator"), None, FaultPlan.parse([]))
    ctl = ControllerNode(RIG, CFG, scenario, memory_buses(net, "controller"), design(CFG, RIG))
    try:
        k = 0
        while not ctl.finished() and k < 1000:  # as the loops run it: the node's own end
            _step(k, emu, ctl)
            k += 1
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    modes = [(round(t, 3), m, f) for t, m, f in ctl.transitions]
    # it ended 5 cycles after SAFE, before the rule could act (the test stepped on past it)
    assert [m for _, m, _ in modes] == ["WAIT_SENSORS", "READY", "RUNNING", "SAFE", "FAULT"], modes
    t_safe, t_fault = modes[3][0], modes[4][0]
    assert modes[4][2] == "VALVE_FAULT" and 0.2 < t_fault - t_safe < 0.21, modes
    assert ctl.fault_detail.startswith("VALVE_STATUS_1: ENABLED (NONE): still ENABLED")


def test_a_reset_is_refused_while_a_driver_still_says_enabled(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The deaf driver, a CRC fault at 0.5 s and a press at 0.6 s, before `enable_timeout`:
    the reset was accepted (the cause wiped from the latch), WAIT_SENSORS then faulted
    VALVE_FAULT. Refused, naming the driver; the first cause stays latched."""
    _deaf_driver(monkeypatch)
    rec = MemoryRecorder()
    mode, fault, modes, _ = _run(
        _every_100ms(lambda k: int(k == 300)), 400, ["crc:POS_2@0.5-0.51"], rec=rec
    )
    assert (mode, fault) == (Mode.FAULT, Fault.SENSOR_INVALID), modes
    assert modes.count("WAIT_SENSORS") == 1, modes
    refused = [e[3] for e in rec.events if e[2] == "reset"]
    assert refused == [
        "reset refused: VALVE_STATUS_1: ENABLED (NONE): 100 ms after the disable commands"
    ], refused


def test_a_panel_that_sends_only_while_pressed_is_named() -> None:
    """1s only (no 0 between presses, as `hil reset` sent before): never a request, and it
    said nothing; now one WARNING says why."""
    rec = MemoryRecorder()
    mode, fault, _, _ = _run(
        lambda k: 1 if 400 <= k < 600 and k % 50 == 0 else None, 700, ["estop@0.5-0.7"], rec=rec
    )
    assert (mode, fault) == (Mode.FAULT, Fault.ESTOP)
    said = [e[3] for e in rec.events if e[2] == "reset"]
    assert said == [
        "valves CTRL_RESET: ResetRequest 1 with no 0 seen before: a held button, or a panel "
        "that sends only while pressed; a press is a valid 0, then a 1"
    ], said


def test_the_reset_clause_needs_every_sensor_valid() -> None:
    from controller.states import Inputs, transition

    pressed = Inputs(sensors_valid=False, valves_enabled=False, reset=True)
    assert transition(Mode.FAULT, Fault.ESTOP, pressed) == (Mode.FAULT, Fault.ESTOP)
    valid = Inputs(sensors_valid=True, valves_enabled=False, reset=True)
    assert transition(Mode.FAULT, Fault.ESTOP, valid) == (Mode.WAIT_SENSORS, Fault.NONE)


def test_a_node_with_a_fault_latched_ends_once_the_runaway_is_named(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A CRC fault latched at 0.2 s of a 0.5 s run, driver 1 deaf to the disables: the node
    never ended (it waited for a VALVE_FAULT that FAULT's first cause kept out). It ends
    once the runaway rule acted, and its summary names the driver."""
    _deaf_driver(monkeypatch)
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 0.5)
    emu = EmulatorNode(
        RIG,
        CFG,
        scenario,
        memory_buses(net, "emulator"),
        None,
        FaultPlan.parse(["crc:POS_2@0.2-0.21"]),
    )
    ctl = ControllerNode(RIG, CFG, scenario, memory_buses(net, "controller"), design(CFG, RIG))
    try:
        k = 0
        while not ctl.finished() and k < 6000:
            _step(k, emu, ctl)
            k += 1
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    assert ctl.finished() and (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.SENSOR_INVALID)
    summary = ctl.summary()
    assert summary["valve_runaway"].startswith("VALVE_STATUS_1: ENABLED (NONE): still ENABLED")


def test_a_summary_after_a_reset_shows_no_old_fault() -> None:
    """E-stop, reset, the run to its end: `final state SAFE, fault NONE (E-stop requested)`."""
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 0.4)
    emu = EmulatorNode(
        RIG, CFG, scenario, memory_buses(net, "emulator"), None, FaultPlan.parse(["estop@0.1-0.2"])
    )
    ctl = ControllerNode(RIG, CFG, scenario, memory_buses(net, "controller"), design(CFG, RIG))
    tx, packer = net.bus("valves"), Packer(ctl.db["valves"])
    try:
        k = 0
        while not ctl.finished() and k < 2000:
            if k % 25 == 0:  # the panel, every 50 ms: pressed at 0.3 s
                tx.send(packer.pack("CTRL_RESET", {"ResetRequest": int(k == 150)}, k * PERIOD))
            _step(k, emu, ctl)
            k += 1
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values(), tx])
    assert (ctl.mode, ctl.runs) == (Mode.SAFE, 2) and ctl.summary()["fault_detail"] == ""
