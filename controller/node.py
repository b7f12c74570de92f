"""The controller node: read -> update -> write each cycle, over CAN only.

- read: every received frame goes through the parser of its bus (E2E CRC, alive counter,
  DLC, range; timeouts from the cycle times): only frames that pass are ever decoded, so the
  control law cannot see a frame that failed its checks;
- update: the operating state machine of `controller.states` on the parsers' validity, then,
  in RUNNING only, the control law of `controller.law` for all legs;
- write: ``VALVE_CMD_i`` for every leg every cycle (spool 0 and disabled in every state but
  READY/RUNNING) and ``CTRL_HEARTBEAT`` at its cycle time.

Reference and load model come from the `Scenario` at the scenario time ``tau``: seconds since
the controller entered RUNNING (the trajectory starts when the valves are live, not when the
process started). The heartbeat goes out at its period and at once on every state change, so
the emulator learns the same time zero from the first ``State = RUNNING`` heartbeat.

The cycle runs on Python floats: the measurements, commands and the law's state are lists
(`law.step_rows`, `Sinusoid.value_at`, `safety.check` on sequences), since at four legs
numpy's per-call overhead, not arithmetic, is what a cycle costs. The attributes ``u``, ``y``,
``ydot``, ``p1``, ``p2``, ``u_sent`` and ``state`` give them as arrays (copies).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from math import isfinite
from typing import Any, Final

import can
import numpy as np

from controller import law, safety
from controller.states import Fault, Inputs, Mode, outputs_enabled, transition
from hil.can.database import consumed_ids, load_bus
from hil.can.packer import Packer
from hil.can.parser import FrameResult, Parser
from hil.config import RigParams
from hil.errors import ConfigError, HilError
from hil.kinematics import Geometry, internal_direction
from hil.logs.schemas import CONTROLLER_LOOP_TOPIC
from hil.nodeconfig import NodeConfig, check_overrun_limits, check_timeouts
from hil.runtime.overruns import OverrunWindow
from hil.runtime.recorder import NullRecorder, Recorder
from hil.scenario import STARTUP_ALLOWANCE_S, Scenario
from hil.taskspace import task_controller

STATE_TOPIC = "/controller/state"
SAFE_CYCLES_BEFORE_EXIT = 5
DISABLED = 1  # ValveState.DISABLED in VALVE_STATUS_i
ENABLED = 2  # ValveState.ENABLED in VALVE_STATUS_i
VALVE_FAULT_STATE = 3
VALVE_SAFE_STATE = 4  # the driver's own stop (E-stop, heartbeat lost): left on a disable ack
_VALVE_STOPPED = (VALVE_FAULT_STATE, VALVE_SAFE_STATE)
#: The faults a lost ESTOP frame replaces as the cause (the valve side's: a consequence).
_ESTOP_OVERRIDES = frozenset((Fault.NONE, Fault.VALVE_FAULT, Fault.VALVE_TIMEOUT))
#: Where a lost ESTOP frame is a cause: READY and RUNNING (it latches FAULT ESTOP) and FAULT
#: (it refuses a reset, naming the bus); before that it only holds the start-up.
_ESTOP_LOST_COUNTS = frozenset((Mode.READY, Mode.RUNNING, Mode.FAULT))
_OUTPUTS_ON = frozenset((Mode.READY, Mode.RUNNING))  # `outputs_enabled`
_START_WAIT = "the operator's start (a CTRL_RESET press)"
#: A start or a reset waits for the legs' internal force under this share of
#: ``limits.internal_force_max``, so that READY does not fault again at once.
RESTART_FORCE_SCALE: Final = 0.8
#: In READY a leg farther than this many ``limits.start_tolerance`` from its start is a
#: fault (a leg held near the edge of the tolerance is not).
READY_MOVE_SCALE: Final = 2.0
_OK = FrameResult.OK  # an enum member's attribute lookup costs more than a global's
#: What a python-can bus raises when it cannot send or receive.
BUS_ERRORS = (can.CanError, OSError)


@dataclass
class TrackingStats:
    """Running max and RMS of the tracking error per leg, whole run and per 10 s window.

    On Python floats (one list entry per leg); the error is finite (the node checks its
    measurements before the law runs).
    """

    n_legs: int
    window_s: float = 10.0
    max_abs: list[float] = field(init=False)
    sum_sq: list[float] = field(init=False)
    count: int = 0
    windows: dict[int, list[float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.max_abs = [0.0] * self.n_legs
        self.sum_sq = [0.0] * self.n_legs

    def add(self, t_s: float, e: list[float]) -> None:
        """Add one sample of the error (m) per leg."""
        max_abs, sum_sq = self.max_abs, self.sum_sq
        w = int(t_s // self.window_s)
        cur = self.windows.get(w)
        if cur is None:
            self.windows[w] = cur = [abs(x) for x in e]
        for i, ei in enumerate(e):
            ai = abs(ei)
            if ai > max_abs[i]:
                max_abs[i] = ai
            sum_sq[i] += ei * ei
            if ai > cur[i]:
                cur[i] = ai
        self.count += 1

    def summary(self) -> dict[str, Any]:
        """JSON-able figures (m)."""
        c = self.count
        rms = [math.sqrt(s / c) for s in self.sum_sq] if c else list(self.sum_sq)
        return {
            "max_abs_error_m": list(self.max_abs),
            "rms_error_m": rms,
            "window_s": self.window_s,
            "max_abs_error_per_window_m": {
                f"{w * self.window_s:g}-{(w + 1) * self.window_s:g}": v
                for w, v in sorted(self.windows.items())
            },
        }


def _reason(parser: Parser, name: str) -> str:
    """Why message ``name`` is invalid: its last failed check, or NO_DATA before any frame."""
    failure = parser.state(name).last_failure
    return failure.name if failure is not None else "NO_DATA"


def _signal(parser: Parser, name: str, signal: str) -> float | None:
    """A signal of a valid message, or None while the message is invalid."""
    values = parser.values(name)
    return None if values is None else values[signal]


class ControllerNode:
    """The controller as a `hil.runtime.loop.Node`.

    Parameters
    ----------
    rig : RigParams
    cfg : NodeConfig
    scenario : Scenario
    buses : mapping
        ``{"valves": bus, "sensors": bus}``.
    params : law.ControllerParams
        Designed for ``cfg.loop.rate`` (see `law.controller_params`).
    recorder : Recorder, optional
    listen_only : bool
        Decode, check and log everything, transmit nothing.
    """

    def __init__(
        self,
        rig: RigParams,
        cfg: NodeConfig,
        scenario: Scenario,
        buses: Mapping[str, can.BusABC],
        params: law.ControllerParams,
        recorder: Recorder | None = None,
        listen_only: bool = False,
    ) -> None:
        self.rig, self.cfg, self.scenario, self.buses, self.params = (
            rig,
            cfg,
            scenario,
            buses,
            params,
        )
        self.rec: Recorder = recorder or NullRecorder()
        self.listen_only = listen_only
        self.n = rig.n_legs
        self.period_ns = cfg.loop.period_ns
        self.db = {"valves": load_bus("valves"), "sensors": load_bus("sensors")}
        self._rx_ids = {bus: consumed_ids(db, "controller") for bus, db in self.db.items()}
        self.packer = Packer(self.db["valves"], fd=cfg.buses.valves.fd)
        self.pos = [f"POS_{i + 1}" for i in range(self.n)]
        self.pres = [f"PRES_{i + 1}" for i in range(self.n)]
        self.status = [f"VALVE_STATUS_{i + 1}" for i in range(self.n)]
        self.cmd_names = [f"VALVE_CMD_{i + 1}" for i in range(self.n)]
        period_s = self.period_ns / 1e9
        sensor_timeouts = dict.fromkeys((*self.pos, *self.pres), cfg.timeouts.sensor_timeout)
        self.parser = {
            "sensors": Parser(
                self.db["sensors"],
                [*self.pos, *self.pres, "ESTOP"],
                timeouts_s=sensor_timeouts,
                loop_period_s=period_s,
                accept_fd=cfg.buses.sensors.fd,
            ),
            "valves": Parser(
                self.db["valves"],
                [*self.status, "ESTOP", "CTRL_RESET"],
                timeouts_s=dict.fromkeys(self.status, cfg.timeouts.sensor_timeout),
                loop_period_s=period_s,
                accept_fd=cfg.buses.valves.fd,
            ),
        }
        self.names_by_id = {
            bus: {m.frame_id: m.name for m in db.messages} for bus, db in self.db.items()
        }
        self._reset_ids = {
            bus: frozenset(m.frame_id for m in db.messages if m.name == "CTRL_RESET")
            for bus, db in self.db.items()
        }
        #: A reset is a new press: a valid ResetRequest 0, then a valid 1 (the DBC: "the
        #: rising edge 0 -> 1"), never a held 1 - a stuck button or a panel repeating its last
        #: value must not clear the fault latched after it, an E-stop's release included. Only
        #: valid values move it: a frame that fails its checks, the debounce after it or a
        #: silence (a panel's reboot) leave it as it was, and it starts held (no 0 seen yet).
        self._reset_held = dict.fromkeys(self.db, True)
        self._zero_seen: set[str] = set()  # buses whose CTRL_RESET said 0 (valid) once
        self._held_noted: set[str] = set()  # buses warned of a 1 with no 0 before
        sp = self.parser["sensors"]
        # the parser's receive state of each sensor message (the same objects all run long)
        self._sensor_states = [(n, sp.state(n)) for n in (*self.pos, *self.pres)]
        self._leg_messages = list(zip(self.pos, self.pres, strict=True))
        #: The DBC's names of each sensor's ``Status`` codes (0 is OK).
        self._status_names = {
            name: {
                int(k): str(v)
                for k, v in (
                    (
                        self.db["sensors"].get_message_by_name(name).get_signal_by_name("Status")
                    ).choices
                    or {}
                ).items()
            }
            for pair in self._leg_messages
            for name in pair
        }
        status_1 = self.db["valves"].get_message_by_name(self.status[0])
        #: The DBC's names of ``VALVE_STATUS_i``'s ``State`` and ``FaultCode`` codes.
        self._valve_names = tuple(
            {int(k): str(v) for k, v in (status_1.get_signal_by_name(sig).choices or {}).items()}
            for sig in ("State", "FaultCode")
        )
        self._expected = {
            bus: self._schedule(bus, names)
            for bus, names in (
                ("sensors", [*self.pos, *self.pres, "ESTOP"]),
                ("valves", [*self.status, "ESTOP"]),
            )
        }
        self._expected_every = math.lcm(*(e for sched in self._expected.values() for _, e in sched))
        self._expected_cache: dict[int, Mapping[str, frozenset[int]]] = {}
        hb = self.db["valves"].get_message_by_name("CTRL_HEARTBEAT")
        self.hb_every = max(1, round((hb.cycle_time or 10) * 1e6 / self.period_ns))
        self.mode = Mode.INIT
        self.fault = Fault.NONE
        self.fault_detail = ""
        self._detail_now = ""
        # the cycle's numbers as lists of floats, one per leg; a new list whenever they change
        # (never modified in place: a queued log record may hold one)
        self._rows = law.initial_rows(self.n, params)  # the law's state (`law.step_rows`)
        self._law_k = 0  # ticks of the law since RUNNING began
        self._u = [0.0] * self.n  # spool commands, m
        self._u_sent = [0.0] * self.n  # % of x_v,max sent last cycle (rate limit)
        self._last_y = [float("nan")] * self.n  # frozen-sensor check (`_frozen_sensor`)
        self._last_v = [float("nan")] * self.n
        self._frozen_cycles = [0] * self.n
        self._y = [0.0] * self.n  # measurements of the last valid sensor frames
        self._ydot = [0.0] * self.n
        self._p1 = [0.0] * self.n
        self._p2 = [0.0] * self.n
        self._legs = tuple(scenario.legs[: self.n])
        # per leg: y_r(tau), F_hat(tau), dF_hat/dtau(tau) (the scenario's sinusoids, bound once)
        self._ref_at = tuple(leg.reference.value_at for leg in self._legs)
        self._load_at = tuple(leg.load_model.value_at for leg in self._legs)
        self._load_rate_at = tuple(leg.load_model.rate_at for leg in self._legs)
        # the Inputs of a cycle (immutable), one per combination seen: built once each
        self._inputs_seen: dict[tuple[bool, bool, Fault, bool, bool, bool, bool], Inputs] = {}
        self._duration_ns = round(scenario.duration_s * 1e9)
        self._allowance_ns = round(STARTUP_ALLOWANCE_S * 1e9)
        self._enable_timeout_ns = round(cfg.timeouts.enable_timeout * 1e9)
        self._t_ready_ns = 0  # when READY began (the valves were asked to enable)
        self._t_disabled_ns = 0  # when the outputs were last disabled (from the start: 0)
        #: What WAIT_SENSORS last waited for (a sensor's reason, a valve's state), "" if none.
        self.waiting_for = ""
        #: ``loop.start = "operator"``: READY only on the operator's press (`_operator_gate`).
        self._operator_start = cfg.loop.start == "operator"
        self._start_granted = self._start_noted = False
        self._runaway_noted = False  # a driver ENABLED against the disable commands, logged
        self._any_enabled = False  # a valid VALVE_STATUS_i says ENABLED (this cycle)
        #: The first driver found ignoring the disable commands (`Inputs.runaway`), or "".
        self.runaway_detail = ""
        self._startup_deadline_ns = self._duration_ns + self._allowance_ns
        self._ell = int(params.gains.A_d.shape[0])  # width of z_c in a state row
        self.reset_requested = False
        self.safe_cycles = 0
        self.t_run_ns: int | None = None  # when RUNNING began: the scenario's time zero
        self.runs = 0  # times RUNNING was entered (a reset starts the scenario over)
        self.tracking = TrackingStats(self.n)
        # a task-space scenario: the coupled law (controller.redundancy), orientation tracking
        self.targets, self.orientation = task_controller(rig, scenario, params, self.period_ns)
        #: Where the scenario starts each leg (y_ref at tau = 0) [m]: RUNNING waits until every
        #: leg is within ``limits.start_tolerance`` of it (`_start_offset`).
        self._y_start = (
            [float(y) for y in self.targets.targets.strokes(0.0)]
            if self.targets is not None
            else [float(f(0.0)) for f in self._ref_at]
        )
        self._start_held = False  # "start held" said in this stay in WAIT_SENSORS
        #: The platform's internal direction at level (`hil.kinematics.internal_direction`)
        #: and the cylinders' areas: ``n . (A6 p1 - A7 p2)``, the legs' force-fighting
        #: (`_internal_force_over`, ``limits.internal_force_max``).
        self._n_level = (  # the platform has four legs; another rig has no such direction
            [float(v) for v in internal_direction(Geometry.from_params(rig.geometry), [0, 0, 0])]
            if self.n == 4
            else None
        )
        self._areas = (rig.cylinder.A6, rig.cylinder.A7)
        #: The largest |n . F| seen in READY and RUNNING, N (the summary's).
        self.internal_force_max_n = 0.0
        preload = 0.0 if scenario.task is None else scenario.task.preload_n
        limit = cfg.limits.internal_force_max
        if limit and abs(preload) >= limit:
            raise ConfigError(
                f"limits.internal_force_max: {limit / 1e3:g} kN is below the scenario's preload "
                f"({preload / 1e3:g} kN): the run would end in FORCE_LIMIT"
            )
        self.frames_sent = 0
        self.frames_received = 0
        self.rejected: dict[str, int] = {}
        self.law_calls = 0
        self.transitions: list[tuple[float, str, str]] = []
        self.overruns = 0  # the loop's total, on the heartbeat
        check_overrun_limits(cfg.limits, cfg.loop.rate)  # also for configs built in code
        check_timeouts(cfg.timeouts, cfg.loop.rate)
        self._overrun_window = OverrunWindow(round(cfg.limits.overrun_window * 1e9))
        #: Missed deadlines the safety supervisor counts (within ``limits.overrun_window``).
        self.overruns_counted = 0
        #: The most `overruns_counted` has been (what came closest to the budget).
        self.overruns_counted_max = 0
        self._overruns_logged = 0
        self._announce = False  # a transition outside `cycle` (a bus error) to announce
        self._bus_error_noted = False  # a bus error was said while this FAULT is latched
        self._last_step: int | None = None  # the last cycle's step and time (`safe_stop`)
        self._last_t_ns = 0

    # -- the cycle's numbers as arrays (copies), for tests and tools ------------------------
    @property
    def u(self) -> np.ndarray:
        """Spool commands of the last cycle, m, shape (N,)."""
        return np.array(self._u)

    @property
    def u_sent(self) -> np.ndarray:
        """Setpoints sent last cycle (what the rate limit starts from), % of x_v,max."""
        return np.array(self._u_sent)

    @property
    def y(self) -> np.ndarray:
        """Measured strokes of the last valid sensor frames, m, shape (N,)."""
        return np.array(self._y)

    @property
    def ydot(self) -> np.ndarray:
        """Measured velocities, m/s, shape (N,)."""
        return np.array(self._ydot)

    @property
    def p1(self) -> np.ndarray:
        """Measured cap-side chamber pressures, Pa, shape (N,)."""
        return np.array(self._p1)

    @property
    def p2(self) -> np.ndarray:
        """Measured rod-side chamber pressures, Pa, shape (N,)."""
        return np.array(self._p2)

    @property
    def state(self) -> law.ControllerState:
        """The control law's state (a task-space scenario: the coupled law's)."""
        return law.state_from_rows(self.params, self._rows, self._law_k)

    def _schedule(self, bus: str, names: list[str]) -> list[tuple[int, int]]:
        out = []
        for name in names:
            m = self.db[bus].get_message_by_name(name)
            every = max(1, round((m.cycle_time or 2) * 1e6 / self.period_ns))
            out.append((m.frame_id, every))
        return out

    # -- Node interface ---------------------------------------------------------------------
    def expected(self, step: int) -> Mapping[str, frozenset[int]]:
        """In lockstep: every frame the emulator sends for this step."""
        key = step % self._expected_every  # the pattern repeats with this period
        ids = self._expected_cache.get(key)
        if ids is None:
            ids = self._expected_cache[key] = {
                bus: frozenset(fid for fid, every in sched if step % every == 0)
                for bus, sched in self._expected.items()
            }
        return ids

    def on_frame(self, bus: str, msg: can.Message, t_ns: int) -> None:
        """Check one frame; only frames that pass are stored (decoded) by the parser.

        A frame whose ID the node does not consume (other traffic on the bus, where the
        interface cannot filter below python-can) is ignored: not logged, not counted.
        """
        if msg.arbitration_id not in self._rx_ids[bus]:
            return
        self.rec.frame(bus, msg, t_ns, False)
        self.frames_received += 1
        parser = self.parser[bus]
        result = parser.update(msg, t_ns)
        if result is _OK:
            if msg.arbitration_id in self._reset_ids[bus]:
                values = parser.values("CTRL_RESET")
                if values is not None:  # valid (debounced): the button as it is now
                    held = bool(values.get("ResetRequest"))
                    if not held:
                        self._zero_seen.add(bus)
                    elif not self._reset_held[bus]:  # 0 -> 1: pressed now, a request
                        self.reset_requested = True
                    elif bus not in self._zero_seen and bus not in self._held_noted:
                        self._held_noted.add(bus)  # say once why a press does nothing
                        self.rec.event(
                            t_ns,
                            "WARNING",
                            "reset",
                            f"{bus} CTRL_RESET: ResetRequest 1 with no 0 seen before: a held "
                            "button, or a panel that sends only while pressed; a press is a "
                            "valid 0, then a 1",
                        )
                    self._reset_held[bus] = held
        else:
            name = self.names_by_id[bus].get(msg.arbitration_id, "?")
            key = result.name
            self.rejected[key] = self.rejected.get(key, 0) + 1
            self.rec.event(
                t_ns, "WARNING", "frame_rejected", f"{bus} 0x{msg.arbitration_id:03X} {name}: {key}"
            )

    def finished(self) -> bool:
        """Done a few cycles after the end of the scenario (SAFE, or FAULT if it latched), and
        not while a driver still reports ENABLED: it gets until `timeouts.enable_timeout`
        to follow the disable commands, then the runaway rule latches VALVE_FAULT."""
        return self.safe_cycles >= SAFE_CYCLES_BEFORE_EXIT and (
            not self._any_enabled or self._runaway_noted
        )

    def on_bus_error(self, bus: str, what: str, err: BaseException, t_ns: int) -> None:
        """A bus that fails to ``send`` or ``recv`` (python-can's `CanOperationError`, an
        `OSError`): a latched FAULT BUS_ERROR naming it, and the valves' disable frames tried
        at once; the next cycles keep sending them (a FAULT cycle writes spool 0, disabled).

        A frame that failed to go out gives its alive counter value back to the packer
        (`Packer.not_sent`), so the driver sees no counter gap and takes the next disable
        command at once.
        """
        text = f"{bus} bus: {what} failed ({type(err).__name__}: {err})"
        if self.mode is not Mode.FAULT:
            self._detail_now = text
            self._on_transition(t_ns, Mode.FAULT, Fault.BUS_ERROR)
            self.mode, self.fault = Mode.FAULT, Fault.BUS_ERROR
            self._announce = True  # the FAULT heartbeat in the next write, not at its period
        elif not self._bus_error_noted:  # another fault is latched: it keeps its cause
            self.rec.event(t_ns, "ERROR", "bus", text)
        self._bus_error_noted = True
        self._u = [0.0] * self.n
        self._u_sent = [0.0] * self.n
        if self.listen_only or what != "send":
            return
        with contextlib.suppress(*BUS_ERRORS):  # still failing: the next cycles try again
            self._write(self._last_step or 0, t_ns, announce=True)  # disable frames at once

    def safe_stop(self) -> bool:
        """Leave the valves in the safe state when the loop ends with them enabled.

        The loop of a node told to stop (SIGTERM from systemd or a launcher, Ctrl-C) ends
        between two cycles, with READY or RUNNING still enabling the valves. This goes to SAFE
        and writes one more cycle, one period after the last: the heartbeat announcing SAFE
        and every valve command at spool 0, disabled, so the drivers null their spools on a
        frame, not only on their watchdog. It is logged as every transition is. A node whose
        outputs are already off (SAFE, FAULT, before READY, listen-only) sends nothing.
        Returns True when the frames went out.
        """
        if self.listen_only or not outputs_enabled(self.mode) or self._last_step is None:
            return False
        step, t_ns = self._last_step + 1, self._last_t_ns + self.period_ns
        was, was_fault = self.mode, self.fault
        self.mode, self.fault = Mode.SAFE, Fault.NONE
        self._u = [0.0] * self.n
        self._u_sent = [0.0] * self.n
        try:
            self._write(step, t_ns, announce=True)  # the frames first: logging may fail
        except BUS_ERRORS as err:  # not SAFE then: a latched BUS_ERROR, the frames retried
            self.mode, self.fault = was, was_fault
            self._last_step, self._last_t_ns = step, t_ns
            self.on_bus_error("valves", "send", err, t_ns)
            return False
        self._last_step, self._last_t_ns = step, t_ns
        self.rec.event(t_ns, "WARNING", "state", "stopped: valves to the safe state")
        self.mode, self._detail_now = was, ""  # the transition's text names the state left
        self._on_transition(t_ns, Mode.SAFE, Fault.NONE)
        self.mode = Mode.SAFE
        return True

    def note_overruns(self, overruns: int) -> None:
        """The loop's overrun count so far (real time); the next `cycle` counts the ones
        within ``limits.overrun_window`` for the safety supervisor's budget."""
        self.overruns = overruns

    def cycle(self, step: int, t_ns: int) -> None:
        """Update from the checked inputs, then write the valve commands and heartbeat."""
        t_s = t_ns / 1e9
        self._last_step, self._last_t_ns = step, t_ns
        self.overruns_counted = self._overrun_window.update(self.overruns, t_ns)
        if self.overruns != self._overruns_logged:  # only when deadlines were missed
            self._overruns_logged = self.overruns
            if self.overruns_counted > self.overruns_counted_max:
                self.overruns_counted_max = self.overruns_counted
            self.rec.record(
                CONTROLLER_LOOP_TOPIC,
                t_ns,
                {"overruns": self.overruns, "counted": self.overruns_counted},
            )
        inputs = self._inputs(t_ns, t_s)
        mode, fault = transition(self.mode, self.fault, inputs)
        if self.mode is Mode.FAULT and mode is Mode.FAULT:
            if inputs.reset:
                why = self._detail_now or "a sensor not valid"
                self.rec.event(t_ns, "WARNING", "reset", f"reset refused: {why}")
            if inputs.runaway and not self._runaway_noted:  # (elsewhere: FAULT names it)
                self.rec.event(t_ns, "ERROR", "valve", self._detail_now)
        if inputs.runaway and not self._runaway_noted:
            self.runaway_detail = self._detail_now  # for the summary, whatever is latched
        self._runaway_noted = inputs.runaway
        mode_changed = mode is not self.mode
        if mode_changed:
            self._on_transition(t_ns, mode, fault)
        self.mode, self.fault = mode, fault
        self.reset_requested = False
        if self.mode is Mode.RUNNING:
            detail = self._control(t_ns)
            if detail:  # the law had no answer: a latched fault, the valves safe
                self._detail_now = detail
                self._on_transition(t_ns, Mode.FAULT, Fault.INTERNAL)
                self.mode, self.fault, mode_changed = Mode.FAULT, Fault.INTERNAL, True
                self._u = [0.0] * self.n
        else:
            self._u = [0.0] * self.n
        if outputs_enabled(self.mode):
            before = self.mode
            self._supervise(t_ns)
            mode_changed = mode_changed or self.mode is not before  # announced at once
        else:  # what the rate limit starts from when the outputs are enabled again
            self._u_sent = [0.0] * self.n
        if self.mode is Mode.SAFE or (self.mode is Mode.FAULT and inputs.finished):
            self.safe_cycles += 1
        if not self.listen_only:
            announce, self._announce = mode_changed or self._announce, False
            try:
                self._write(step, t_ns, announce=announce)
            except BUS_ERRORS as err:  # TX queue full (ENOBUFS), bus-off, interface down
                self.on_bus_error("valves", "send", err, t_ns)

    # -- update -----------------------------------------------------------------------------
    def _inputs(self, t_ns: int, t_s: float) -> Inputs:
        sp, vp = self.parser["sensors"], self.parser["valves"]
        sp.check(t_ns)
        vp.check(t_ns)
        fault, detail = Fault.NONE, ""
        bad = None
        for name, st in self._sensor_states:
            if not st.valid:
                bad = name
                break
        sensors_valid = bad is None
        if bad is not None:
            why = _reason(sp, bad)
            fault = Fault.SENSOR_TIMEOUT if why in ("TIMEOUT", "NO_DATA") else Fault.SENSOR_INVALID
            detail = f"{bad}: {why}"
        else:
            values = sp.values
            ys, yds, p1s, p2s = [], [], [], []
            status = 0.0  # the sensors' own Status signals: 0 (OK) each, or not
            for pos, pres in self._leg_messages:
                pv, pr = values(pos), values(pres)
                assert pv is not None and pr is not None  # valid messages have values
                ys.append(pv["Position"])
                yds.append(pv["Velocity"])
                p1s.append(pr["P1"])
                p2s.append(pr["P2"])
                status += pv["Status"] + pr["Status"]
            self._y, self._ydot, self._p1, self._p2 = ys, yds, p1s, p2s
            # a sum is finite only if every term is; one by one only if it is not (overflow)
            finite = isfinite(sum(ys) + sum(yds) + sum(p1s) + sum(p2s)) or all(
                map(isfinite, [*ys, *yds, *p1s, *p2s])
            )
            if not finite:
                fault, detail = Fault.INTERNAL, "non-finite measurement"
            elif status:  # a sensor says its reading is not to be used (INIT, FAULT, ...)
                sensors_valid = False
                fault, detail = Fault.SENSOR_INVALID, self._bad_status()
            elif self.mode is Mode.RUNNING:
                stuck = self._frozen_sensor()
                if stuck is not None:
                    fault, detail = Fault.SENSOR_INVALID, stuck
        values = vp.values
        states = [None if (v := values(n)) is None else v["State"] for n in self.status]
        valves_valid = None not in states
        valves_enabled = states.count(ENABLED) == len(states)  # None is never ENABLED
        if fault is Fault.NONE and self.mode is Mode.RUNNING:
            if not valves_valid:
                name = self.status[next(i for i, v in enumerate(states) if v is None)]
                fault, detail = Fault.VALVE_TIMEOUT, f"{name}: {_reason(vp, name)}"
            elif not valves_enabled:
                i = next(i for i, v in enumerate(states) if v != ENABLED)
                fault, detail = Fault.VALVE_FAULT, self._valve_detail(i)
        elif (
            fault is Fault.NONE
            and self.mode is Mode.READY
            and not valves_enabled
            and t_ns - self._t_ready_ns > self._enable_timeout_ns
        ):  # asked to enable, and a driver did not: why, as it says
            i = next(i for i, v in enumerate(states) if v != ENABLED)
            if states[i] is None:
                name = self.status[i]
                fault, what = Fault.VALVE_TIMEOUT, f"{name}: {_reason(vp, name)}"
            else:
                fault, what = Fault.VALVE_FAULT, self._valve_detail(i)
            detail = f"{what}: not ENABLED {self._enable_timeout_ns / 1e6:g} ms after READY"
        elif fault is Fault.NONE and self.mode is Mode.FAULT:
            # what a reset needs of the valve side: every driver heard, none in FAULT or SAFE
            # (a healthy one leaves them on the disable commands FAULT sends every cycle, SAFE
            # once its own cause is gone), none held DISABLED by a cause it reports (a lost
            # heartbeat or E-stop on its side: it would not enable)
            if not valves_valid:
                name = self.status[next(i for i, v in enumerate(states) if v is None)]
                fault, detail = Fault.VALVE_TIMEOUT, f"{name}: {_reason(vp, name)}"
            elif VALVE_FAULT_STATE in states or VALVE_SAFE_STATE in states:
                i = next(i for i, v in enumerate(states) if v in _VALVE_STOPPED)
                fault, detail = Fault.VALVE_FAULT, self._valve_detail(i)
            elif ENABLED in states:  # not (yet) following the disable commands
                i = states.index(ENABLED)
                since_ms = (t_ns - self._t_disabled_ns) / 1e6
                fault = Fault.VALVE_FAULT
                detail = f"{self._valve_detail(i)}: {since_ms:.0f} ms after the disable commands"
            else:  # a DISABLED driver with a fault code: something keeps it from enabling
                codes = [v["FaultCode"] for n in self.status if (v := values(n)) is not None]
                if any(codes):
                    i = next(i for i, c in enumerate(codes) if c)
                    fault, detail = Fault.VALVE_FAULT, self._valve_detail(i)
            budget = self.cfg.limits.overrun_budget
            if fault is Fault.NONE and self.overruns_counted > budget:
                # the missed deadlines still in the window: RUNNING would fault again at once
                window = self.cfg.limits.overrun_window
                within = f"within {window:g} s" if window else "since the start (restart)"
                fault = Fault.CYCLE_OVERRUN
                detail = f"{self.overruns_counted} missed deadlines {within}, budget {budget}"
            if fault is Fault.NONE and self.reset_requested and sensors_valid:
                # the measurement limits as READY's first cycle checks them: a leg outside
                # its soft stroke limits or a pressure above its limit refuses the reset
                zeros = [0.0] * self.n
                meas = (self._y, self._ydot, self._p1, self._p2)
                verdict = safety.check(self.cfg.limits, meas, zeros, zeros, 0, t_ns)
                if verdict.fault is not Fault.NONE:
                    fault, detail = verdict.fault, verdict.detail
                elif far := self._start_offset():  # the restart would begin at tau = 0
                    fault, detail = Fault.TRACKING_ERROR, far
                elif over := self._internal_force_over(RESTART_FORCE_SCALE):
                    fault, detail = Fault.FORCE_LIMIT, over
        if (
            fault is Fault.NONE
            and sensors_valid
            and self.mode in _OUTPUTS_ON
            and (over := self._internal_force_over())
        ):
            fault, detail = Fault.FORCE_LIMIT, over
        # READY -> RUNNING begins the scenario at tau = 0: a leg that moved away from its
        # start since WAIT_SENSORS would see the step the start gate keeps out
        if (
            fault is Fault.NONE
            and sensors_valid
            and self.mode is Mode.READY
            and (far := self._start_offset(READY_MOVE_SCALE))
        ):
            fault, detail = Fault.TRACKING_ERROR, far
        # the E-stop panel's frame on either bus: pressed, or lost once the rig is enabled
        # (the DBC: a lost ESTOP frame counts as STOP); before that it only blocks start-up
        stop_s, stop_v = _signal(sp, "ESTOP", "StopRequest"), _signal(vp, "ESTOP", "StopRequest")
        if stop_s or stop_v:
            fault, detail = Fault.ESTOP, "E-stop requested"
        elif stop_s is None or stop_v is None:
            sensors_valid = False
            # a valve's fault is no cause of its own here: the drivers go SAFE on the same
            # lost frame, and in one process their status says so in this very cycle
            if fault in _ESTOP_OVERRIDES and self.mode in _ESTOP_LOST_COUNTS:
                bus = "sensors" if stop_s is None else "valves"
                parser = sp if stop_s is None else vp
                fault = Fault.ESTOP
                detail = f"ESTOP frame lost on the {bus} bus ({_reason(parser, 'ESTOP')})"
        runaway = False
        self._any_enabled = ENABLED in states and not self.listen_only
        if self.mode not in _OUTPUTS_ON and self._any_enabled:
            # the disable commands go out every cycle here: a driver that still says ENABLED
            # after the time it has to follow Enable ignores them, in any state a fault
            since_ns = t_ns - self._t_disabled_ns
            if since_ns > self._enable_timeout_ns:
                i = states.index(ENABLED)
                runaway, fault = True, Fault.VALVE_FAULT
                detail = (
                    f"{self._valve_detail(i)}: still ENABLED {since_ns / 1e6:.0f} ms after "
                    "the disable commands"
                )
        self._detail_now = detail
        ready = True  # the valve side, for WAIT_SENSORS -> READY only
        if self.mode is Mode.WAIT_SENSORS:
            # listen-only: never READY (it sends no enable command: it would time out there)
            ready = (
                not self.listen_only
                and valves_valid
                and all(
                    v is not None and v["State"] == DISABLED and not v["FaultCode"]
                    for v in map(values, self.status)
                )
            )
            far = ""
            if sensors_valid:  # where the legs stand, and how hard they push each other
                far = self._start_offset() or self._internal_force_over(RESTART_FORCE_SCALE)
            if far and ready and not detail and not self._start_held:
                self._start_held = True  # said once per stay in WAIT_SENSORS
                self.rec.event(t_ns, "WARNING", "start", f"start held: {far}")
            if detail or not ready or far:  # what it waits for, for a run that never starts
                self.waiting_for = detail or self._not_ready(states) or far
            ready = ready and not far
            if self._operator_start and not self.listen_only:
                why = detail or far
                ready = self._operator_gate(t_ns, ready and sensors_valid, why, states)
        key = (
            sensors_valid,
            valves_enabled,
            fault,
            self._finished(t_ns),
            self.reset_requested,
            ready,
            runaway,
        )
        inputs = self._inputs_seen.get(key)
        if inputs is None:
            inputs = self._inputs_seen[key] = Inputs(*key)
        return inputs

    def _operator_gate(
        self, t_ns: int, all_valid: bool, detail: str, states: list[float | None]
    ) -> bool:
        """``loop.start = "operator"``: WAIT_SENSORS -> READY only on a reset press made
        while every device is valid and every measurement within `[limits]` (a press before
        is refused, not kept; the grant of a reset press is withdrawn if a device fails
        before READY); returns whether READY may follow now."""
        if all_valid:  # the measurement limits, as READY's first cycle checks them
            zeros = [0.0] * self.n
            meas = (self._y, self._ydot, self._p1, self._p2)
            verdict = safety.check(self.cfg.limits, meas, zeros, zeros, 0, t_ns)
            if verdict.fault is not Fault.NONE:
                all_valid, detail = False, verdict.detail
        if self._start_granted:  # by the reset press
            if all_valid:
                return True
            self._start_granted = False
            why = detail or self._not_ready(states) or "a sensor not valid"
            self.rec.event(t_ns, "WARNING", "start", f"start withdrawn: {why}; press again")
            return False
        if all_valid and self.reset_requested:
            self._start_granted = True
            self.rec.event(t_ns, "INFO", "start", "started by the operator (CTRL_RESET press)")
            return True
        if self.reset_requested:
            why = detail or self._not_ready(states) or "a sensor not valid"
            self.rec.event(t_ns, "WARNING", "start", f"start refused: {why}")
        if all_valid:
            self.waiting_for = _START_WAIT
            # no deadline while it waits for the press with every device valid (the
            # scenario's time and the start-up allowance count from the last such cycle)
            self._startup_deadline_ns = max(
                self._startup_deadline_ns, t_ns + self._duration_ns + self._allowance_ns
            )
            if not self._start_noted:
                self._start_noted = True
                self.rec.event(
                    t_ns, "INFO", "start", f"every device valid: waiting for {_START_WAIT}"
                )
        return False

    def _internal_force_over(self, scale: float = 1.0) -> str:
        """What is wrong when the legs push against each other harder than
        ``limits.internal_force_max`` (``n . F`` along the platform's internal direction at
        level, ``F_i = A6 p1_i - A7 p2_i``), or "". On the 4-SPS/S platform that force moves
        nothing and loads the structure and the passive leg: a leg-space scenario (equal
        strokes) builds it up to the cylinders' stall force (267 kN in the emulator).

        ``scale`` < 1: the bound a start or a reset must be under (0.8: so that READY does
        not fault again at once). Not checked while a pressure is outside ``[pressure_min,
        pressure_max]`` (one failed transducer is PRESSURE_LIMIT, `safety.check`), nor on a
        rig that is not the four-legged platform."""
        lim = self.cfg.limits
        n_level = self._n_level
        if not lim.internal_force_max or n_level is None:
            return ""
        a6, a7 = self._areas
        lo, hi = lim.pressure_min, lim.pressure_max
        f = 0.0
        for n_i, p1, p2 in zip(n_level, self._p1, self._p2, strict=True):
            if not (lo <= p1 <= hi and lo <= p2 <= hi):
                return ""
            f += n_i * (a6 * p1 - a7 * p2)
        if self.mode in _OUTPUTS_ON and abs(f) > self.internal_force_max_n:
            self.internal_force_max_n = abs(f)
        limit = lim.internal_force_max * scale
        if abs(f) <= limit:
            return ""
        what = "limits.internal_force_max"
        if scale != 1.0:
            what = f"{scale:g} x {what}"
        return (
            f"internal force {f / 1e3:.1f} kN (the legs pushing against each other, n . F at "
            f"level) over {what} {limit / 1e3:g} kN"
        )

    def _start_offset(self, scale: float = 1.0) -> str:
        """The first leg farther than ``limits.start_tolerance`` from where the scenario starts
        it, or "". RUNNING's first tick would see that whole difference as a step of the
        reference (and after a reset, tau starts at 0 again wherever the fault left the
        legs): the start waits (WAIT_SENSORS), a reset is refused, and a leg that moves away
        during READY is a fault (TRACKING_ERROR)."""
        tol = self.cfg.limits.start_tolerance * scale
        what = "limits.start_tolerance"
        if scale != 1.0:
            what = f"{scale:g} x {what}"
        for i, (y, y0) in enumerate(zip(self._y, self._y_start, strict=True)):
            if not abs(y - y0) <= tol:  # a NaN is far too
                return (
                    f"{self.pos[i]}: leg {i + 1} at {y:.4f} m, the scenario starts it at "
                    f"{y0:.4f} m ({what} {tol * 1e3:g} mm)"
                )
        return ""

    def _not_ready(self, states: list[float | None]) -> str:
        """Why the valve side keeps WAIT_SENSORS: the first driver not DISABLED without a
        code (or unheard), or listen-only."""
        if self.listen_only:
            return "listen-only (never enables the valves)"
        vp = self.parser["valves"]
        for i, state in enumerate(states):
            if state is None:
                return f"{self.status[i]}: {_reason(vp, self.status[i])}"
            v = vp.values(self.status[i])
            if state != DISABLED or (v is not None and v["FaultCode"]):
                return self._valve_detail(i)
        return ""

    def _valve_detail(self, i: int) -> str:
        """Valve ``i``'s reported state and fault code, by the DBC's names, e.g.
        ``VALVE_STATUS_2: SAFE (ESTOP)``."""
        name = self.status[i]
        v = self.parser["valves"].values(name)
        if v is None:
            return f"{name}: not valid"
        state, code = int(v["State"]), int(v["FaultCode"])
        states, codes = self._valve_names
        return f"{name}: {states.get(state, str(state))} ({codes.get(code, str(code))})"

    def _bad_status(self) -> str:
        """Which sensor reports a Status other than OK, and which (the DBC's name for it)."""
        values = self.parser["sensors"].values
        for name in (n for pair in self._leg_messages for n in pair):
            v = values(name)
            code = 0 if v is None else int(v["Status"])
            if code:
                text = self._status_names[name].get(code, str(code))
                return f"{name}: Status {text}"
        return "sensor status"

    def _supervise(self, t_ns: int) -> None:
        """The safety supervisor (`controller.safety`) on the measurements and the command."""
        lim = self.params.u_limit_m
        verdict = safety.check(
            self.cfg.limits,
            (self._y, self._ydot, self._p1, self._p2),
            [u / lim * 100.0 for u in self._u],
            self._u_sent,
            self.overruns_counted,
            t_ns,
        )
        if verdict.fault is not Fault.NONE:
            self._detail_now = verdict.detail
            self._on_transition(t_ns, Mode.FAULT, verdict.fault)
            self.mode, self.fault = Mode.FAULT, verdict.fault
        self._u = [s / 100.0 * lim for s in verdict.u_safe]
        self._u_sent = list(verdict.u_safe) if outputs_enabled(self.mode) else [0.0] * self.n

    def _frozen_sensor(self) -> str | None:
        """Plausibility of the displacement sensors: a reading that says the leg moves but
        repeats the same position (and velocity) for ``limits.stuck_time`` is frozen.

        With |velocity| x stuck_time at least ``limits.stuck_motion`` the position must have
        changed by that much; a still leg (velocity ~0) cannot be told from a stuck sensor and
        is not flagged. Frames stay well-formed, so only this check sees it.
        """
        lim = self.cfg.limits
        stuck_time, stuck_motion, period_ns = lim.stuck_time, lim.stuck_motion, self.period_ns
        last_y, last_v, cycles = self._last_y, self._last_v, self._frozen_cycles
        for i, (y, v) in enumerate(zip(self._y, self._ydot, strict=True)):
            if y == last_y[i] and v == last_v[i]:
                cycles[i] += 1
            else:
                cycles[i] = 0
                last_y[i], last_v[i] = y, v
            frozen_s = cycles[i] * period_ns / 1e9
            if frozen_s >= stuck_time and abs(v) * stuck_time >= stuck_motion:
                return (
                    f"{self.pos[i]}: position {y:.6f} m and velocity {v:.4f} m/s frozen for "
                    f"{frozen_s * 1e3:.0f} ms (stuck sensor)"
                )
        return None

    def _finished(self, t_ns: int) -> bool:
        """The scenario is over: its duration since RUNNING began (or it never could start)."""
        if self.t_run_ns is not None:
            return t_ns - self.t_run_ns >= self._duration_ns
        return t_ns >= self._startup_deadline_ns

    def _on_transition(self, t_ns: int, mode: Mode, fault: Fault) -> None:
        if mode is Mode.READY:
            self._t_ready_ns = t_ns
            self.waiting_for = ""
        if self.mode is Mode.WAIT_SENSORS:  # a start is for one run
            self._start_granted = self._start_noted = self._start_held = False
        if outputs_enabled(self.mode) and not outputs_enabled(mode):
            self._t_disabled_ns = t_ns  # the disable commands start now
        if mode is Mode.RUNNING:  # the scenario (and its time tau) starts here, after a reset too
            self.waiting_for = ""
            self._rows = law.initial_rows(self.n, self.params)
            self._law_k = 0
            self.t_run_ns = t_ns
            self.runs += 1
        elif self.mode is Mode.FAULT and mode is Mode.WAIT_SENSORS:  # reset: start over
            self._bus_error_noted = False
            self._start_granted = True  # the reset press is the operator's start too
            self.fault_detail = ""  # the fault is left: a later summary must not show it
            # from tau = 0 once RUNNING again (not from the time the fault left it at, which
            # put a step of the whole reference into the law), with the run's time and its
            # start-up allowance counted from the reset
            self.t_run_ns = None
            self._startup_deadline_ns = t_ns + self._duration_ns + self._allowance_ns
        level = "ERROR" if mode is Mode.FAULT else "INFO"
        text = f"{self.mode.name} -> {mode.name}"
        if mode is Mode.FAULT:
            self.fault_detail = self._detail_now
            text += f" ({fault.name}: {self.fault_detail})"
        self.transitions.append((t_ns / 1e9, mode.name, fault.name))
        self.rec.event(t_ns, level, "state", text)

    def _control(self, t_ns: int) -> str | None:
        """The control law at scenario time ``tau`` (s since RUNNING began).

        Returns None, or what went wrong when the law had no answer (a task reference without
        one, a singular pose, any error of the law): the cycle then faults (`Fault.INTERNAL`)
        instead of the node ending with the valves where they were.
        """
        assert self.t_run_ns is not None
        t_s = t_ns / 1e9
        tau = (t_ns - self.t_run_ns) / 1e9
        rows = self._rows
        try:
            if self.targets is not None:  # the coupled law (z3 is its model's acceleration)
                new_rows, out, y_ref = self.targets.step_rows(
                    rows, self._y, self._ydot, self._p1, self._p2, tau
                )
            else:
                y_ref = [f(tau) for f in self._ref_at]
                F_hat = [f(tau) for f in self._load_at]
                dF_hat = [f(tau) for f in self._load_rate_at]
                new_rows, out = law.step_rows(
                    self.params,
                    rows,
                    self._y,
                    self._ydot,
                    self._p1,
                    self._p2,
                    y_ref,
                    F_hat,
                    dF_hat,
                )
        except HilError as err:
            return f"control law: {err}"
        except Exception as err:  # a failure of the law is a fault of the node, never a crash
            return f"control law: {type(err).__name__}: {err}"
        self._rows = new_rows
        self._law_k += 1
        # out rows: law_kernel.OUT_COLUMNS (u, u_unsat, branch, e, v, y, ydot, z3)
        u = [o[0] for o in out]
        e = [o[3] for o in out]
        v = [o[4] for o in out]
        z = [o[5:8] for o in out]
        ell = self._ell
        z_c = [r[:ell] for r in rows]  # the internal model the tick used
        self.law_calls += 1
        self._u = u
        self.tracking.add(tau, e)
        record = {
            "t": t_s,
            "tau": tau,
            "y_ref": y_ref,
            "y": self._y,
            "e": e,
            "z": z,
            "z_c": z_c,
            "v": v,
            "u": u,
            "mode": self.mode.name,
        }
        if self.orientation is not None:
            record.update(self.orientation.record(tau, self.y))
        self.rec.record(STATE_TOPIC, round(t_s * 1e9), record)
        return None

    # -- write ------------------------------------------------------------------------------
    def _send(self, name: str, values: Mapping[str, float], t_ns: int) -> None:
        msg = self.packer.pack(name, values, t_ns)
        try:
            self.buses["valves"].send(msg)
        except BUS_ERRORS:
            self.packer.not_sent(name)  # its counter value goes with the next frame
            raise
        self.rec.frame("valves", msg, t_ns, tx=True)
        self.frames_sent += 1

    def _write(self, step: int, t_ns: int, announce: bool = False) -> None:
        """The heartbeat (at its period, and at once on a state change), then valve commands.

        The heartbeat goes first: on one bus frames arrive in order, so a peer that has all of
        this cycle's valve commands has the heartbeat too (lockstep stays deterministic).
        """
        if announce or step % self.hb_every == 0:
            self._send(
                "CTRL_HEARTBEAT",
                {
                    "State": int(self.mode),
                    "FaultCode": int(self.fault),
                    "CycleOverruns": min(self.overruns, 65535),
                },
                t_ns,
            )
        pack, send, log = self.packer.pack, self.buses["valves"].send, self.rec.frame
        names = self.cmd_names
        # Enable, and Mode: ENABLED (1) or DISABLED (0); a new dict per frame (the packer's)
        if outputs_enabled(self.mode):
            lim = self.params.u_limit_m
            for name, u in zip(names, self._u, strict=True):
                msg = pack(name, {"SpoolSetpoint": u / lim * 100.0, "Enable": 1, "Mode": 1}, t_ns)
                try:  # free in Python 3.11 while nothing raises
                    send(msg)
                except BUS_ERRORS:
                    self.packer.not_sent(name)
                    raise
                log("valves", msg, t_ns, True)
        else:
            for name in names:
                msg = pack(name, {"SpoolSetpoint": 0.0, "Enable": 0, "Mode": 0}, t_ns)
                try:
                    send(msg)
                except BUS_ERRORS:
                    self.packer.not_sent(name)
                    raise
                log("valves", msg, t_ns, True)
        self.frames_sent += len(names)

    def summary(self) -> dict[str, Any]:
        """Figures for the node's summary line."""
        return {
            "node": "controller",
            "mode": self.mode.name,
            "fault": self.fault.name,
            "fault_detail": self.fault_detail,
            "valve_runaway": self.runaway_detail,
            "started": self.runs > 0,  # RUNNING was reached at least once
            "waiting_for": self.waiting_for,
            "internal_force_max_n": self.internal_force_max_n,
            "law_calls": self.law_calls,
            "frames_sent": self.frames_sent,
            "frames_received": self.frames_received,
            "frames_rejected": sum(self.rejected.values()),
            "rejected_by_reason": self.rejected,
            "transitions": self.transitions,
            "overruns": {
                "missed": self.overruns,
                "max_counted": self.overruns_counted_max,
                "window_s": self.cfg.limits.overrun_window,
                "budget": self.cfg.limits.overrun_budget,
            },
            "last_sensor_frame_t_s": {
                n: (None if (t := self.parser["sensors"].state(n).last_t_ns) is None else t / 1e9)
                for n in (*self.pos, *self.pres)
            },
            "tracking": self.tracking.summary(),
            **({"orientation": self.orientation.summary()} if self.orientation is not None else {}),
        }
