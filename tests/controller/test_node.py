"""Tests of controller.node on Python floats: tracking figures, the array views, the schedule.

The closed loop itself (start-up, faults, replay) is tested in tests/hil; here the node's own
bookkeeping that the cycle now does on lists instead of arrays.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from controller import law
from controller.node import ControllerNode, TrackingStats
from controller.states import Fault, Mode
from hil.can.membus import MemoryNetwork
from hil.config import load_rig
from hil.errors import ConfigError
from hil.nodeconfig import NodeConfig, with_changes
from hil.runtime.loop import close_all, wait_for
from hil.runtime.recorder import MemoryRecorder
from hil.scenario import load_scenario
from hil.session import design, memory_buses
from plant_emulator.node import EmulatorNode

CFG = with_changes(NodeConfig(), loop={"mode": "lockstep"})
RIG = load_rig()
PERIOD = CFG.loop.period_ns


def _pair(duration_s: float = 1.0) -> tuple[EmulatorNode, ControllerNode, MemoryRecorder]:
    """The paper scenario's emulator and controller on a fresh in-process bus; the
    controller's recorder."""
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, duration_s)
    rec = MemoryRecorder()
    emu = EmulatorNode(RIG, CFG, scenario, memory_buses(net, "emulator"))
    ctl = ControllerNode(RIG, CFG, scenario, memory_buses(net, "controller"), design(CFG, RIG), rec)
    return emu, ctl, rec


def _step(k: int, *nodes: ControllerNode | EmulatorNode) -> None:
    """Lockstep step ``k``: each node takes its peer's frames of the step, then cycles."""
    for node in nodes:
        exp = node.expected(k)
        if exp:
            wait_for(node, exp, k * PERIOD, 0.01)
        node.cycle(k, k * PERIOD)


def test_tracking_stats_on_floats_match_numpy() -> None:
    rng = np.random.default_rng(2)
    e = rng.normal(0.0, 0.01, (900, 4))
    t = np.arange(900) * 0.05  # 45 s: five 10 s windows
    stats = TrackingStats(4)
    for tk, ek in zip(t.tolist(), e.tolist(), strict=True):
        stats.add(tk, ek)
    s = stats.summary()
    assert s["max_abs_error_m"] == np.abs(e).max(axis=0).tolist()
    sum_sq = np.zeros(4)
    for row in e:  # the running sum in the order the node adds it
        sum_sq += row * row
    assert s["rms_error_m"] == np.sqrt(sum_sq / 900).tolist()
    windows = s["max_abs_error_per_window_m"]
    assert list(windows) == ["0-10", "10-20", "20-30", "30-40", "40-50"]
    for j, v in enumerate(windows.values()):
        in_window = (t >= 10 * j) & (t < 10 * (j + 1))
        assert v == np.abs(e[in_window]).max(axis=0).tolist()
    assert all(type(x) is float for x in s["max_abs_error_m"] + s["rms_error_m"])


def test_tracking_stats_without_samples() -> None:
    s = TrackingStats(3).summary()
    assert s["max_abs_error_m"] == s["rms_error_m"] == [0.0, 0.0, 0.0]
    assert s["max_abs_error_per_window_m"] == {}


@pytest.fixture(scope="module")
def running() -> tuple[ControllerNode, MemoryRecorder]:
    """The paper scenario's pair over the in-process bus, 60 cycles: the controller RUNNING."""
    emu, ctl, rec = _pair()
    try:
        for k in range(60):
            _step(k, emu, ctl)
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    return ctl, rec


def test_array_views_are_copies_of_the_cycle_numbers(
    running: tuple[ControllerNode, MemoryRecorder],
) -> None:
    ctl, rec = running
    assert ctl.mode is Mode.RUNNING and ctl.law_calls > 40
    last = [r[2] for r in rec.records if r[0] == "/controller/state"][-1]
    lim = ctl.params.u_limit_m
    for name in ("u", "y", "ydot", "p1", "p2", "u_sent"):
        a = getattr(ctl, name)
        assert isinstance(a, np.ndarray) and a.shape == (4,) and a.dtype == np.float64, name
        a[:] = 123.0  # a copy: the node's own numbers are untouched
        assert not np.any(getattr(ctl, name) == 123.0), name
    assert ctl.y.tolist() == last["y"]
    assert ctl.u.tolist() == last["u"]  # neither limiter acts in the paper run
    np.testing.assert_allclose(ctl.u_sent, ctl.u / lim * 100.0, rtol=1e-12)
    assert np.any(ctl.u != 0.0) and np.all(np.abs(ctl.ydot) < 10.0)


def test_state_property_is_the_law_state(running: tuple[ControllerNode, MemoryRecorder]) -> None:
    ctl, rec = running
    state = ctl.state
    assert isinstance(state, law.ControllerState)
    assert state.k == ctl.law_calls  # the law restarted when RUNNING began
    widths = (state.z_c.shape[1], state.w_buf.shape[1], state.u_hist.shape[1])
    assert (*widths, state.spool.shape[1]) == law.state_widths(ctl.params)
    assert state.u_hist[:, -1].tolist() == [r[2] for r in rec.records][-1]["u"]


def test_records_hold_lists_of_floats_not_shared_with_later_cycles(
    running: tuple[ControllerNode, MemoryRecorder],
) -> None:
    _, rec = running
    states = [r[2] for r in rec.records if r[0] == "/controller/state"]
    a, b = states[-2], states[-1]
    for key in ("y_ref", "y", "e", "v", "u"):
        assert a[key] is not b[key] and a[key] != b[key], key
        assert len(b[key]) == 4 and all(type(x) is float for x in b[key]), key
    assert [len(r) for r in b["z"]] == [3] * 4 and [len(r) for r in b["z_c"]] == [2] * 4
    assert [r[0] for r in b["z"]] == b["y"]
    assert [yr - y for yr, y in zip(b["y_ref"], b["y"], strict=True)] == b["e"]
    tau = b["tau"]
    assert b["y_ref"][0] == 2.0 * math.sin(math.pi / 4 * tau)


def test_expected_frames_follow_the_schedule(
    running: tuple[ControllerNode, MemoryRecorder],
) -> None:
    ctl, _ = running
    for step in range(0, 40):
        got = ctl.expected(step)
        want = {
            bus: frozenset(fid for fid, every in sched if step % every == 0)
            for bus, sched in ctl._expected.items()
        }
        assert got == want
        assert ctl.expected(step + 5 * 7) == want  # cached by the schedule's period
    assert ctl.expected(5)["sensors"] != ctl.expected(6)["sensors"]  # ESTOP every 5 cycles


def _run_with_overruns(limits: dict[str, object], totals: list[int]) -> ControllerNode:
    """The pair in lockstep to RUNNING (cycle 60), then the loop's overrun total per cycle."""
    cfg = with_changes(CFG, limits=limits)
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 2.0)
    emu = EmulatorNode(RIG, cfg, scenario, memory_buses(net, "emulator"))
    ctl = ControllerNode(RIG, cfg, scenario, memory_buses(net, "controller"), design(cfg, RIG))
    try:
        for k in range(60 + len(totals)):
            if k >= 60:
                ctl.note_overruns(totals[k - 60])
            _step(k, emu, ctl)
            if ctl.mode is Mode.FAULT:
                break
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    return ctl


# one miss every 4th cycle for 100 cycles: 3 in any 10 cycles (20 ms), 25 in all
SPREAD = [k // 4 + 1 for k in range(100)]


def test_spread_out_overruns_stay_within_a_windowed_budget() -> None:
    ctl = _run_with_overruns({"overrun_budget": 3, "overrun_window": 0.02}, SPREAD)
    assert ctl.mode is Mode.RUNNING
    assert ctl.overruns == 25
    assert ctl.overruns_counted == 2  # at the last cycle (99): the misses of cycles 92, 96
    assert ctl.summary()["overruns"] == {
        "missed": 25,
        "max_counted": 3,
        "window_s": 0.02,
        "budget": 3,
    }


def test_the_same_overruns_exceed_the_budget_counted_since_start() -> None:
    ctl = _run_with_overruns({"overrun_budget": 3, "overrun_window": 0.0}, SPREAD)
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.CYCLE_OVERRUN)
    assert ctl.overruns == 4  # the fourth miss since start
    assert "4 missed deadlines since start, budget 3" in ctl.fault_detail


def test_a_burst_exceeds_the_windowed_budget() -> None:
    burst = [1] * 20 + [2, 3, 4, 5]  # one, then four more on consecutive cycles
    ctl = _run_with_overruns({"overrun_budget": 3, "overrun_window": 0.02}, burst)
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.CYCLE_OVERRUN)
    assert ctl.overruns == 5 and ctl.overruns_counted == 4
    assert ctl.summary()["overruns"]["max_counted"] == 4
    assert "4 missed deadlines within 0.02 s, budget 3" in ctl.fault_detail


@pytest.mark.parametrize(
    ("window_s", "message"),
    [
        (0.04, "0.04 s holds 20 cycles at 500 Hz, .* CYCLE_OVERRUN could never fire"),
        (1e300, "must be 0 .since start. or 1 us"),
        (float("nan"), "must be 0 .since start. or 1 us"),
    ],
)
def test_a_window_the_budget_can_never_exceed_is_refused(window_s: float, message: str) -> None:
    """Configs built in code are checked by the node: 20 cycles (at most one overrun each)
    cannot hold more than a budget of 20; a window out of range would not even round."""
    cfg = with_changes(CFG, limits={"overrun_budget": 20, "overrun_window": window_s})
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 1.0)
    buses = memory_buses(net, "controller")
    try:
        with pytest.raises(ConfigError, match=message) as err:
            ControllerNode(RIG, cfg, scenario, buses, design(cfg, RIG))
    finally:
        close_all(buses.values())
    assert "\n" not in str(err.value)


def test_a_control_law_error_latches_a_fault_with_the_valves_safe() -> None:
    """The task law raising (here: a reference with no answer at law call 20) is a latched
    FAULT INTERNAL naming it: announced by the heartbeat in that cycle, the valves disabled at
    spool 0, one event; after a reset the outputs start again from spool 0."""
    from hil.errors import KinematicsError

    net = MemoryNetwork()
    scenario = load_scenario("tilt", RIG.n_legs, 2.0)
    rec = MemoryRecorder()
    emu = EmulatorNode(RIG, CFG, scenario, memory_buses(net, "emulator"))
    ctl = ControllerNode(
        RIG, CFG, scenario, memory_buses(net, "controller"), design(CFG, RIG, scenario), rec
    )
    assert ctl.targets is not None
    real = ctl.targets.step_rows
    raised: list[bool] = []

    def failing(*args: object) -> object:
        if ctl.law_calls == 20 and not raised:
            raised.append(True)
            raise KinematicsError("rpy: roll = 15.002 deg is outside the workspace")
        return real(*args)  # type: ignore[arg-type]

    ctl.targets.step_rows = failing  # type: ignore[method-assign,assignment]
    modes, fault_k = [], None
    try:
        for k in range(160):
            if k == 100:
                ctl.reset_requested = True
            _step(k, emu, ctl)
            modes.append(ctl.mode)
            if ctl.mode is Mode.FAULT and fault_k is None:
                fault_k = k
                assert (ctl.fault, ctl.law_calls) == (Fault.INTERNAL, 20)
                assert "control law: rpy: roll" in ctl.fault_detail
                ctl._u_sent = [40.0] * RIG.n_legs  # as if the last command had been 40 %
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    assert fault_k is not None and modes[fault_k + 1 : 100] == [Mode.FAULT] * (99 - fault_k)
    sent = _valve_frames(ctl, rec)
    at_fault = sent[fault_k]  # the heartbeat first, announcing the fault, then safe commands
    assert at_fault[0]["name"] == "CTRL_HEARTBEAT"
    assert (at_fault[0]["State"], at_fault[0]["FaultCode"]) == (Mode.FAULT, Fault.INTERNAL)
    cmds = [v for v in at_fault if v["name"].startswith("VALVE_CMD")]
    assert len(cmds) == 4 and all(v["Enable"] == 0 and v["SpoolSetpoint"] == 0 for v in cmds)
    assert sum("FAULT (INTERNAL: control law" in e[3] for e in rec.events) == 1
    assert any(v.get("Enable") == 1 and v["SpoolSetpoint"] != 0 for v in sent[fault_k - 1])
    # reset: the first enabled commands start from spool 0, not from the stale 40 %
    first = next(k for k in range(101, 160) if any(v.get("Enable") == 1 for v in sent[k]))
    assert modes[first] in (Mode.READY, Mode.RUNNING) and ctl.mode is Mode.RUNNING
    assert all(abs(v["SpoolSetpoint"]) < 1.0 for v in sent[first] if v.get("Enable") == 1)


def _valve_frames(ctl: ControllerNode, rec: MemoryRecorder) -> dict[int, list[dict[str, Any]]]:
    """What the controller sent on the valves bus, decoded, per cycle."""
    db = ctl.db["valves"]
    sent: dict[int, list[dict[str, Any]]] = {}
    for bus, m, t_ns, tx in rec.frames:
        if tx and bus == "valves":
            name = db.get_message_by_frame_id(m.arbitration_id).name
            values: Any = db.decode_message(m.arbitration_id, bytes(m.data), decode_choices=False)
            sent.setdefault(t_ns // PERIOD, []).append({"name": name, **values})
    return sent


def test_stopping_a_running_controller_disables_the_valves_on_a_frame() -> None:
    """A loop told to stop (SIGTERM) ends between two cycles with the valves enabled;
    `safe_stop` goes to SAFE and writes one more cycle: the heartbeat announcing SAFE, every
    valve command disabled at spool 0, one period after the last cycle, logged."""
    emu, ctl, rec = _pair()
    try:
        assert ctl.safe_stop() is False  # before the first cycle: nothing to stop
        for k in range(60):
            _step(k, emu, ctl)
        assert ctl.mode is Mode.RUNNING
        assert ctl.safe_stop() is True
        assert (ctl.mode, ctl.fault) == (Mode.SAFE, Fault.NONE)
        assert ctl.safe_stop() is False  # the valves are off: nothing more to send
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    sent = _valve_frames(ctl, rec)
    assert max(sent) == 60  # one cycle after the last one (59)
    assert any(v.get("Enable") == 1 and v["SpoolSetpoint"] != 0 for v in sent[59])
    last = sent[60]
    assert last[0]["name"] == "CTRL_HEARTBEAT" and last[0]["State"] == Mode.SAFE
    cmds = [v for v in last if v["name"].startswith("VALVE_CMD")]
    assert len(cmds) == 4 and all(v["Enable"] == 0 and v["SpoolSetpoint"] == 0 for v in cmds)
    assert ctl.transitions[-1] == (60 * PERIOD / 1e9, "SAFE", "NONE")
    assert any("stopped: valves to the safe state" in e[3] for e in rec.events)


def test_stopping_a_listen_only_or_faulted_controller_sends_nothing() -> None:
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 1.0)
    rec = MemoryRecorder()
    buses = memory_buses(net, "controller")
    ctl = ControllerNode(RIG, CFG, scenario, buses, design(CFG, RIG), rec, listen_only=True)
    try:
        ctl.cycle(0, 0)
        ctl.mode = Mode.RUNNING  # as if it were: listen-only never transmits
        assert ctl.safe_stop() is False
        ctl.listen_only = False
        ctl.mode, ctl.fault = Mode.FAULT, Fault.SENSOR_TIMEOUT
        assert ctl.safe_stop() is False  # a fault latched: the valves are already off
        assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.SENSOR_TIMEOUT)
    finally:
        close_all(ctl.buses.values())
    assert not [f for f in rec.frames if f[3]]  # nothing transmitted


def _pair_with_panel(
    faults: str,
    steps: int,
    panel: Any,
    rec: MemoryRecorder | None = None,
    duration_s: float = 30.0,
) -> tuple[ControllerNode, list[tuple[float, str, str]]]:
    """The paper pair over the in-process bus, with an operator panel on the valves bus:
    ``panel(k)`` returns the ResetRequest to send before cycle ``k`` (None: no frame)."""
    from hil.can.packer import Packer
    from plant_emulator.faults import FaultPlan

    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, duration_s)
    emu = EmulatorNode(
        RIG, CFG, scenario, memory_buses(net, "emulator"), None, FaultPlan.parse([faults])
    )
    ctl = ControllerNode(RIG, CFG, scenario, memory_buses(net, "controller"), design(CFG, RIG), rec)
    ctl.emulator = emu  # type: ignore[attr-defined]  # for the tests' eyes only
    tx = net.bus("valves")
    packer = Packer(ctl.db["valves"])
    try:
        for k in range(steps):
            request = panel(k)
            if request is not None:
                tx.send(packer.pack("CTRL_RESET", {"ResetRequest": request}, k * PERIOD))
            _step(k, emu, ctl)
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values(), tx])
    return ctl, ctl.transitions


def test_a_held_reset_request_never_clears_a_fault_latched_after_it() -> None:
    """A stuck reset button (ResetRequest = 1 every 100 ms from the start): the E-stop at
    0.5-0.7 s latches FAULT ESTOP and its release must not restart anything."""
    ctl, tr = _pair_with_panel("estop@0.5-0.7", 600, lambda k: 1 if k % 50 == 0 else None)
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.ESTOP)
    assert [m for _, m, _ in tr].count("RUNNING") == 1, tr


def test_a_new_press_after_the_cause_is_gone_resets() -> None:
    """The panel sends 0 every 20 ms, 1 from 0.9 to 1.0 s (a press after the E-stop's
    release at 0.7 s): the fault is left, once."""
    ctl, tr = _pair_with_panel(
        "estop@0.5-0.7", 600, lambda k: (1 if 450 <= k < 500 else 0) if k % 10 == 0 else None
    )
    modes = [m for _, m, _ in tr]
    assert modes.count("FAULT") == 1 and modes.count("RUNNING") == 2, tr
    assert (ctl.mode, ctl.fault) == (Mode.RUNNING, Fault.NONE)
    t_reset = next(t for t, m, _ in tr if m == "WAIT_SENSORS" and t > 0.5)
    assert 0.9 <= t_reset <= 0.96  # at the press (the debounce's 3rd frame), not before
    emu = ctl.emulator  # type: ignore[attr-defined]
    assert emu.counters.safe_stops == RIG.n_legs  # the drivers saw the E-stop too: SAFE


def test_a_press_while_the_cause_holds_is_not_kept_for_later() -> None:
    """Pressed (and held) while the E-stop is still down: refused, and the release of the
    E-stop afterwards does not turn the held press into a reset."""
    ctl, tr = _pair_with_panel(
        "estop@0.5-1.0", 700, lambda k: (1 if k >= 300 else 0) if k % 10 == 0 else None
    )
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.ESTOP)
    assert [m for _, m, _ in tr].count("RUNNING") == 1, tr


class _FailingBus:
    """A node's bus whose ``send`` or ``recv`` raises like SocketCAN's ENOBUFS / ENETDOWN
    while ``failing`` is set (wraps the real in-process bus)."""

    def __init__(self, inner: Any, what: str) -> None:
        self.inner, self.what, self.failing = inner, what, False
        self.sent_while_failing = 0

    def send(self, msg: Any, timeout: float | None = None) -> None:
        if self.failing and self.what == "send":
            import can

            raise can.CanOperationError("Failed to transmit: No buffer space available", 105)
        self.inner.send(msg, timeout)

    def recv(self, timeout: float | None = None) -> Any:
        if self.failing and self.what == "recv":
            import can

            raise can.CanOperationError("Error receiving: Network is down", 100)
        return self.inner.recv(timeout)

    def shutdown(self) -> None:
        self.inner.shutdown()


@pytest.mark.parametrize(("bus", "what"), [("valves", "send"), ("sensors", "recv")])
def test_a_failing_bus_latches_bus_error_and_the_valves_are_disabled(bus: str, what: str) -> None:
    """`send`/`recv` raising (TX queue full, bus-off, interface down) was an exception out of
    the loop (the node died with the valves last enabled); now a latched FAULT BUS_ERROR
    naming it, and once the bus works again the commands are spool 0, disabled."""
    emu, ctl, rec = _pair()
    flaky = _FailingBus(ctl.buses[bus], what)
    ctl.buses = {**ctl.buses, bus: flaky}  # type: ignore[dict-item]
    try:
        for k in range(120):
            flaky.failing = 60 <= k < 63
            _step(k, emu, ctl)
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.BUS_ERROR)
    assert f"{bus} bus: {what} failed (CanOperationError" in ctl.fault_detail
    t_fault = next(t for t, m, _ in ctl.transitions if m == "FAULT")
    assert t_fault == pytest.approx(60 * PERIOD / 1e9)
    sent = _valve_frames(ctl, rec)
    for k in range(64, 120):  # the bus works again: disabled commands only
        cmds = [v for v in sent[k] if v["name"].startswith("VALVE_CMD")]
        assert len(cmds) == 4 and all(v["Enable"] == 0 and v["SpoolSetpoint"] == 0 for v in cmds)
    assert sum("BUS_ERROR" in e[3] for e in rec.events) == 1  # one event, not one per cycle
    # the emulated drivers end disabled (their watchdog, or the disable commands)
    assert all(d.state.name != "ENABLED" for d in emu.drivers)
    # a frame that did not go out gave its counter value back: the drivers saw no gap
    assert "COUNTER_SKIPPED" not in emu.counters.rejected_by_reason


def test_after_a_reset_the_scenario_starts_over() -> None:
    """The reference after a reset was the one of the time the fault left it at (a step of up
    to the reference's whole amplitude); now RUNNING starts the scenario at tau = 0, and the
    emulator's load starts over with it."""
    rec = MemoryRecorder()
    ctl, tr = _pair_with_panel(
        "estop@0.5-0.7", 600, lambda k: (1 if 450 <= k < 500 else 0) if k % 10 == 0 else None, rec
    )
    t_second = [t for t, m, _ in tr if m == "RUNNING"][1]
    assert ctl.t_run_ns == round(t_second * 1e9) and ctl.runs == 2
    states = [r for topic, _, r in rec.records if topic == "/controller/state"]
    after = [r for r in states if r["t"] >= t_second - 1e-9]
    assert after[0]["tau"] == pytest.approx(0.0, abs=1e-12)
    assert after[0]["y_ref"] == pytest.approx(states[0]["y_ref"])  # the scenario's start again
    emu = ctl.emulator  # type: ignore[attr-defined]
    assert emu.load_t0_ns == round(t_second * 1e9)  # the cycle that sent the heartbeat


def test_a_reset_is_refused_while_a_valve_driver_is_unheard() -> None:
    """VALVE_STATUS_1 lost for good: a press at 0.6 s was accepted (READY then enabled all four
    valves, the unheard one too); the valve side must be healthy for a reset."""
    ctl, tr = _pair_with_panel(
        "dropout:VALVE_STATUS_1@0.3",
        500,
        lambda k: (1 if 300 <= k < 350 else 0) if k % 10 == 0 else None,
    )
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.VALVE_TIMEOUT)
    assert [m for _, m, _ in tr] == ["WAIT_SENSORS", "READY", "RUNNING", "FAULT"], tr


def test_frames_of_ids_the_controller_does_not_consume_are_ignored() -> None:
    """Foreign traffic on an unfiltered bus (PCAN): not logged, not counted as rejected (an
    error frame at 0x080 was counted as a rejected CTRL_HEARTBEAT-sized UNKNOWN_ID)."""
    import can

    net = MemoryNetwork()
    rec = MemoryRecorder()
    scenario = load_scenario("paper", RIG.n_legs, 1.0)
    ctl = ControllerNode(RIG, CFG, scenario, memory_buses(net, "controller"), design(CFG, RIG), rec)
    try:
        for fid in (0x123, 0x080, 0x7FF):
            ctl.on_frame("sensors", can.Message(arbitration_id=fid, is_extended_id=False), 0)
        pos = ctl.db["sensors"].get_message_by_name("POS_1").frame_id
        bad = can.Message(arbitration_id=pos, data=b"\0" * 3, is_extended_id=False)
        ctl.on_frame("sensors", bad, 0)  # a frame it consumes, of the wrong length
    finally:
        close_all(ctl.buses.values())
    assert ctl.frames_received == 1 and ctl.rejected == {"BAD_DLC": 1}
    assert len(rec.frames) == 1


def test_after_a_reset_the_emulator_runs_as_long_as_the_controllers_new_run() -> None:
    """The emulator's end stayed duration + allowance from its own start: after a late
    reset it stopped in the middle of the controller's second run (review)."""
    ctl, tr = _pair_with_panel(
        "estop@0.5-0.7",
        600,
        lambda k: (1 if 450 <= k < 500 else 0) if k % 10 == 0 else None,
        duration_s=1.0,
    )
    emu = ctl.emulator  # type: ignore[attr-defined]
    t_reset = next(t for t, m, _ in tr if m == "WAIT_SENSORS" and t > 0.5)
    first_end = emu.n_steps + emu.allowance_steps
    assert emu.end_step > first_end
    # counted from the reset's heartbeat (read before the emulator's next step)
    assert emu.end_step == round(t_reset / (PERIOD / 1e9)) + first_end


def test_a_stop_whose_frames_cannot_be_sent_is_a_bus_error_not_safe() -> None:
    """safe_stop with the valves bus failing said SAFE with nothing sent (review)."""
    emu, ctl, _ = _pair()
    flaky = _FailingBus(ctl.buses["valves"], "send")
    ctl.buses = {**ctl.buses, "valves": flaky}  # type: ignore[dict-item]
    try:
        for k in range(60):
            _step(k, emu, ctl)
        assert ctl.mode is Mode.RUNNING
        flaky.failing = True
        assert ctl.safe_stop() is False
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.BUS_ERROR)
    assert ctl.summary()["mode"] == "FAULT"


def test_a_receive_error_is_announced_in_the_same_cycle_and_keeps_an_earlier_cause() -> None:
    import can

    emu, ctl, rec = _pair()
    try:
        assert ctl.hb_every == 5
        for k in range(62):
            for node in (emu, ctl):
                exp = node.expected(k)
                if exp:
                    wait_for(node, exp, k * PERIOD, 0.01)
                if node is ctl and k == 61:  # not a heartbeat period (every 5th step)
                    ctl.on_bus_error("sensors", "recv", can.CanOperationError("down"), k * PERIOD)
                node.cycle(k, k * PERIOD)
        ctl.on_bus_error("sensors", "recv", can.CanOperationError("still down"), 62 * PERIOD)
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    beats = [v for v in _valve_frames(ctl, rec)[61] if v["name"] == "CTRL_HEARTBEAT"]
    assert beats and beats[0]["State"] == Mode.FAULT and beats[0]["FaultCode"] == Fault.BUS_ERROR
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.BUS_ERROR)
    assert sum("BUS_ERROR" in e[3] for e in rec.events) == 1


def test_a_bus_error_does_not_replace_a_latched_fault() -> None:
    import can

    ctl, _ = _pair_with_panel("estop@0.5", 300, lambda k: None, duration_s=1.0)
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.ESTOP)
    ctl.on_bus_error("sensors", "recv", can.CanOperationError("down"), 300 * PERIOD)
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.ESTOP)


class _HeartbeatGate:
    """The controller's valves bus with its ``CTRL_HEARTBEAT`` frames kept off the bus while
    ``closed`` is set (a controller whose heartbeat task died while the cycle goes on)."""

    def __init__(self, inner: Any, hb_id: int) -> None:
        self.inner, self.hb_id, self.closed = inner, hb_id, False

    def send(self, msg: Any, timeout: float | None = None) -> None:
        if not (self.closed and msg.arbitration_id == self.hb_id):
            self.inner.send(msg, timeout)

    def recv(self, timeout: float | None = None) -> Any:
        return self.inner.recv(timeout)

    def shutdown(self) -> None:
        self.inner.shutdown()


def test_a_lost_heartbeat_stops_the_drivers_and_blocks_the_reset_until_it_is_back() -> None:
    """The heartbeat is kept off the bus from 0.3 s while the commands go on: after
    ``heartbeat_timeout`` the emulated drivers go SAFE (HEARTBEAT_LOST), the controller
    latches VALVE_FAULT naming it, a reset pressed while the heartbeat is still missing is
    refused, and one pressed after it is back starts the run again."""
    from hil.can.packer import Packer

    emu, ctl, _ = _pair(30.0)
    hb_id = ctl.db["valves"].get_message_by_name("CTRL_HEARTBEAT").frame_id
    gate = _HeartbeatGate(ctl.buses["valves"], hb_id)
    ctl.buses = {**ctl.buses, "valves": gate}  # type: ignore[dict-item]
    panel = emu.buses["valves"]  # the panel's frames come from the emulator's side
    packer = Packer(ctl.db["valves"])
    try:
        for k in range(700):
            gate.closed = 150 <= k < 450
            if k % 10 == 0:  # the panel: pressed 0.6-0.7 s (heartbeat gone), 1.0-1.1 s (back)
                press = 300 <= k < 350 or 500 <= k < 550
                panel.send(packer.pack("CTRL_RESET", {"ResetRequest": int(press)}, k * PERIOD))
            _step(k, emu, ctl)
            if k == 400:
                assert {(d.state.name, d.fault.name) for d in emu.drivers} == {
                    ("SAFE", "HEARTBEAT_LOST")
                }
                assert all(t == 0.0 for t in emu.spool_targets)
                assert ctl.mode is Mode.FAULT
                assert "VALVE_STATUS_1: SAFE (HEARTBEAT_LOST)" in ctl.fault_detail
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    tr = ctl.transitions
    t_fault = next(t for t, m, _ in tr if m == "FAULT")
    timeout_s = CFG.timeouts.heartbeat_timeout
    # the last heartbeat went out at or before 0.3 s; the drivers' SAFE is seen a cycle later
    assert 0.3 + timeout_s - 0.02 <= t_fault <= 0.3 + timeout_s + 0.01, tr
    assert next(f for _, m, f in tr if m == "FAULT") == "VALVE_FAULT"
    modes = [m for _, m, _ in tr]
    assert modes.count("RUNNING") == 2 and modes.count("FAULT") == 1, tr
    t_reset = next(t for t, m, _ in tr if m == "WAIT_SENSORS" and t > 0.3)
    assert 1.0 <= t_reset <= 1.06, tr  # the second press; the first was refused
    assert (ctl.mode, ctl.fault) == (Mode.RUNNING, Fault.NONE)
    assert emu.counters.safe_stops == RIG.n_legs and emu.counters.watchdog_trips == 0


def test_a_classic_node_does_not_take_can_fd_frames() -> None:
    """On buses configured classic (the default) an FD frame with a consumed ID and a valid
    payload is rejected (UNKNOWN_ID) by both nodes and never reaches the control law."""
    import can

    from hil.can.packer import Packer

    def as_fd(msg: can.Message) -> can.Message:
        return can.Message(arbitration_id=msg.arbitration_id, data=msg.data, is_fd=True)

    emu, ctl, _ = _pair()
    try:
        for k in range(40):
            _step(k, emu, ctl)
        assert ctl.mode is Mode.RUNNING
        good = dict(ctl.parser["sensors"].values("POS_1") or {})
        forged = Packer(ctl.db["sensors"]).pack(
            "POS_1", {"Position": 0.5, "Velocity": 0.0, "Status": 0}, 40 * PERIOD
        )
        ctl.on_frame("sensors", as_fd(forged), 40 * PERIOD)
        assert ctl.rejected == {"UNKNOWN_ID": 1}
        assert ctl.parser["sensors"].values("POS_1") == good
        cmd = Packer(ctl.db["valves"]).pack(
            "VALVE_CMD_1", {"SpoolSetpoint": 0.0, "Enable": 0, "Mode": 0}, 40 * PERIOD
        )
        emu.on_frame("valves", as_fd(cmd), 40 * PERIOD)
        assert emu.counters.rejected_by_reason == {"UNKNOWN_ID": 1}
        assert emu.pending[0] is None
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])


@pytest.mark.parametrize("spec", ["dropout:ESTOP@0.6-0.7", "delay:ESTOP=3@0.6-0.7"])
def test_a_lost_estop_frame_is_the_cause_not_the_drivers_reaction_to_it(spec: str) -> None:
    """The panel's frames lost (or late) on both buses: the drivers go SAFE (ESTOP) on the same
    step the controller's ESTOP times out, and in one process their status arrives in that
    cycle; the latched cause must be ESTOP (it was VALVE_FAULT, "SAFE (ESTOP)")."""
    ctl, _ = _pair_with_panel(spec, 400, lambda k: None)
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.ESTOP), ctl.fault_detail
    assert "ESTOP frame lost" in ctl.fault_detail
    emu = ctl.emulator  # type: ignore[attr-defined]
    assert emu.counters.safe_stops == RIG.n_legs  # they went SAFE (ESTOP) too
    assert {d.state.name for d in emu.drivers} == {"DISABLED"}  # released: disable commands


def test_a_reset_is_refused_while_a_driver_reports_what_keeps_it_disabled() -> None:
    """E-stop at 0.3-0.4 s, released; from 0.5 to 0.8 s the drivers do not see the
    controller's heartbeat (their receive side, not the controller's: it keeps sending), so
    they stay DISABLED and report HEARTBEAT_LOST. A reset pressed then is refused and names
    it; one pressed after it clears starts the run again."""
    from hil.can.packer import Packer
    from plant_emulator.faults import FaultPlan
    from plant_emulator.valve_driver import ValveFault

    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 30.0)
    emu = EmulatorNode(
        RIG, CFG, scenario, memory_buses(net, "emulator"), None, FaultPlan.parse(["estop@0.3-0.4"])
    )
    ctl = ControllerNode(RIG, CFG, scenario, memory_buses(net, "controller"), design(CFG, RIG))
    own_view = emu._stop_cause
    deaf = [False]

    def stop_cause(t_ns: int) -> ValveFault:
        cause = own_view(t_ns)
        return ValveFault.HEARTBEAT_LOST if deaf[0] and cause is ValveFault.NONE else cause

    emu._stop_cause = stop_cause  # type: ignore[method-assign]
    panel, packer = net.bus("valves"), Packer(ctl.db["valves"])
    details = []
    try:
        for k in range(600):
            deaf[0] = 250 <= k < 400
            if k % 10 == 0:  # presses at 0.6-0.7 s (drivers deaf) and 0.9-1.0 s
                press = 300 <= k < 350 or 450 <= k < 500
                panel.send(packer.pack("CTRL_RESET", {"ResetRequest": int(press)}, k * PERIOD))
            _step(k, emu, ctl)
            if k == 340:
                states = {(d.state.name, d.fault.name) for d in emu.drivers}
                assert states == {("DISABLED", "HEARTBEAT_LOST")}
                details.append(ctl._detail_now)
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values(), panel])
    assert details == ["VALVE_STATUS_1: DISABLED (HEARTBEAT_LOST)"]
    modes = [m for _, m, _ in ctl.transitions]
    assert modes.count("RUNNING") == 2 and modes.count("FAULT") == 1, ctl.transitions
    t_reset = next(t for t, m, _ in ctl.transitions if m == "WAIT_SENSORS" and t > 0.3)
    assert 0.9 <= t_reset <= 0.96, ctl.transitions  # the second press; the first refused
    assert (ctl.mode, ctl.fault) == (Mode.RUNNING, Fault.NONE)


def test_valves_that_do_not_enable_in_ready_are_a_fault_naming_why() -> None:
    """The drivers never see the controller's heartbeat (their side): asked to enable in
    READY, they stay DISABLED (HEARTBEAT_LOST). The controller waited in READY, its valves
    enabled at spool 0, until the run's end; now VALVE_FAULT after ``enable_timeout``,
    naming the driver's state and code, and the valves are disabled."""
    from plant_emulator.valve_driver import ValveFault

    emu, ctl, rec = _pair(30.0)
    own_view = emu._stop_cause

    def deaf_once_ready(t_ns: int) -> ValveFault:  # ready in WAIT_SENSORS, deaf from READY
        return ValveFault.HEARTBEAT_LOST if ctl.mode is Mode.READY else own_view(t_ns)

    emu._stop_cause = deaf_once_ready  # type: ignore[method-assign]
    try:
        for k in range(200):
            _step(k, emu, ctl)
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.VALVE_FAULT)
    assert ctl.fault_detail == (
        "VALVE_STATUS_1: DISABLED (HEARTBEAT_LOST): not ENABLED 200 ms after READY"
    )
    t_ready = next(t for t, m, _ in ctl.transitions if m == "READY")
    t_fault = next(t for t, m, _ in ctl.transitions if m == "FAULT")
    assert t_fault - t_ready == pytest.approx(CFG.timeouts.enable_timeout + 0.002, abs=1e-9)
    cmds = [v for v in _valve_frames(ctl, rec)[199] if v["name"].startswith("VALVE_CMD")]
    assert len(cmds) == 4 and all(v["Enable"] == 0 for v in cmds)


def test_ready_waits_for_every_driver_disabled_without_a_fault_code() -> None:
    """A controller started (or restarted) while the drivers are still SAFE from a lost
    heartbeat: WAIT_SENSORS' disable commands must bring them to DISABLED before READY
    asks them to enable (a driver leaves SAFE only on a disable command; entering READY at
    once left them SAFE and the run in VALVE_FAULT after enable_timeout)."""
    cfg = with_changes(CFG, timeouts={"valve_watchdog": 0.5})  # the heartbeat rule acts first
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 30.0)
    emu = EmulatorNode(RIG, cfg, scenario, memory_buses(net, "emulator"))
    first = ControllerNode(RIG, cfg, scenario, memory_buses(net, "controller"), design(cfg, RIG))
    second = None
    try:
        for k in range(60):
            _step(k, emu, first)
        assert first.mode is Mode.RUNNING
        close_all(first.buses.values())  # the controller process dies
        for k in range(60, 100):  # 80 ms: past heartbeat_timeout, within the watchdog
            emu.cycle(k, k * PERIOD)
        assert {(d.state.name, d.fault.name) for d in emu.drivers} == {("SAFE", "HEARTBEAT_LOST")}
        second = ControllerNode(
            RIG, cfg, scenario, memory_buses(net, "controller"), design(cfg, RIG)
        )
        for k in range(100, 200):
            _step(k, emu, second)
    finally:
        close_all([*emu.buses.values(), *(second.buses.values() if second else [])])
    assert (second.mode, second.fault) == (Mode.RUNNING, Fault.NONE), second.transitions
    modes = [m for _, m, _ in second.transitions]
    assert modes[:3] == ["WAIT_SENSORS", "READY", "RUNNING"]


def test_a_reset_waits_until_the_missed_deadlines_have_left_the_window() -> None:
    """CYCLE_OVERRUN (5 misses on consecutive cycles, budget 3, window 0.1 s): a reset
    pressed while they are still in the window is refused (RUNNING would fault again at
    once: READY -> FAULT in the same cycle); one pressed after the window has passed starts
    the run again."""
    from hil.can.packer import Packer

    cfg = with_changes(CFG, limits={"overrun_budget": 3, "overrun_window": 0.1})
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 30.0)
    emu = EmulatorNode(RIG, cfg, scenario, memory_buses(net, "emulator"))
    ctl = ControllerNode(RIG, cfg, scenario, memory_buses(net, "controller"), design(cfg, RIG))
    panel, packer = net.bus("valves"), Packer(ctl.db["valves"])
    refused = []
    try:
        for k in range(400):
            ctl.note_overruns(min(max(k - 59, 0), 5))  # misses at cycles 60..64 (0.12 s)
            if k % 10 == 0:  # presses at 0.16-0.18 s (in the window) and 0.5-0.52 s
                press = 80 <= k < 90 or 250 <= k < 260
                panel.send(packer.pack("CTRL_RESET", {"ResetRequest": int(press)}, k * PERIOD))
            _step(k, emu, ctl)
            if k == 85:
                refused.append((ctl.mode, ctl._detail_now))
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values(), panel])
    assert refused == [(Mode.FAULT, "5 missed deadlines within 0.1 s, budget 3")]
    modes = [m for _, m, _ in ctl.transitions]
    assert modes.count("FAULT") == 1 and modes.count("RUNNING") == 2, ctl.transitions
    assert (ctl.mode, ctl.fault) == (Mode.RUNNING, Fault.NONE)


def test_a_listen_only_controller_stays_in_wait_sensors(monkeypatch: pytest.MonkeyPatch) -> None:
    """Against drivers without the heartbeat rule (DISABLED, no code, before they are
    configured: commissioning step 3), listen-only went READY and faulted VALVE_FAULT 200 ms
    later (no enable commands sent). It waits in WAIT_SENSORS, all frames valid."""
    from plant_emulator.valve_driver import ValveFault

    monkeypatch.setattr(EmulatorNode, "_stop_cause", lambda self, t_ns: ValveFault.NONE)
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 1.0)
    emu = EmulatorNode(RIG, CFG, scenario, memory_buses(net, "emulator"))
    buses = memory_buses(net, "controller")
    ctl = ControllerNode(RIG, CFG, scenario, buses, design(CFG, RIG), listen_only=True)
    try:
        for k in range(300):
            emu.cycle(k, k * PERIOD)
            wait_for(ctl, ctl.expected(k), k * PERIOD, 0.01)
            ctl.cycle(k, k * PERIOD)
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    assert [m for _, m, _ in ctl.transitions] == ["WAIT_SENSORS"], ctl.transitions
    assert ctl.rejected == {}


def test_fd_buses_carry_fd_frames_both_ways() -> None:
    """``buses.*.fd = true``: the nodes' packers sent classic frames (the parsers then took
    them as other traffic on an FD node only by luck of accept_fd); now FD, and the run
    starts as on classic buses."""
    from hil.can.bus import BusConfig

    cfg = with_changes(
        CFG,
        buses={
            "valves": BusConfig("virtual", "valves", fd=True),
            "sensors": BusConfig("virtual", "sensors", fd=True),
        },
    )
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 1.0)
    rec = MemoryRecorder()
    emu = EmulatorNode(RIG, cfg, scenario, memory_buses(net, "emulator"))
    ctl = ControllerNode(RIG, cfg, scenario, memory_buses(net, "controller"), design(cfg, RIG), rec)
    try:
        for k in range(100):
            _step(k, emu, ctl)
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    assert ctl.mode is Mode.RUNNING and ctl.rejected == {}
    assert emu.counters.frames_rejected == 0
    sent = [msg for _, msg, _, tx in rec.frames if tx]
    got = [msg for _, msg, _, tx in rec.frames if not tx]
    assert sent and got and all(m.is_fd for m in sent + got)


def test_a_run_that_never_starts_says_what_it_waited_for() -> None:
    """A displacement sensor reporting INIT for good: WAIT_SENSORS until the run's time is
    up; the summary said only "never got ready", now which message and why."""
    from plant_emulator.faults import FaultPlan

    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 0.1)
    emu = EmulatorNode(
        RIG, CFG, scenario, memory_buses(net, "emulator"), None, FaultPlan.parse(["status:POS_2=1"])
    )
    ctl = ControllerNode(RIG, CFG, scenario, memory_buses(net, "controller"), design(CFG, RIG))
    try:
        for k in range(100):
            _step(k, emu, ctl)
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    summary = ctl.summary()
    assert summary["started"] is False
    assert summary["waiting_for"] == "POS_2: Status INIT"
