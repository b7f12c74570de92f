"""One injected fault per test, over the in-process bus in lockstep: the controller's reaction.

Each test runs the emulator and the controller as `hil.session.run_embedded` does (emulator,
then controller, each waiting for the other's frames of the step) with one `FaultPlan`, then
reads the story from the two nodes' `MemoryRecorder`s: the emulator's ``fault injected``
event, the controller's rejected-frame events and its transition to FAULT naming the cause,
the reaction time in virtual time against the configured timeouts, and the valve commands
(spool 0, disabled) from the fault on. Faults that are not controller faults by design (noise
within the limits, a one-cycle delay, a flood of an ID the receive filters drop, a lower
supply) must leave it RUNNING.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import pytest

import controller.node
import plant_emulator.node
from controller.node import ControllerNode
from controller.states import Fault, Mode
from hil.can.database import load_bus
from hil.can.membus import MemoryNetwork
from hil.config import load_rig
from hil.nodeconfig import NodeConfig, with_changes
from hil.runtime.loop import close_all, drain, wait_for
from hil.runtime.recorder import MemoryRecorder
from hil.scenario import load_scenario
from hil.session import design, memory_buses
from plant_emulator.faults import FLOOD_DEFAULT_ID, FaultPlan
from plant_emulator.node import TRUTH_TOPIC, EmulatorNode
from plant_emulator.valve_driver import ValveState

CFG = with_changes(NodeConfig(), loop={"mode": "lockstep"})
RIG = load_rig()
PARAMS = design(CFG, RIG)
PERIOD = CFG.loop.period_ns
MS = 1_000_000
T0 = 40 * MS  # every fault starts at 40 ms: the controller is RUNNING by then
SENSOR_TIMEOUT = round(CFG.timeouts.sensor_timeout * 1e9)
LIMITS = CFG.limits
VALVES = load_bus("valves")
SENSORS = load_bus("sensors")


_cached_bus = functools.cache(load_bus)


@pytest.fixture(autouse=True)
def _shared_databases(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Both nodes read the shipped DBCs once per module, not four times per test (speed only:
    neither node modifies its databases)."""
    monkeypatch.setattr(controller.node, "load_bus", _cached_bus)
    monkeypatch.setattr(plant_emulator.node, "load_bus", _cached_bus)
    yield


@dataclass
class Run:
    """A finished run: both nodes and what each one logged."""

    emu: EmulatorNode
    ctl: ControllerNode
    emu_rec: MemoryRecorder
    ctl_rec: MemoryRecorder

    def fault(self) -> tuple[int, str]:
        """Time and text of the controller's transition to FAULT."""
        return next(
            (t, m) for t, _, name, m in self.ctl_rec.events if name == "state" and "-> FAULT" in m
        )

    def injected(self, spec: str) -> int:
        """Time of the emulator's event for the start of fault ``spec``."""
        return next(t for t, _, n, m in self.emu_rec.events if m == f"fault injected: {spec}")

    def rejected(self) -> list[tuple[int, str]]:
        """The controller's rejected-frame events."""
        return [(t, m) for t, _, n, m in self.ctl_rec.events if n == "frame_rejected"]

    def rx(self, name: str) -> list[tuple[int, dict[str, float]]]:
        """Sensor frames ``name`` the controller received, decoded: ``(t_ns, values)``."""
        msg = SENSORS.get_message_by_name(name)
        return [
            (t, cast(dict[str, float], msg.decode(bytes(m.data), decode_choices=False)))
            for bus, m, t, tx in self.ctl_rec.frames
            if not tx and m.arbitration_id == msg.frame_id and bus == "sensors"
        ]

    def truth(self) -> list[dict[str, Any]]:
        """The emulator's true plant state per step."""
        return [r[2] for r in self.emu_rec.records if r[0] == TRUTH_TOPIC]

    def assert_safe_from(self, t_fault: int) -> None:
        """Every valve command from ``t_fault`` on is spool 0, disabled; the valves follow."""
        cmds = [
            cast(
                dict[str, float],
                VALVES.decode_message(m.arbitration_id, bytes(m.data), decode_choices=False),
            )
            for bus, m, t, tx in self.ctl_rec.frames
            if tx
            and t >= t_fault
            and VALVES.get_message_by_frame_id(m.arbitration_id).name
            in {f"VALVE_CMD_{i + 1}" for i in range(RIG.n_legs)}
        ]
        assert len(cmds) >= 4 * 5  # a few cycles after the fault
        assert all(c["SpoolSetpoint"] == 0 and c["Enable"] == 0 and c["Mode"] == 0 for c in cmds)
        assert np.all(self.ctl.u == 0)
        assert [d.state for d in self.emu.drivers] == [ValveState.DISABLED] * RIG.n_legs
        assert np.all(self.emu.targets == 0.0)
        states = [r[2]["t"] for r in self.ctl_rec.records if r[0] == "/controller/state"]
        assert states and max(states) * 1e9 <= t_fault  # the law never ran after the fault


def run(faults: list[str], steps: int, wait_s: float = 0.01, *, draining: bool = False) -> Run:
    """Both nodes for ``steps`` cycles of the paper scenario with ``faults`` injected.

    ``draining``: each node reads what is waiting without blocking (`drain`), as
    `hil.runtime.loop.run_realtime` does, instead of waiting for the peer's frames.
    """
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 10.0)
    emu_rec, ctl_rec = MemoryRecorder(), MemoryRecorder()
    plan = FaultPlan.parse(faults)
    emu = EmulatorNode(RIG, CFG, scenario, memory_buses(net, "emulator"), emu_rec, plan)
    ctl = ControllerNode(RIG, CFG, scenario, memory_buses(net, "controller"), PARAMS, ctl_rec)
    try:
        for k in range(steps):
            for node in (emu, ctl):
                exp = node.expected(k)
                if draining:
                    drain(node, k * PERIOD)
                elif exp:
                    wait_for(node, exp, k * PERIOD, wait_s)
                node.cycle(k, k * PERIOD)
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    return Run(emu, ctl, emu_rec, ctl_rec)


def assert_running(r: Run) -> None:
    assert (r.ctl.mode, r.ctl.fault) == (Mode.RUNNING, Fault.NONE)
    assert r.ctl.rejected == {} and r.rejected() == []
    assert [d.state for d in r.emu.drivers] == [ValveState.ENABLED] * RIG.n_legs


# -- frame faults: the parser's checks --------------------------------------------------------
def test_corrupted_crc_faults_at_the_first_bad_frame() -> None:
    spec = "crc:POS_1@0.04-0.06"
    r = run([spec], 45)
    t_fault, text = r.fault()
    assert (r.ctl.mode, r.ctl.fault) == (Mode.FAULT, Fault.SENSOR_INVALID)
    assert "SENSOR_INVALID: POS_1: CRC" in text
    assert r.injected(spec) == T0 and 0 <= t_fault - T0 <= PERIOD
    bad = [(t, m) for t, m in r.rejected() if m == "sensors 0x201 POS_1: CRC"]
    assert [t for t, _ in bad] == list(range(T0, 60 * MS, PERIOD))  # every frame of the window
    assert r.rejected() == bad
    r.assert_safe_from(t_fault)


def test_frozen_counter_is_caught_by_the_counter_check_not_the_crc() -> None:
    spec = "counter:POS_2@0.04-0.06"
    r = run([spec], 45)
    t_fault, text = r.fault()
    assert r.ctl.fault is Fault.SENSOR_INVALID and "POS_2: COUNTER_REPEATED" in text
    # the window's first frame still has the next counter value: the second one repeats it
    assert r.injected(spec) == T0 and t_fault - T0 == PERIOD
    reasons = {m.rsplit(": ", 1)[1] for _, m in r.rejected()}
    assert "COUNTER_REPEATED" in reasons and "CRC" not in reasons
    assert all("POS_2" in m for _, m in r.rejected())
    r.assert_safe_from(t_fault)


def test_sensor_dropout_times_out_within_the_sensor_timeout() -> None:
    spec = "dropout:PRES_2@0.04-0.06"
    r = run([spec], 45)
    t_fault, text = r.fault()
    assert r.ctl.fault is Fault.SENSOR_TIMEOUT and "PRES_2: TIMEOUT" in text
    last_ok = max(t for t, _ in r.rx("PRES_2") if t < T0)
    assert last_ok == T0 - PERIOD
    assert SENSOR_TIMEOUT < t_fault - last_ok <= SENSOR_TIMEOUT + 2 * PERIOD
    assert not [t for t, _ in r.rx("PRES_2") if T0 <= t < 60 * MS]
    assert r.injected(spec) == T0 and r.rejected() == []
    r.assert_safe_from(t_fault)


@pytest.mark.parametrize(
    ("spec", "says"),
    [
        ("status:POS_1=2@0.04-0.06", "POS_1: Status NO_MAGNET"),
        ("status:PRES_3=3@0.04", "PRES_3: Status FAULT"),
    ],
)
def test_a_sensor_reporting_a_bad_status_is_not_used(spec: str, says: str) -> None:
    """Well-formed frames (CRC, counter, range all fine) whose sensor says its reading is not
    to be used: SENSOR_INVALID in the first cycle, the law never sees the reading."""
    r = run([spec], 45)
    t_fault, text = r.fault()
    assert r.ctl.fault is Fault.SENSOR_INVALID and says in text
    assert r.injected(spec) == T0 and 0 <= t_fault - T0 <= PERIOD
    assert r.rejected() == []  # the frames themselves pass their checks
    r.assert_safe_from(t_fault)


def test_a_sensor_still_initialising_holds_the_start_up() -> None:
    """Status INIT from power-up: the controller waits for the sensors, never READY."""
    r = run(["status:POS_2=1"], 45)
    assert (r.ctl.mode, r.ctl.fault) == (Mode.WAIT_SENSORS, Fault.NONE)
    assert [d.state for d in r.emu.drivers] == [ValveState.DISABLED] * RIG.n_legs


def test_valve_status_dropout_is_a_valve_timeout() -> None:
    r = run(["dropout:VALVE_STATUS_3@0.04-0.06"], 45)
    t_fault, text = r.fault()
    assert r.ctl.fault is Fault.VALVE_TIMEOUT and "VALVE_STATUS_3: TIMEOUT" in text
    assert SENSOR_TIMEOUT < t_fault - (T0 - PERIOD) <= SENSOR_TIMEOUT + 2 * PERIOD
    r.assert_safe_from(t_fault)


def test_frames_three_cycles_late_leave_a_gap_the_timeout_catches() -> None:
    spec = "delay:POS_3=3@0.04-0.08"
    r = run([spec], 45)
    t_fault, text = r.fault()
    assert r.ctl.fault is Fault.SENSOR_TIMEOUT and "POS_3: TIMEOUT" in text
    assert r.injected(spec) == T0
    assert SENSOR_TIMEOUT < t_fault - (T0 - PERIOD) <= SENSOR_TIMEOUT + 2 * PERIOD
    rx = r.rx("POS_3")
    assert not [t for t, _ in rx if T0 <= t < T0 + 3 * PERIOD]  # the gap
    late = [(t, v) for t, v in rx if t >= T0 + 3 * PERIOD]
    assert late and r.rejected() == []  # late frames pass every check: counters in order
    r.assert_safe_from(t_fault)


def test_frames_one_cycle_late_are_within_the_timeout_and_keep_running() -> None:
    """Not a controller fault by design: 1 cycle of extra delay stays within 5 ms."""
    r = run(["delay:POS_3=1@0.04"], 60)
    assert_running(r)
    truth_y = {round(s["t"] * 1e9): s["y"][2] for s in r.truth()}
    # what the controller got at t is the sensor's reading of t - T
    for t, v in r.rx("POS_3")[-5:]:
        assert v["Position"] == pytest.approx(truth_y[t - PERIOD], abs=1e-6)


# -- sensor faults ----------------------------------------------------------------------------
def test_noise_within_the_limits_keeps_running() -> None:
    """Not a controller fault by design: 1 mm / 1 mm/s of noise is inside every check."""
    r = run(["noise:POS_1=0.001@0.04"], 120)
    assert_running(r)
    truth = {round(s["t"] * 1e9): s for s in r.truth()}
    d = np.array([v["Position"] - truth[t]["y"][0] for t, v in r.rx("POS_1") if t >= T0])
    assert len(d) == 100 and np.std(d) == pytest.approx(0.001, rel=0.3)
    d2 = np.array([v["Position"] - truth[t]["y"][1] for t, v in r.rx("POS_2") if t >= T0])
    assert np.max(np.abs(d2)) <= 1e-6  # only POS_1 is noisy (quantisation: 1 um)


def test_pressure_drift_trips_the_pressure_limit() -> None:
    r = run(["drift:PRES_2.P1=1e9@0.04"], 70)
    t_fault, text = r.fault()
    assert r.ctl.fault is Fault.PRESSURE_LIMIT and "leg 2: p1" in text
    over = [t for t, v in r.rx("PRES_2") if v["P1"] > LIMITS.pressure_max]
    assert over and t_fault == over[0]  # the cycle the first reading above the limit arrives
    assert r.rejected() == []  # the frames themselves are fine
    r.assert_safe_from(t_fault)
    # the safety supervisor's fault is announced at once, as the input faults are
    hb = VALVES.get_message_by_name("CTRL_HEARTBEAT")
    beats = [
        (t, cast(dict[str, float], hb.decode(bytes(m.data), decode_choices=False)))
        for _, m, t, tx in r.ctl_rec.frames
        if tx and m.arbitration_id == hb.frame_id
    ]
    first = next(t for t, v in beats if v["State"] == Mode.FAULT)
    assert first == t_fault


def test_stuck_sensor_is_caught_by_the_plausibility_check() -> None:
    """Frozen but well-formed readings pass every frame check; the controller's plausibility
    check sees a position that does not move while its velocity says it does."""
    r = run(["stuck:1@0.04"], 120)
    t_fault, text = r.fault()
    assert r.ctl.fault is Fault.SENSOR_INVALID and "POS_1" in text and "stuck sensor" in text
    seen = {v["Position"] for t, v in r.rx("POS_1") if T0 <= t <= t_fault}
    assert len(seen) == 1  # frozen from the window's start up to the fault
    # the first frozen frame arrives at T0; the check needs limits.stuck_time of them
    assert t_fault - T0 == pytest.approx(LIMITS.stuck_time * 1e9, abs=PERIOD)
    assert r.rejected() == []  # the frames themselves are fine
    r.assert_safe_from(t_fault)


def test_a_still_leg_with_a_steady_reading_is_not_a_stuck_sensor() -> None:
    """Identical readings alone are no fault: before RUNNING the legs sit still."""
    r = run([], 30)
    assert_running(r)


# -- valve, supply, bus, E-stop ---------------------------------------------------------------
def test_valve_stuck_open_trips_the_velocity_limit_and_disabling_cannot_close_it() -> None:
    r = run(["valve_stuck:2=100@0.04"], 70)
    t_fault, text = r.fault()
    assert r.ctl.fault is Fault.STROKE_LIMIT and "leg 2: velocity" in text
    fast = [t for t, v in r.rx("POS_2") if abs(v["Velocity"]) > LIMITS.velocity_max]
    assert fast and t_fault == fast[0]
    r.assert_safe_from(t_fault)
    # the drivers are disabled (target 0) but the stuck spool stays open
    assert r.truth()[-1]["xv"][1] == pytest.approx(RIG.valve.spool_limit, rel=1e-3)


def test_lower_supply_pressure_keeps_running() -> None:
    """Not a controller fault by design: no supply sensor, and TRACKING_ERROR is reserved."""
    spec = "supply:0.5@0.04-0.3"
    r = run([spec], 120)
    assert_running(r)
    p_s = RIG.fluid.supply_pressure
    during = [s for s in r.truth() if s["t"] * 1e9 >= T0 + PERIOD]
    assert during and max(max([*s["p1"], *s["p2"]]) for s in during) <= 1.1 * 0.5 * p_s
    assert r.emu.plant.c.p_s == pytest.approx(0.5 * p_s)  # still in the window
    assert [m for _, _, n, m in r.emu_rec.events if n == "fault"] == [f"fault injected: {spec}"]


def test_supply_is_restored_after_its_window() -> None:
    r = run(["supply:0.5@0.01-0.03"], 20)
    assert r.emu.plant.c.p_s == RIG.fluid.supply_pressure
    assert [m for _, _, n, m in r.emu_rec.events if n == "fault"] == [
        "fault injected: supply:0.5@0.01-0.03",
        "fault cleared: supply:0.5@0.01-0.03",
    ]


def test_flood_of_unconsumed_ids_is_dropped_by_the_filters_and_keeps_running() -> None:
    """Not a controller fault by design: the receive filters drop the IDs nobody consumes."""
    r = run(FLOODS, 60)
    assert_running(r)
    sent = [
        (bus, m.arbitration_id)
        for bus, m, t, tx in r.emu_rec.frames
        if m.arbitration_id in (FLOOD_DEFAULT_ID, 0x001)
    ]
    assert sent.count(("sensors", FLOOD_DEFAULT_ID)) == sent.count(("valves", 0x001)) == 160
    assert not [m for _, m, _, _ in r.ctl_rec.frames if m.arbitration_id in (0x7FF, 0x001)]
    assert r.ctl.parser["sensors"].unknown_count == r.ctl.parser["valves"].unknown_count == 0


FLOODS = ["flood:sensors=2000@0.04", "flood:valves.0x001=2000@0.04"]


def test_reading_without_blocking_as_in_real_time_runs_without_a_fault() -> None:
    """The harness of the next test is sound: no fault, no flood, RUNNING."""
    assert_running(run([], 60, draining=True))


def test_flood_is_harmless_when_reading_without_blocking_as_in_real_time() -> None:
    r = run(FLOODS, 60, draining=True)
    assert_running(r)


def test_estop_faults_within_one_estop_cycle_and_stays_latched() -> None:
    spec = "estop@0.04-0.06"
    r = run([spec], 50)
    t_fault, text = r.fault()
    assert r.ctl.fault is Fault.ESTOP and "E-stop requested" in text
    estop_cycle = (VALVES.get_message_by_name("ESTOP").cycle_time or 0) * MS
    assert r.injected(spec) == T0 and 0 <= t_fault - T0 <= estop_cycle + PERIOD
    assert r.ctl.mode is Mode.FAULT  # released at 60 ms, still latched at 98 ms
    r.assert_safe_from(t_fault)
