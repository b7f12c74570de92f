"""Closed loop over CAN frames on python-can's virtual bus, both nodes in this process.

The lockstep tests drive the two nodes exactly as `hil.session.run_embedded` does (emulator,
then controller, each waiting for the other's frames of the step), with the option to stop
one node part-way to see how the other reacts.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.node import ControllerNode
from controller.states import Fault, Mode
from hil.config import load_rig
from hil.nodeconfig import NodeConfig, with_changes
from hil.runtime.loop import close_all, wait_for
from hil.runtime.recorder import MemoryRecorder, NullRecorder
from hil.scenario import load_scenario
from hil.session import (
    LOCKSTEP_PUMP_STEPS,
    LOG_NOT_READY,
    _virtual,
    design,
    open_node_buses,
    ready_logs,
    run_embedded,
)
from hil.simulation import simulate_paper
from plant_emulator.faults import FaultPlan
from plant_emulator.node import EmulatorNode
from plant_emulator.valve_driver import ValveState

CFG = with_changes(NodeConfig(), loop={"mode": "lockstep"})
RIG = load_rig()
PERIOD = CFG.loop.period_ns


def make_pair(
    duration_s: float, faults: FaultPlan | None = None, tag: str = "t"
) -> tuple[EmulatorNode, ControllerNode, MemoryRecorder]:
    cfg = _virtual(CFG, f"test-{tag}-{id(faults)}")
    scenario = load_scenario("paper", RIG.n_legs, duration_s)
    rec = MemoryRecorder()
    emu = EmulatorNode(RIG, CFG, scenario, open_node_buses(cfg, "emulator"), rec, faults)
    ctl = ControllerNode(
        RIG, CFG, scenario, open_node_buses(cfg, "controller"), design(CFG, RIG), rec
    )
    return emu, ctl, rec


def drive(
    emu: EmulatorNode,
    ctl: ControllerNode,
    steps: int,
    *,
    emu_until: int | None = None,
    ctl_until: int | None = None,
) -> None:
    """Alternate the nodes for ``steps``; a node stops cycling at its ``*_until`` step."""
    try:
        for k in range(steps):
            pair: tuple[tuple[EmulatorNode | ControllerNode, int | None], ...] = (
                (emu, emu_until),
                (ctl, ctl_until),
            )
            for node, until in pair:
                if until is not None and k >= until:
                    continue
                exp = node.expected(k)
                if exp:
                    wait_for(node, exp, k * PERIOD, 0.01)
                node.cycle(k, k * PERIOD)
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])


def test_start_up_reaches_running_with_all_frames_valid() -> None:
    emu, ctl, rec = make_pair(1.0)
    drive(emu, ctl, 50)
    assert ctl.mode is Mode.RUNNING
    assert ctl.rejected == {}
    assert emu.counters.frames_rejected == 0
    assert [d.state for d in emu.drivers] == [ValveState.ENABLED] * 4
    names = [m for _, _, _, m in rec.events if "->" in m and "valve" not in m]
    assert names[:3] == ["INIT -> WAIT_SENSORS", "WAIT_SENSORS -> READY", "READY -> RUNNING"]


def test_two_lockstep_runs_give_identical_frames() -> None:
    runs = []
    for tag in ("a", "b"):
        emu, ctl, rec = make_pair(1.0, tag=tag)
        drive(emu, ctl, 200)
        runs.append([(bus, m.arbitration_id, bytes(m.data), t, tx) for bus, m, t, tx in rec.frames])
    assert len(runs[0]) > 200 * 12
    assert runs[0] == runs[1]


def test_corrupted_sensor_crc_is_rejected_and_never_reaches_the_law() -> None:
    emu, ctl, rec = make_pair(1.0, FaultPlan.parse(["crc:POS_1@0.1-0.2"]))
    drive(emu, ctl, 150)
    corrupted = 50  # POS_1 every 2 ms over 0.1-0.2 s
    assert ctl.rejected == {"CRC": corrupted}
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.SENSOR_INVALID)
    # the law ran only before the first corrupted frame (t < 0.1 s: steps 3..49)
    states = [r for r in rec.records if r[0] == "/controller/state"]
    assert states and max(r[2]["t"] for r in states) < 0.1
    assert ctl.law_calls == len(states)
    # the valves were sent to the safe state: spool 0, disabled, from the fault on
    assert np.all(ctl.u == 0)
    assert [d.state for d in emu.drivers] == [ValveState.DISABLED] * 4


def test_dead_emulator_faults_the_controller_within_timeout_plus_two_cycles() -> None:
    emu, ctl, rec = make_pair(2.0)
    last = 100  # the emulator's last cycle
    drive(emu, ctl, 140, emu_until=last + 1)
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.SENSOR_TIMEOUT)
    t_fault = next(t for t, _, name, m in rec.events if name == "state" and "FAULT" in m)
    budget = CFG.timeouts.sensor_timeout * 1e9 + 2 * PERIOD
    assert 0 < t_fault - last * PERIOD <= budget


def test_dead_controller_nulls_the_spools_within_the_watchdog() -> None:
    emu, ctl, rec = make_pair(2.0)
    last = 100  # the controller's last cycle: its commands of step 100 still arrive
    drive(emu, ctl, 140, ctl_until=last + 1)
    assert [d.state for d in emu.drivers] == [ValveState.FAULT] * 4
    trips = [t for t, lvl, name, m in rec.events if name.startswith("valve") and "FAULT" in m]
    assert len(trips) == 4
    watchdog = CFG.timeouts.valve_watchdog * 1e9
    received = (last + 1) * PERIOD  # the emulator takes step-k commands in its step k+1
    assert all(watchdog < t - received <= watchdog + PERIOD for t in trips)
    assert np.all(emu.targets == 0.0)


@pytest.mark.slow
def test_over_can_tracks_like_the_offline_simulation() -> None:
    duration = 20.0
    cfg = with_changes(CFG, scenario={"duration": duration})
    rec = MemoryRecorder()
    result = run_embedded(
        cfg, RIG, load_scenario("paper", RIG.n_legs, duration), {"controller": rec}
    )
    offline = simulate_paper(
        RIG,
        duration_s=duration,
        rate_hz=cfg.loop.rate,
        delay_samples=cfg.loop.transport_delay,
        spool_model=RIG.valve.spool_model,
    )
    ctl = result["controller"]
    assert ctl["frames_rejected"] == 0
    windows = ctl["tracking"]["max_abs_error_per_window_m"]
    can_last = windows["10-20"][0]
    off_last = offline.windows[1].max_abs_e_m
    assert can_last == pytest.approx(off_last, rel=0.05)
    # the trajectories themselves agree to well below the tracking error (scenario time)
    states = [r[2] for r in rec.records if r[0] == "/controller/state"]
    tau = np.array([s["tau"] for s in states])
    y_can = np.array([s["y"][0] for s in states])
    y_off = np.interp(tau, offline.t, offline.y)
    assert np.max(np.abs(y_can - y_off)[tau > 10]) < 0.05 * off_last


def test_listen_only_controller_decodes_and_checks_but_never_transmits() -> None:
    cfg = _virtual(CFG, "test-listen-only")
    scenario = load_scenario("paper", RIG.n_legs, 1.0)
    rec = MemoryRecorder()
    emu = EmulatorNode(RIG, CFG, scenario, open_node_buses(cfg, "emulator"), None)
    ctl = ControllerNode(
        RIG,
        CFG,
        scenario,
        open_node_buses(cfg, "controller"),
        design(CFG, RIG),
        rec,
        listen_only=True,
    )
    drive(emu, ctl, 30)
    assert ctl.frames_sent == 0
    assert not [f for f in rec.frames if f[3]]  # nothing transmitted, nothing logged as tx
    assert ctl.frames_received > 30 * 8  # every sensor and status frame was read and checked
    assert ctl.rejected == {}
    assert ctl.parser["sensors"].valid  # every sensor (and ESTOP) valid, and yet:
    # no heartbeat goes out, so the drivers report HEARTBEAT_LOST and the controller waits
    assert ctl.mode is Mode.WAIT_SENSORS
    assert {(d.state.name, d.fault.name) for d in emu.drivers} == {("DISABLED", "HEARTBEAT_LOST")}
    assert emu.counters.frames_received == 0


def test_real_time_in_one_process_serves_both_nodes_and_reports_its_timing() -> None:
    """Real time on the monotonic clock (no timing assertion: that is for benchmarks)."""
    cfg = with_changes(NodeConfig(), scenario={"duration": 0.2})
    result = run_embedded(cfg, RIG, load_scenario("paper", RIG.n_legs, 0.2))
    loop = result["controller"]["loop"]
    assert loop["mode"] == "realtime"
    assert loop["steps"] >= 100  # 0.2 s at 500 Hz, plus start-up and the SAFE cycles
    for key in ("cycle_us", "lateness_us", "controller_cycle_us"):
        assert loop[key]["count"] > 0 and loop[key]["p99_us"] >= loop[key]["p50_us"] > 0
    assert result["controller"]["law_calls"] > 0


def test_real_time_in_one_process_serves_every_deadline_after_a_stall(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A stall of both nodes (8 ms: four periods) is caught up, not skipped.

    The emulated rig shares the loop, so a skipped deadline would also skip its sensor
    frames, and the controller would see a sensor timeout that no real rig produced.
    """
    import time

    stalled: list[int] = []
    cycle = EmulatorNode.cycle

    def slow_cycle(self: EmulatorNode, step: int, t_ns: int) -> None:
        if step == 60 and not stalled:
            stalled.append(step)
            time.sleep(0.008)
        cycle(self, step, t_ns)

    monkeypatch.setattr(EmulatorNode, "cycle", slow_cycle)
    cfg = with_changes(NodeConfig(), scenario={"duration": 0.3})
    result = run_embedded(cfg, RIG, load_scenario("paper", RIG.n_legs, 0.3))
    ctl, loop = result["controller"], result["controller"]["loop"]
    assert stalled == [60]
    assert loop["overruns"] >= 1 and loop["skipped_deadlines"] == 0
    assert (ctl["mode"], ctl["fault"]) == ("SAFE", "NONE")


def test_real_time_in_one_process_pumps_the_logs_after_each_cycle() -> None:
    """A recorder with a ``pump`` (a pumped `LogWriter`) is forwarded by the loop itself."""

    class Pumped(MemoryRecorder):
        pumps = 0

        def pump(self) -> None:
            self.pumps += 1
            assert self.frames  # called after cycles, with their frames queued

    recs = {"controller": Pumped(), "emulator": Pumped()}
    cfg = with_changes(NodeConfig(), scenario={"duration": 0.1})
    result = run_embedded(cfg, RIG, load_scenario("paper", RIG.n_legs, 0.1), recs)
    steps = result["controller"]["loop"]["steps"]
    assert recs["controller"].pumps == recs["emulator"].pumps == steps


def test_lockstep_in_one_process_pumps_the_logs_blocking_every_few_steps() -> None:
    """Lockstep hands the logs over every `LOCKSTEP_PUMP_STEPS` steps, with ``block=True``."""

    class Pumped(MemoryRecorder):
        calls: list[tuple[int, bool]]

        def pump(self, *, block: bool = False) -> None:
            self.calls.append((len(self.frames), block))

    recs = {"controller": Pumped(), "emulator": Pumped()}
    for r in recs.values():
        r.calls = []
    cfg = with_changes(NodeConfig(), loop={"mode": "lockstep"}, scenario={"duration": 0.2})
    result = run_embedded(cfg, RIG, load_scenario("paper", RIG.n_legs, 0.2), recs)
    steps = result["controller"]["loop"]["steps"]
    for r in recs.values():
        assert len(r.calls) == steps // LOCKSTEP_PUMP_STEPS > 0
        assert all(block for _n, block in r.calls)
        seen = [n for n, _b in r.calls]
        assert seen == sorted(seen) and seen[0] > 0  # after cycles, with their frames queued


@pytest.mark.slow
def test_real_time_tracks_like_lockstep_with_the_same_command_delay() -> None:
    """Both timing modes give the plant the same one-sample command delay.

    The real-time loop of `hil.session.serve_both` on a `ManualClock` (no wall time, no
    overruns) against lockstep (`hil.session._alternate`): the tracking error of the paper
    run over its last second (after the start-up transient) agrees. With the delay in
    lockstep only, real time was 4x worse there (the plant had no delay while the controller
    compensates one sample).
    """
    from controller.node import TrackingStats
    from hil.can.membus import MemoryNetwork
    from hil.runtime.clock import ManualClock
    from hil.runtime.ratekeeper import Ratekeeper
    from hil.runtime.stats import TimingStats
    from hil.session import _alternate, memory_buses, serve_both

    duration = 12.0  # past the start-up transient of the paper's reference (~10 s)
    scenario = load_scenario("paper", RIG.n_legs, duration)
    late: dict[str, float] = {}
    for mode in ("lockstep", "realtime"):
        cfg = with_changes(NodeConfig(), loop={"mode": mode}, scenario={"duration": duration})
        net = MemoryNetwork()
        emu = EmulatorNode(RIG, cfg, scenario, memory_buses(net, "emulator"))
        ctl = ControllerNode(
            RIG, cfg, scenario, memory_buses(net, "controller"), design(cfg, RIG, scenario)
        )
        ctl.tracking = TrackingStats(RIG.n_legs, window_s=1.0)
        period = cfg.loop.period_ns
        try:
            if mode == "lockstep":
                _alternate(emu, ctl, period, None)
            else:
                rk = Ratekeeper(period, ManualClock(), catch_up=True)
                serve_both(emu, ctl, period, rk, TimingStats())
        finally:
            close_all([*emu.buses.values(), *ctl.buses.values()])
        assert (ctl.mode, ctl.fault) == (Mode.SAFE, Fault.NONE)
        windows = ctl.tracking.summary()["max_abs_error_per_window_m"]
        late[mode] = max(windows["11-12"])
    assert late["realtime"] == pytest.approx(late["lockstep"], rel=0.1)


def test_ready_logs_waits_for_each_writer_and_returns_the_late_ones() -> None:
    class Log(NullRecorder):
        def __init__(self, ready: bool) -> None:
            self.ready, self.calls = ready, 0
            self.stops: list[threading.Event | None] = []

        def sync(self, timeout_s: float = 30.0, stop: threading.Event | None = None) -> bool:
            self.calls += 1
            self.stops.append(stop)
            return self.ready

    good, late = Log(True), Log(False)
    assert ready_logs([good, NullRecorder()]) == []
    assert ready_logs([good, late], 0.5) == [late]
    assert (good.calls, late.calls) == (2, 1)
    stop = threading.Event()
    stop.set()  # a signal: the logs after the first are not waited for
    assert ready_logs([late, good], 0.5, stop) == [late]
    assert late.stops[-1] is stop and good.calls == 2


def test_a_real_time_embedded_run_waits_for_its_logs_first() -> None:
    order: list[str] = []
    events: list[tuple[str, str]] = []

    class Log(NullRecorder):
        def __init__(self, ready: bool) -> None:
            self.ready = ready

        def sync(self, timeout_s: float = 30.0, stop: threading.Event | None = None) -> bool:
            order.append("sync")
            return self.ready

        def record(self, topic: str, t_ns: int, data: dict[str, Any]) -> None:
            if not order or order[-1] != "record":
                order.append("record")

        def event(self, t_ns: int, level: str, name: str, message: str) -> None:
            events.append((level, message))

    cfg = with_changes(NodeConfig(), scenario={"duration": 0.05})
    run_embedded(cfg, RIG, load_scenario("paper", RIG.n_legs, 0.05), {"controller": Log(False)})
    assert order[0] == "sync" and "record" in order[1:]
    assert events[0] == ("WARNING", LOG_NOT_READY)  # not ready: a warning, and it runs
    order.clear()
    cfg = with_changes(cfg, loop={"mode": "lockstep"})
    run_embedded(cfg, RIG, load_scenario("paper", RIG.n_legs, 0.05), {"controller": Log(True)})
    assert "sync" not in order  # lockstep: deterministic whatever the writers do


def test_a_second_run_keeps_the_first_runs_log(tmp_path: Path) -> None:
    """Every run wrote <node>.mcap afresh: a restarted node or the next commissioning step
    overwrote the log of the run before. It is now kept, renamed with its time."""
    from hil.session import keep_previous

    log = tmp_path / "controller.mcap"
    log.write_bytes(b"first run")
    os.utime(log, (0, 86400.5))  # 1970-01-02 00:00:00 UTC
    kept = keep_previous(log)
    assert kept == tmp_path / "controller.19700102T000000Z.mcap"
    assert kept.read_bytes() == b"first run" and not log.exists()
    log.write_bytes(b"second run")
    os.utime(log, (0, 86400.5))
    assert keep_previous(log) == tmp_path / "controller.19700102T000000Z-2.mcap"
    assert keep_previous(log) is None  # nothing left to keep
    (tmp_path / "link.mcap").symlink_to("/dev/null")
    assert keep_previous(tmp_path / "link.mcap") is None  # links and devices stay


def test_hil_run_twice_into_one_folder_loses_nothing(tmp_path: Path) -> None:
    from hil.cli.main import main

    for _ in range(2):
        assert main(["run", "--duration", "0.1", "--bus", "virtual", "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert len([n for n in names if n.startswith("controller.")]) == 2
    assert len([n for n in names if n.startswith("emulator.")]) == 2
    assert len([n for n in names if n.startswith("summary.")]) == 2


def test_a_nodes_log_has_a_wall_clock_anchor(tmp_path: Path) -> None:
    import time as _time

    from hil.cli.main import main
    from hil.logs.reader import open_log

    before = _time.time_ns()
    assert main(["run", "--duration", "0.05", "--bus", "virtual", "--out", str(tmp_path)]) == 0
    with open_log(tmp_path / "controller.mcap") as log:
        run = log.metadata()["run"]
    assert before <= int(run["opened_unix_ns"]) <= _time.time_ns()
    assert run["opened_utc"].endswith("Z") and run["node"] == "controller"


def _shared_loop_with_delays(
    duration_s: float, delay_ns: Any
) -> tuple[ControllerNode, dict[str, Any]]:
    """The paper pair in the one-process real-time loop (`hil.session.serve_both` on
    `shared_ratekeeper`) on a manual clock; ``delay_ns(cycle)`` is how long cycle ``cycle``
    (from 1) takes beyond nothing: a stall, or a slow cycle. The controller and the loop's
    figures."""
    from hil.can.membus import MemoryNetwork
    from hil.runtime.clock import ManualClock
    from hil.runtime.stats import TimingStats
    from hil.session import memory_buses, serve_both, shared_ratekeeper

    scenario = load_scenario("paper", RIG.n_legs, duration_s)
    cfg = with_changes(NodeConfig(), loop={"mode": "realtime"}, scenario={"duration": duration_s})
    period = cfg.loop.period_ns
    net = MemoryNetwork()
    emu = EmulatorNode(RIG, cfg, scenario, memory_buses(net, "emulator"))
    ctl = ControllerNode(
        RIG, cfg, scenario, memory_buses(net, "controller"), design(cfg, RIG, scenario)
    )
    clock = ManualClock()
    cycles = [0]

    def take_time() -> None:
        cycles[0] += 1
        clock.advance(delay_ns(cycles[0]))

    try:
        figures = serve_both(
            emu, ctl, period, shared_ratekeeper(period, clock), TimingStats(), [take_time]
        )
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    return ctl, figures


def test_the_shared_real_time_loop_rides_out_a_host_stall() -> None:
    """A 60 ms stall of the one-process real-time loop (this VM's worst seen) mid-run: the
    loop catches up on the missed deadlines (both nodes' cycles back to back), the run ends
    SAFE, and the stall counts once. Skipping them (the Ratekeeper's old 10-period limit)
    left the controller with sensor frames 60 ms old: SENSOR_TIMEOUT."""
    for stall_ms, fault in ((60, Fault.NONE), (150, Fault.SENSOR_TIMEOUT)):
        ctl, figures = _shared_loop_with_delays(
            0.5,
            lambda k, ms=stall_ms: ms * 1_000_000 if k == 100 else 0,  # RUNNING by then
        )
        assert ctl.fault is fault, (stall_ms, ctl.fault_detail)
        assert figures["overruns"] == 1, stall_ms
        if fault is Fault.NONE:  # beyond CATCH_UP_S the loop skips, as it must
            assert ctl.mode is Mode.SAFE and figures["skipped_deadlines"] == 0


def test_a_shared_loop_slower_than_its_period_faults_cycle_overrun() -> None:
    """Every cycle of the one-process real-time loop takes 1.05 periods from 0.2 s on: the
    loop cannot keep up, every late deadline counts, and the supervisor's budget ends the run
    in CYCLE_OVERRUN within about its 50 misses (counting a catch-up once, it ran 100 ms
    behind and ended in a SENSOR_TIMEOUT at 2.1 s instead)."""
    period = NodeConfig().loop.period_ns
    ctl, _ = _shared_loop_with_delays(3.0, lambda k: period + period // 20 if k > 100 else 0)
    assert ctl.fault is Fault.CYCLE_OVERRUN, ctl.fault_detail
    t_fault = next(t for t, m, _ in ctl.transitions if m == "FAULT")
    assert 0.2 < t_fault < 0.2 + 60 * period / 1e9, t_fault


@pytest.mark.parametrize(
    ("model", "level"), [("none", "WARNING"), ("full", "INFO"), ("rt", "INFO")]
)
def test_a_real_time_node_logs_the_kernel_preemption(
    monkeypatch: pytest.MonkeyPatch, model: str, level: str
) -> None:
    """What a SCHED_FIFO loop can expect of the kernel is in the log: none/voluntary warn."""
    from hil.runtime.kernel import Preemption
    from hil.session import apply_and_report

    monkeypatch.setattr("hil.session.read_preemption", lambda: Preemption(model, "test"))
    rec = MemoryRecorder()
    apply_and_report(with_changes(NodeConfig(), loop={"mode": "realtime"}), rec)
    assert (0, level, "realtime", f"kernel preemption {model} (test)") in rec.events
    rec = MemoryRecorder()
    apply_and_report(with_changes(NodeConfig(), loop={"mode": "lockstep"}), rec)  # no matter
    assert not any("preemption" in e[3] for e in rec.events)


@pytest.mark.parametrize(("isolated", "level"), [(True, "INFO"), (False, "WARNING")])
def test_a_pinned_real_time_node_moves_its_log_writers_and_reports_its_cpu(
    monkeypatch: pytest.MonkeyPatch, isolated: bool, level: str
) -> None:
    """With cpu_affinity, the log writer processes leave the loop's CPU, and the CPU's
    sharing is a row of the real-time report (a WARNING event when it is shared)."""
    import subprocess
    import sys

    from hil.runtime.isolation import CpuSharing
    from hil.session import apply_and_report

    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        pytest.skip("needs two CPUs to keep a log writer off the loop's")
    seen: list[tuple[int, list[int]]] = []

    def sharing(cpu: int, *, exclude_tids: list[int]) -> CpuSharing:
        seen.append((cpu, list(exclude_tids)))
        return CpuSharing(cpu, () if isolated else ("bash[12]",), ())

    monkeypatch.setattr("hil.session.cpu_sharing", sharing)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])

    class Log(MemoryRecorder):
        writer_pid = child.pid

    mine = os.sched_getaffinity(0)
    cfg = with_changes(
        NodeConfig(),
        loop={"mode": "realtime"},
        realtime={"cpu_affinity": (cpus[1],), "freeze_gc": False},
    )
    rec = MemoryRecorder()
    try:
        rows = apply_and_report(cfg, rec, [Log(), NullRecorder()])
        assert cpus[1] not in os.sched_getaffinity(child.pid)
    finally:
        os.sched_setaffinity(0, mine)
        child.kill()
        child.wait()
    assert [r["setting"] for r in rows] == [
        f"CPU affinity {cpus[1]}",
        f"log writers kept off CPU {cpus[1]}",
        f"CPU {cpus[1]} isolation",
    ]
    assert rows[2]["applied"] is isolated
    assert seen == [(cpus[1], [threading.get_native_id()])]  # the loop's own thread only
    detail = (
        "isolated (only its own per-CPU kernel threads)" if isolated else "shared with 1 thread"
    )
    assert any(
        e[1:3] == (level, "realtime") and e[3].startswith(f"CPU {cpus[1]} isolation: {detail}")
        for e in rec.events
    )


def test_no_isolation_row_when_the_affinity_was_not_applied() -> None:
    """A CPU the process could not be pinned to says nothing of the loop's CPU."""
    from hil.session import apply_and_report

    cfg = with_changes(
        NodeConfig(),
        loop={"mode": "realtime"},
        realtime={"cpu_affinity": (1023,), "freeze_gc": False},
    )
    rows = apply_and_report(cfg, MemoryRecorder())
    assert [(r["setting"], r["applied"]) for r in rows] == [("CPU affinity 1023", False)]
