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
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from math import isfinite
from typing import Any

import can
import numpy as np

from controller import law, safety
from controller.states import Fault, Inputs, Mode, outputs_enabled, transition
from hil.can.database import load_bus
from hil.can.packer import Packer
from hil.can.parser import FrameResult, Parser
from hil.config import RigParams
from hil.nodeconfig import NodeConfig
from hil.runtime.recorder import NullRecorder, Recorder
from hil.scenario import STARTUP_ALLOWANCE_S, Scenario
from hil.taskspace import task_controller

STATE_TOPIC = "/controller/state"
SAFE_CYCLES_BEFORE_EXIT = 5
ENABLED = 2  # ValveState.ENABLED in VALVE_STATUS_i
VALVE_FAULT_STATE = 3


@dataclass
class TrackingStats:
    """Running max and RMS of the tracking error per leg, whole run and per 10 s window."""

    n_legs: int
    window_s: float = 10.0
    max_abs: np.ndarray = field(init=False)
    sum_sq: np.ndarray = field(init=False)
    count: int = 0
    windows: dict[int, list[float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.max_abs = np.zeros(self.n_legs)
        self.sum_sq = np.zeros(self.n_legs)

    def add(self, t_s: float, e: np.ndarray) -> None:
        """Add one sample of the error (m) per leg."""
        a = np.abs(e)
        np.maximum(self.max_abs, a, out=self.max_abs)
        self.sum_sq += e * e
        self.count += 1
        w = int(t_s // self.window_s)
        cur = self.windows.get(w)
        if cur is None:
            self.windows[w] = [float(v) for v in a]
        else:
            for i in range(self.n_legs):
                if a[i] > cur[i]:
                    cur[i] = float(a[i])

    def summary(self) -> dict[str, Any]:
        """JSON-able figures (m)."""
        rms = np.sqrt(self.sum_sq / self.count) if self.count else self.sum_sq
        return {
            "max_abs_error_m": self.max_abs.tolist(),
            "rms_error_m": rms.tolist(),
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
        self.packer = Packer(self.db["valves"])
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
            ),
            "valves": Parser(
                self.db["valves"],
                [*self.status, "ESTOP", "CTRL_RESET"],
                timeouts_s=dict.fromkeys(self.status, cfg.timeouts.sensor_timeout),
                loop_period_s=period_s,
            ),
        }
        self.names_by_id = {
            bus: {m.frame_id: m.name for m in db.messages} for bus, db in self.db.items()
        }
        self._expected = {
            bus: self._schedule(bus, names)
            for bus, names in (
                ("sensors", [*self.pos, *self.pres, "ESTOP"]),
                ("valves", [*self.status, "ESTOP"]),
            )
        }
        hb = self.db["valves"].get_message_by_name("CTRL_HEARTBEAT")
        self.hb_every = max(1, round((hb.cycle_time or 10) * 1e6 / self.period_ns))
        self.mode = Mode.INIT
        self.fault = Fault.NONE
        self.fault_detail = ""
        self._detail_now = ""
        self.state = law.initial_state(self.n, params)
        self.u = np.zeros(self.n)
        self.u_sent = np.zeros(self.n)  # % of x_v,max sent last cycle (rate limit)
        self._last_y = [float("nan")] * self.n  # frozen-sensor check (`_frozen_sensor`)
        self._last_v = [float("nan")] * self.n
        self._frozen_cycles = [0] * self.n
        self.y = np.zeros(self.n)
        self.ydot = np.zeros(self.n)
        self.p1 = np.zeros(self.n)
        self.p2 = np.zeros(self.n)
        self.reset_requested = False
        self.safe_cycles = 0
        self.t_run_ns: int | None = None  # when RUNNING began: the scenario's time zero
        self.tracking = TrackingStats(self.n)
        # a task-space scenario: the coupled law (controller.redundancy), orientation tracking
        self.targets, self.orientation = task_controller(rig, scenario, params)
        self.frames_sent = 0
        self.frames_received = 0
        self.rejected: dict[str, int] = {}
        self.law_calls = 0
        self.transitions: list[tuple[float, str, str]] = []
        self.overruns = 0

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
        return {
            bus: frozenset(fid for fid, every in sched if step % every == 0)
            for bus, sched in self._expected.items()
        }

    def on_frame(self, bus: str, msg: can.Message, t_ns: int) -> None:
        """Check one frame; only frames that pass are stored (decoded) by the parser."""
        self.rec.frame(bus, msg, t_ns, tx=False)
        self.frames_received += 1
        parser = self.parser[bus]
        result = parser.update(msg, t_ns)
        name = self.names_by_id[bus].get(msg.arbitration_id, "?")
        if result is not FrameResult.OK:
            key = result.name
            self.rejected[key] = self.rejected.get(key, 0) + 1
            self.rec.event(
                t_ns, "WARNING", "frame_rejected", f"{bus} 0x{msg.arbitration_id:03X} {name}: {key}"
            )
            return
        if name == "CTRL_RESET":
            values = parser.values(name)
            if values is not None and values.get("ResetRequest"):
                self.reset_requested = True

    def finished(self) -> bool:
        """Done a few cycles after the end of the scenario (SAFE, or FAULT if it latched)."""
        return self.safe_cycles >= SAFE_CYCLES_BEFORE_EXIT

    def note_overruns(self, overruns: int) -> None:
        """The loop's overrun count so far (real time; the safety supervisor budgets it)."""
        self.overruns = overruns

    def cycle(self, step: int, t_ns: int) -> None:
        """Update from the checked inputs, then write the valve commands and heartbeat."""
        t_s = t_ns / 1e9
        inputs = self._inputs(t_ns, t_s)
        mode, fault = transition(self.mode, self.fault, inputs)
        mode_changed = mode is not self.mode
        if mode_changed:
            self._on_transition(t_ns, mode, fault)
        self.mode, self.fault = mode, fault
        self.reset_requested = False
        if self.mode is Mode.RUNNING:
            self._control(t_ns)
        else:
            self.u[:] = 0.0
        if outputs_enabled(self.mode):
            self._supervise(t_ns)
        if self.mode is Mode.SAFE or (self.mode is Mode.FAULT and inputs.finished):
            self.safe_cycles += 1
        if not self.listen_only:
            self._write(step, t_ns, announce=mode_changed)

    # -- update -----------------------------------------------------------------------------
    def _inputs(self, t_ns: int, t_s: float) -> Inputs:
        sp, vp = self.parser["sensors"], self.parser["valves"]
        sp.check(t_ns)
        vp.check(t_ns)
        fault, detail = Fault.NONE, ""
        bad = [n for n in (*self.pos, *self.pres) if not sp.state(n).valid]
        sensors_valid = not bad
        if bad:
            why = _reason(sp, bad[0])
            fault = Fault.SENSOR_TIMEOUT if why in ("TIMEOUT", "NO_DATA") else Fault.SENSOR_INVALID
            detail = f"{bad[0]}: {why}"
        else:
            finite = True
            for i in range(self.n):
                pv, pr = sp.values(self.pos[i]), sp.values(self.pres[i])
                assert pv is not None and pr is not None  # valid messages have values
                y, ydot, p1, p2 = pv["Position"], pv["Velocity"], pr["P1"], pr["P2"]
                finite = finite and isfinite(y) and isfinite(ydot)
                finite = finite and isfinite(p1) and isfinite(p2)
                self.y[i], self.ydot[i], self.p1[i], self.p2[i] = y, ydot, p1, p2
            if not finite:
                fault, detail = Fault.INTERNAL, "non-finite measurement"
            elif self.mode is Mode.RUNNING:
                stuck = self._frozen_sensor()
                if stuck is not None:
                    fault, detail = Fault.SENSOR_INVALID, stuck
        states = {n: _signal(vp, n, "State") for n in self.status}
        valves_valid = all(v is not None for v in states.values())
        valves_enabled = valves_valid and all(v == ENABLED for v in states.values())
        if fault is Fault.NONE and self.mode is Mode.RUNNING:
            if not valves_valid:
                name = next(n for n, v in states.items() if v is None)
                fault, detail = Fault.VALVE_TIMEOUT, f"{name}: {_reason(vp, name)}"
            elif not valves_enabled:
                name = next(n for n, v in states.items() if v != ENABLED)
                fault, detail = Fault.VALVE_FAULT, f"{name}: state {states[name]:g}"
        # the E-stop panel's frame on either bus: pressed, or lost once the rig is enabled
        # (the DBC: a lost ESTOP frame counts as STOP); before that it only blocks start-up
        stops = [_signal(p, "ESTOP", "StopRequest") for p in (sp, vp)]
        if any(stops):
            fault, detail = Fault.ESTOP, "E-stop requested"
        elif None in stops:
            sensors_valid = False
            if fault is Fault.NONE and self.mode in (Mode.READY, Mode.RUNNING):
                bus = "sensors" if stops[0] is None else "valves"
                parser = sp if stops[0] is None else vp
                fault = Fault.ESTOP
                detail = f"ESTOP frame lost on the {bus} bus ({_reason(parser, 'ESTOP')})"
        self._detail_now = detail
        return Inputs(
            sensors_valid=sensors_valid,
            valves_enabled=valves_enabled,
            fault=fault,
            finished=self._finished(t_ns),
            reset=self.reset_requested,
        )

    def _supervise(self, t_ns: int) -> None:
        """The safety supervisor (`controller.safety`) on the measurements and the command."""
        lim = self.params.u_limit_m
        verdict = safety.check(
            self.cfg.limits,
            (self.y, self.ydot, self.p1, self.p2),
            self.u / lim * 100.0,
            self.u_sent,
            self.overruns,
            t_ns,
        )
        if verdict.fault is not Fault.NONE:
            self._detail_now = verdict.detail
            self._on_transition(t_ns, Mode.FAULT, verdict.fault)
            self.mode, self.fault = Mode.FAULT, verdict.fault
        u_safe = np.array(verdict.u_safe)
        self.u[:] = u_safe / 100.0 * lim
        self.u_sent[:] = u_safe if outputs_enabled(self.mode) else 0.0

    def _frozen_sensor(self) -> str | None:
        """Plausibility of the displacement sensors: a reading that says the leg moves but
        repeats the same position (and velocity) for ``limits.stuck_time`` is frozen.

        With |velocity| x stuck_time at least ``limits.stuck_motion`` the position must have
        changed by that much; a still leg (velocity ~0) cannot be told from a stuck sensor and
        is not flagged. Frames stay well-formed, so only this check sees it.
        """
        lim = self.cfg.limits
        for i in range(self.n):
            y, v = float(self.y[i]), float(self.ydot[i])
            if y == self._last_y[i] and v == self._last_v[i]:
                self._frozen_cycles[i] += 1
            else:
                self._frozen_cycles[i] = 0
                self._last_y[i], self._last_v[i] = y, v
            frozen_s = self._frozen_cycles[i] * self.period_ns / 1e9
            if frozen_s >= lim.stuck_time and abs(v) * lim.stuck_time >= lim.stuck_motion:
                return (
                    f"{self.pos[i]}: position {y:.6f} m and velocity {v:.4f} m/s frozen for "
                    f"{frozen_s * 1e3:.0f} ms (stuck sensor)"
                )
        return None

    def _finished(self, t_ns: int) -> bool:
        """The scenario is over: its duration since RUNNING began (or it never could start)."""
        if self.t_run_ns is not None:
            return t_ns - self.t_run_ns >= round(self.scenario.duration_s * 1e9)
        return t_ns >= round((self.scenario.duration_s + STARTUP_ALLOWANCE_S) * 1e9)

    def _on_transition(self, t_ns: int, mode: Mode, fault: Fault) -> None:
        if mode is Mode.RUNNING:
            self.state = law.initial_state(self.n, self.params)
            if self.t_run_ns is None:
                self.t_run_ns = t_ns
        level = "ERROR" if mode is Mode.FAULT else "INFO"
        text = f"{self.mode.name} -> {mode.name}"
        if mode is Mode.FAULT:
            self.fault_detail = self._detail_now
            text += f" ({fault.name}: {self.fault_detail})"
        self.transitions.append((t_ns / 1e9, mode.name, fault.name))
        self.rec.event(t_ns, level, "state", text)

    def _control(self, t_ns: int) -> None:
        """The control law at scenario time ``tau`` (s since RUNNING began)."""
        assert self.t_run_ns is not None
        t_s = t_ns / 1e9
        tau = (t_ns - self.t_run_ns) / 1e9
        if self.targets is not None:
            self.state, u, internals, y_ref = self.targets.step(
                self.state, self.y, self.ydot, self.p1, self.p2, tau
            )
        else:
            legs = self.scenario.legs
            y_ref = np.array([float(leg.reference.value(tau)) for leg in legs[: self.n]])
            F_hat = np.array([float(leg.load_model.value(tau)) for leg in legs[: self.n]])
            dF_hat = np.array([float(leg.load_model.derivative(tau)) for leg in legs[: self.n]])
            self.state, u, internals = law.step(
                self.params,
                self.state,
                self.y,
                self.ydot,
                self.p1,
                self.p2,
                y_ref,
                F_hat,
                dF_hat,
                tau,
            )
        self.law_calls += 1
        self.u[:] = u
        self.tracking.add(tau, internals.e)
        self.rec.record(
            STATE_TOPIC,
            round(t_s * 1e9),
            {
                "t": t_s,
                "tau": tau,
                "y_ref": y_ref.tolist(),
                "y": self.y.tolist(),
                "e": internals.e.tolist(),
                "z": internals.z.tolist(),
                "z_c": internals.z_c.tolist(),
                "v": internals.v.tolist(),
                "u": u.tolist(),
                "mode": self.mode.name,
                **(self.orientation.record(tau, self.y) if self.orientation is not None else {}),
            },
        )

    # -- write ------------------------------------------------------------------------------
    def _send(self, name: str, values: Mapping[str, float], t_ns: int) -> None:
        msg = self.packer.pack(name, values, t_ns)
        self.buses["valves"].send(msg)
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
        enable = outputs_enabled(self.mode)
        mode = 1 if enable else 0
        lim = self.params.u_limit_m
        u = self.u.tolist()
        for i, name in enumerate(self.cmd_names):
            pct = u[i] / lim * 100.0 if enable else 0.0
            self._send(name, {"SpoolSetpoint": pct, "Enable": int(enable), "Mode": mode}, t_ns)

    def summary(self) -> dict[str, Any]:
        """Figures for the node's summary line."""
        return {
            "node": "controller",
            "mode": self.mode.name,
            "fault": self.fault.name,
            "fault_detail": self.fault_detail,
            "law_calls": self.law_calls,
            "frames_sent": self.frames_sent,
            "frames_received": self.frames_received,
            "frames_rejected": sum(self.rejected.values()),
            "rejected_by_reason": self.rejected,
            "transitions": self.transitions,
            "last_sensor_frame_t_s": {
                n: (None if (t := self.parser["sensors"].state(n).last_t_ns) is None else t / 1e9)
                for n in (*self.pos, *self.pres)
            },
            "tracking": self.tracking.summary(),
            **({"orientation": self.orientation.summary()} if self.orientation is not None else {}),
        }
