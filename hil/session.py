"""Building and running the nodes from a `NodeConfig`: buses, log, loop, summary.

Used by ``hil controller``, ``hil emulator`` and ``hil run``. A node process prints
``HIL-READY <name>`` once its buses are open and its log is started, and ``HIL-SUMMARY
<json>`` at the end (see `hil.runtime.supervisor`).
"""

from __future__ import annotations

import gc
import json
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import can

from controller import law
from controller.node import ControllerNode
from hil import __version__
from hil.can.bus import can_filters, open_bus
from hil.can.database import consumed_ids, load_bus, shipped_files
from hil.can.membus import MemoryNetwork
from hil.config import DEFAULT_RIG, RigParams, default_rig_bytes, load_rig
from hil.nodeconfig import ROLES, NodeConfig, with_changes
from hil.runtime.clock import Clock, MonotonicClock
from hil.runtime.isolation import cpu_sharing
from hil.runtime.kernel import read_preemption
from hil.runtime.loop import LoopStats, close_all, drain, run_lockstep, run_realtime, wait_for
from hil.runtime.ratekeeper import Ratekeeper
from hil.runtime.realtime import RealtimeReport, RealtimeSettings, apply_realtime
from hil.runtime.recorder import NullRecorder, Recorder
from hil.runtime.stats import TimingStats
from hil.scenario import BUILTIN, Scenario, load_scenario
from plant_emulator.faults import FaultPlan
from plant_emulator.node import EmulatorNode

#: Lockstep steps between two hand-overs of the logs to their writer processes (`_alternate`;
#: `benchmarks/bench_pump.py`: every 5, 10 or 25 steps equally fast, every step as slow as
#: forwarding threads; docs/performance.md).
LOCKSTEP_PUMP_STEPS = 10


def rx_ids(node_kind: str) -> dict[str, set[int]]:
    """Frame IDs each bus of a node consumes (its receive filters)."""
    return {role: set(consumed_ids(load_bus(role), node_kind)) for role in ROLES}


def open_node_buses(cfg: NodeConfig, node_kind: str) -> dict[str, can.BusABC]:
    """Open the valves and sensors buses of a node with its receive filters."""
    ids = rx_ids(node_kind)
    buses: dict[str, can.BusABC] = {}
    try:
        for role in ROLES:
            buses[role] = open_bus(getattr(cfg.buses, role), ids[role])
    except Exception:
        close_all(buses.values())
        raise
    return buses


def load_inputs(
    cfg: NodeConfig, duration_s: float | None = None
) -> tuple[NodeConfig, RigParams, Scenario]:
    """The rig parameters and the scenario a config names, and the config with the run length
    it resolves to (``scenario.duration``: the scenario's own when the config has none), so
    that a node's log records the length it ran for."""
    rig = load_rig(cfg.rig or None)
    scenario = load_scenario(
        cfg.scenario.name,
        rig.n_legs,
        duration_s if duration_s is not None else cfg.scenario.duration,
    )
    return with_changes(cfg, scenario={"duration": scenario.duration_s}), rig, scenario


def design(
    cfg: NodeConfig, rig: RigParams, scenario: Scenario | None = None
) -> law.ControllerParams:
    """The control law for the config's loop rate and delay.

    The internal model runs at the scenario's frequencies (`Scenario.design_frequencies_rad_s`;
    the paper's pi/4 rad/s when it names none or no scenario is given). A task-space scenario
    runs the coupled law of `controller.redundancy`, which takes the ``"naive"`` gains (the
    paper's continuous design sampled) whatever ``cfg.design`` says: it realises the jerks at
    the measured state and predicts the stiffness term itself (docs/model.md).
    """
    ws = () if scenario is None else scenario.design_frequencies_rad_s()
    if scenario is not None and scenario.task is not None:
        return law.controller_params(
            rig,
            cfg.loop.rate,
            delay_samples=cfg.delay_compensation,
            method="naive",
            omega_rad_s=ws[0] if len(ws) == 1 else (ws or law.PAPER_OMEGA_RAD_S),
        )
    if not ws:
        return law.controller_params(
            rig, cfg.loop.rate, delay_samples=cfg.delay_compensation, method=cfg.design
        )
    return law.controller_params(
        rig,
        cfg.loop.rate,
        delay_samples=cfg.delay_compensation,
        method=cfg.design,
        omega_rad_s=ws[0] if len(ws) == 1 else ws,
    )


def realtime_settings(cfg: NodeConfig) -> RealtimeSettings:
    """The config's real-time section as `RealtimeSettings`."""
    r = cfg.realtime
    return RealtimeSettings(
        fifo_priority=r.fifo_priority or None,
        cpu_affinity=r.cpu_affinity or None,
        lock_memory=r.lock_memory,
        freeze_gc=r.freeze_gc,
    )


def keep_previous(path: Path) -> Path | None:
    """Move a previous run's file at ``path`` aside, so a new run never overwrites it.

    ``controller.mcap`` becomes ``controller.<its UTC modification time>.mcap`` (``-2``,
    ``-3`` ... if that exists too): a restarted node or a second commissioning step keeps
    the log of the run before. Only a regular file is moved (not a link, a device or a
    folder). Returns the new name, or None when there was nothing to keep.
    """
    if path.is_symlink() or not path.is_file():
        return None
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(path.stat().st_mtime))
    target = path.with_name(f"{path.stem}.{stamp}{path.suffix}")
    n = 2
    while target.exists():
        target = path.with_name(f"{path.stem}.{stamp}-{n}{path.suffix}")
        n += 1
    path.rename(target)
    return target


def open_log(
    cfg: NodeConfig,
    node_name: str,
    out: Path | None,
    rig_path: str | None,
    meta: Mapping[str, str],
    *,
    pumped: bool = False,
) -> Recorder:
    """Start the node's MCAP log (or a `NullRecorder` when logging is off).

    ``pumped``: the loop forwards the log to its writer process itself (`LogWriter.pump`, as
    `serve_both` does), instead of a thread.
    """
    if not cfg.log.enabled:
        return NullRecorder()
    from hil.logs.writer import LogWriter

    folder = out if out is not None else Path(cfg.log.dir)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{node_name}.mcap"
    keep_previous(path)  # the last run's log is kept, renamed with its time
    writer = LogWriter(path, process=True, pumped=pumped)  # serialised off the loop's GIL
    opened_ns = time.time_ns()  # a wall-clock anchor (the records' t_ns start at the loop's 0)
    writer.add_metadata(
        "run",
        {
            "node": node_name,
            "version": __version__,
            "command": " ".join(sys.argv),
            "opened_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(opened_ns / 1e9)),
            "opened_unix_ns": str(opened_ns),
            "kernel": f"{os.uname().release} {os.uname().version}",
            "kernel_preemption": read_preemption().describe(),
            **meta,
        },
    )
    writer.add_metadata("config", {"node_config": json.dumps(asdict(cfg))})
    for role in ROLES:
        for dbc_path in shipped_files(role):
            writer.add_dbc(dbc_path, role, decode=True)
    writer.add_attachment(DEFAULT_RIG, default_rig_bytes(), "application/toml")
    if rig_path:
        writer.add_attachment(f"override-{Path(rig_path).name}", Path(rig_path), "application/toml")
    scenario = Path(cfg.scenario.name)
    if cfg.scenario.name not in BUILTIN:  # a scenario file, whatever its suffix
        writer.add_attachment(f"scenario-{scenario.name}", scenario, "application/toml")
    return writer


def ready_logs(
    logs: Iterable[Recorder],
    timeout_s: float | None = None,
    stop: threading.Event | None = None,
) -> list[Recorder]:
    """Before a real-time loop: wait for each log's writer process (`LogWriter.sync`).

    Their start (a fresh interpreter, imports, the DBC decoders) takes about a second of CPU;
    beside the loop's first cycles on a 2-core host it made 57-344 missed deadlines in the
    first seconds of a run (docs/performance.md). Each log gets up to ``timeout_s`` (default
    `hil.logs.writer.SYNC_TIMEOUT_S`); ``stop`` (a signal's event) ends the wait. Returns
    the logs that were not ready: the caller warns and starts anyway.
    """
    late = []
    for log in logs:
        sync = getattr(log, "sync", None)
        if not callable(sync):
            continue
        ok = sync(stop=stop) if timeout_s is None else sync(timeout_s, stop)
        if not ok:
            late.append(log)
        if stop is not None and stop.is_set():
            break
    return late


LOG_NOT_READY = "log writer process not ready: starting anyway"
"""The warning event of a log `ready_logs` found not ready."""


def run_node(
    node: ControllerNode | EmulatorNode,
    cfg: NodeConfig,
    stop: threading.Event,
    idle: Sequence[Callable[[], None]] = (),
) -> dict[str, Any]:
    """Run one node's loop in the config's timing mode; returns loop figures.

    ``idle``: called after each real-time cycle (a pumped log's `LogWriter.pump`).
    """
    period = cfg.loop.period_ns
    if cfg.loop.mode == "lockstep":
        stats = run_lockstep(
            node,
            period,
            timeout_s=cfg.loop.lockstep_timeout,
            start_timeout_s=cfg.loop.lockstep_start_timeout,
            stop=stop,
        )
        return {"mode": "lockstep", "steps": stats.steps, "peer_timeouts": stats.peer_timeouts}
    rk = run_realtime(node, period, stop=stop, idle=idle)
    return {"mode": "realtime", **loop_figures(rk)}


def loop_figures(rk: Ratekeeper) -> dict[str, Any]:
    """Cycle-time and lateness statistics of a real-time loop."""
    return {
        "steps": rk.frame,
        "overruns": rk.overruns,
        "skipped_deadlines": rk.skipped,
        "cycle_us": rk.cycle.summary().as_dict(),
        "lateness_us": rk.lateness.summary().as_dict(),
    }


def run_embedded(
    cfg: NodeConfig,
    rig: RigParams,
    scenario: Scenario,
    recorders: Mapping[str, Recorder] | None = None,
    faults: FaultPlan | None = None,
    progress: Callable[[float], None] | None = None,
    stop: threading.Event | None = None,
) -> dict[str, Any]:
    """Both nodes in this process on in-process buses (`hil.can.membus`).

    Lockstep alternates emulator and controller cycles in one thread (deterministic, as fast
    as the CPU allows); real time serves both nodes from one loop on the monotonic clock's
    absolute deadlines (`_shared_realtime`).
    ``recorders`` maps ``"controller"`` / ``"emulator"`` to each node's log, so an embedded run
    leaves the same two logs as a two-process one. ``stop`` (a signal's event) ends the loop
    between two steps; on every way out the controller leaves the valves safe
    (`ControllerNode.safe_stop`).
    """
    params = design(cfg, rig, scenario)
    net = MemoryNetwork()
    emu_buses = memory_buses(net, "emulator")
    ctl_buses = memory_buses(net, "controller")
    recs = recorders or {}
    try:  # a node that refuses its configuration leaves no bus open behind its one line
        emu = EmulatorNode(rig, cfg, scenario, emu_buses, recs.get("emulator"), faults)
        ctl = ControllerNode(rig, cfg, scenario, ctl_buses, params, recs.get("controller"))
    except BaseException:
        close_all([*emu_buses.values(), *ctl_buses.values()])
        raise
    # what is alive now (databases, designs, nodes) lives for the run: freeze it, so that the
    # collector's full passes in the loop do not walk it again and again (docs/performance.md)
    gc.collect()
    gc.freeze()
    pumps = [p for r in recs.values() if callable(p := getattr(r, "pump", None))]
    try:
        if cfg.loop.mode == "realtime":
            for log in ready_logs(recs.values()):
                log.event(0, "WARNING", "log", LOG_NOT_READY)
        if cfg.loop.mode == "lockstep":
            loop = _alternate(emu, ctl, cfg.loop.period_ns, progress, pumps, stop)
        else:
            loop = _shared_realtime(emu, ctl, cfg.loop.period_ns, pumps, stop)
    finally:
        gc.unfreeze()
        stop_safely(ctl)
        close_all([*emu_buses.values(), *ctl_buses.values()])
    return {"controller": {**ctl.summary(), "loop": loop}, "emulator": emu.summary()}


def _shared_realtime(
    emu: EmulatorNode,
    ctl: ControllerNode,
    period_ns: int,
    idle: Sequence[Callable[[], None]] = (),
    stop: threading.Event | None = None,
) -> dict[str, Any]:
    """Both nodes in real time in one thread: each deadline, the emulator's cycle, then the
    controller's read -> update -> write.

    Two loops in two threads of one process would share the GIL and wait on each other's time
    slices (measured: overruns and ms of lateness on this 2-core machine); one loop serving
    both keeps the period. The Ratekeeper's cycle time covers both nodes; the controller's own
    share is timed separately (``controller_cycle_us``). Separate processes (``hil run --bus
    vcan0``) each keep their own loop.

    Missed deadlines are caught up, not skipped (`shared_ratekeeper`): the emulated rig shares
    this loop, so a stall of the process also stalls its sensors, and skipping would leave out
    their frames for the stalled periods; the controller would then see a sensor timeout no
    rig produced (its debounce needs 3 frames, where two processes find the queued ones).
    Overruns are still counted (one per stall) and budgeted by the safety supervisor.
    """
    rk = shared_ratekeeper(period_ns, MonotonicClock())
    ctl_cycle = TimingStats()
    gc_was_enabled = gc.isenabled()
    gc.disable()  # no collector pass in the loop (the heap is frozen by the caller)
    try:
        return serve_both(emu, ctl, period_ns, rk, ctl_cycle, idle, stop)
    finally:
        if gc_was_enabled:
            gc.enable()


CATCH_UP_S = 0.1
"""Longest stall the shared real-time loop catches up on (s); this 2-core VM stalls a process
for 5-60 ms now and then (docs/performance.md). Beyond it the loop skips to the next deadline
and the controller sees the gap in its sensors' frames."""


def shared_ratekeeper(period_ns: int, clock: Clock) -> Ratekeeper:
    """The Ratekeeper of `_shared_realtime`: catches up on stalls up to `CATCH_UP_S` (at
    least 10 periods)."""
    max_behind = max(10, math.ceil(CATCH_UP_S * 1e9 / period_ns))
    return Ratekeeper(period_ns, clock, catch_up=True, max_behind=max_behind)


def serve_both(
    emu: EmulatorNode,
    ctl: ControllerNode,
    period_ns: int,
    rk: Ratekeeper,
    ctl_cycle: TimingStats,
    idle: Sequence[Callable[[], None]] = (),
    stop: threading.Event | None = None,
) -> dict[str, Any]:
    """The loop of `_shared_realtime` on ``rk`` until the controller is finished (or
    ``stop`` is set).

    Each deadline: the emulator drains its buses and cycles, then the controller (its cycle,
    frames in included, timed into ``ctl_cycle``), then the ``idle`` calls (the logs'
    `LogWriter.pump`: both nodes' outputs are out, the rest of the period is slack). Returns
    the loop's figures.
    """
    t0 = rk.start()
    stopped = stop.is_set if stop is not None else bool
    while not ctl.finished() and not stopped():
        deadline = rk.wait()
        t_ns = deadline - t0
        step = round(t_ns / period_ns)
        drain(emu, t_ns)
        emu.cycle(step, t_ns)
        start = time.perf_counter_ns()
        ctl.note_overruns(rk.overruns)
        drain(ctl, t_ns)
        ctl.cycle(step, t_ns)
        ctl_cycle.record(time.perf_counter_ns() - start)
        for call in idle:
            call()
    return {
        "mode": "realtime",
        **loop_figures(rk),
        "controller_cycle_us": ctl_cycle.summary().as_dict(),
    }


def memory_buses(net: MemoryNetwork, node_kind: str) -> dict[str, can.BusABC]:
    """A node's two buses on an in-process `MemoryNetwork`, with its receive filters."""
    ids = rx_ids(node_kind)
    return {role: net.bus(role, can_filters(ids[role])) for role in ROLES}


def _virtual(cfg: NodeConfig, tag: str) -> NodeConfig:
    from dataclasses import replace

    from hil.can.bus import BusConfig

    buses = replace(
        cfg.buses,
        valves=BusConfig("virtual", f"{tag}-valves"),
        sensors=BusConfig("virtual", f"{tag}-sensors"),
    )
    return replace(cfg, buses=buses)


def _alternate(
    emu: EmulatorNode,
    ctl: ControllerNode,
    period_ns: int,
    progress: Callable[[float], None] | None,
    pumps: Sequence[Callable[..., None]] = (),
    stop: threading.Event | None = None,
) -> dict[str, Any]:
    """Lockstep in one thread: each step the emulator's cycle, then the controller's.

    Every `LOCKSTEP_PUMP_STEPS` steps the logs' ``pump(block=True)`` hands what both nodes
    queued to the writer processes: lossless (a writer that falls behind slows the run), and
    without a forwarding thread taking the GIL between the cycles (`benchmarks/bench_pump.py`:
    12-18 % of the wall time of a logged run, docs/performance.md).
    """
    stats = LoopStats()
    step = 0
    stopped = stop.is_set if stop is not None else bool
    while not ctl.finished() and not stopped():
        t_ns = step * period_ns
        for node in (emu, ctl):
            exp = node.expected(step)
            # one thread: every frame the peer sent is already queued, so never wait
            if exp and not wait_for(node, exp, t_ns, 0.0):
                stats.peer_timeouts += 1
            node.cycle(step, t_ns)
        step += 1
        if step % LOCKSTEP_PUMP_STEPS == 0:
            for pump in pumps:
                pump(block=True)
        if progress is not None and step % 5000 == 0:
            progress(t_ns / 1e9)
    return {"mode": "lockstep", "steps": step, "peer_timeouts": stats.peer_timeouts}


def close_logs(logs: Iterable[object]) -> BaseException | None:
    """Close every log (its ``close``, if it has one), whatever one of them raises.

    Returns the first error (a full disk, a dead writer process) for the caller to raise once
    the run's summary is out, so a failure of one log neither leaves the others unclosed nor
    hides the figures of the run; None when all closed cleanly.
    """
    first: BaseException | None = None
    for log in logs:
        close = getattr(log, "close", None)
        if not callable(close):
            continue
        try:
            close()
        except Exception as err:  # a LogFileError or an OSError, usually
            first = first or err
    return first


def stop_safely(node: object) -> None:
    """`ControllerNode.safe_stop` on any way out of the loop; a failure is one line on stderr
    (the valve drivers' watchdog then nulls the spools), never an exception that would keep
    the log from being closed."""
    stop = getattr(node, "safe_stop", None)
    if not callable(stop):
        return
    try:
        stop()
    except Exception as err:  # shutting down: say it, go on closing the log
        print(f"error: could not send the safe-state frames: {err}", file=sys.stderr)


def print_ready(name: str) -> None:
    """The readiness line the supervisor waits for."""
    print(f"HIL-READY {name}", flush=True)


def print_summary(summary: Mapping[str, Any]) -> None:
    """The node's last line."""
    print(f"HIL-SUMMARY {json.dumps(summary)}", flush=True)


def apply_and_report(
    cfg: NodeConfig, rec: Recorder, logs: Iterable[Recorder] = ()
) -> list[dict[str, Any]]:
    """Apply the real-time settings, log each outcome, return them for the summary.

    ``logs``: the process's logs; their writer processes are kept off ``cpu_affinity``'s CPUs.
    In real time, once pinned, each of those CPUs' sharing (`hil.runtime.isolation`: every
    other thread, this process's and the log writers' included, if they may run there) is
    one more row, "applied" when the CPU is isolated, and logged as a warning when it is not.
    """
    helpers = [p for log in logs if (p := getattr(log, "writer_pid", None)) is not None]
    reports = apply_realtime(realtime_settings(cfg), helpers)
    pinned = any(r.applied and r.setting.startswith("CPU affinity") for r in reports)
    if cfg.loop.mode == "realtime" and pinned:
        for cpu in cfg.realtime.cpu_affinity:  # the loop's thread aside: it is this one
            sharing = cpu_sharing(cpu, exclude_tids=[threading.get_native_id()])
            detail = sharing.describe().partition(": ")[2]
            reports.append(RealtimeReport(f"CPU {cpu} isolation", sharing.isolated, detail))
    for r in reports:
        level = "INFO" if r.applied else "WARNING"
        rec.event(0, level, "realtime", f"{r.setting}: {r.detail}")
    if cfg.loop.mode == "realtime":
        p = read_preemption()  # what a SCHED_FIFO loop can expect of this kernel
        level = "INFO" if p.prompt else "WARNING"
        rec.event(0, level, "realtime", f"kernel preemption {p.describe()}")
    return [asdict(r) for r in reports]
