"""The plant-emulator node: plays every device of the rig's DBCs over CAN.

Per leg it is the servo-valve driver (consumes ``VALVE_CMD_i``, answers ``VALVE_STATUS_i``,
with the command watchdog and the SAFE rules of `plant_emulator.valve_driver`: the drivers
watch the controller's ``CTRL_HEARTBEAT`` and the ``ESTOP`` frames as they went out on the
valves bus), the displacement sensor (``POS_i``) and the pressure transducers (``PRES_i``); it
is also the E-stop panel (``ESTOP``, released unless a fault is injected). The hydraulics run
whatever the controller does.

One cycle at step ``k`` (time ``t_k = k T``), the emulator's read -> update -> write:

1. read: the valve commands received since the last step go through the parser's checks
   (E2E, counter, range); only frames that pass reach the valve drivers;
2. update: drivers step at ``t_k``; the plant advances over ``[t_(k-1), t_k]`` with the spool
   targets ``transport_delay`` steps late (default 1: the same one-sample delay as the
   offline simulation and the controller's delay compensation) and the scenario's load force
   at the middle of the interval, in
   scenario time: zero is the cycle whose heartbeat said ``State = RUNNING`` after another
   state (before that the load is its value at rest; after a reset it starts over);
3. write: sensor frames of the state at ``t_k`` and the valves' status.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import can
import numpy as np

from hil.can.database import consumed_ids, load_bus
from hil.can.packer import Packer
from hil.can.parser import FrameResult, Parser
from hil.config import RigParams
from hil.errors import ConfigError
from hil.nodeconfig import NodeConfig, check_timeouts
from hil.runtime.recorder import NullRecorder, Recorder
from hil.scenario import STARTUP_ALLOWANCE_S, Scenario
from plant_emulator.faults import FaultPlan
from plant_emulator.integrator import Plant
from plant_emulator.platform import CoupledPlant, PlatformParams
from plant_emulator.valve_driver import (
    DriverState,
    ValveCommand,
    ValveFault,
    ValveMode,
    ValveState,
    driver_step,
)

TRUTH_TOPIC = "/emulator/truth"
WAIT_SENSORS = 1  # CTRL_HEARTBEAT State values
RUNNING = 3
SAFE = 4
FAULT = 5
VALVE_MODES = tuple(ValveMode)
"""`ValveMode` by value (the parser's range check keeps ``Mode`` within its value table)."""
VALVE_STATE_NAMES = tuple(s.name for s in ValveState)
"""`ValveState` names by value (0..4), for ``/emulator/truth`` (cheaper than ``.name``)."""
_OK = FrameResult.OK  # bound once: an enum member lookup costs ~10x a global's
_NO_STOP, _ESTOP, _HEARTBEAT_LOST = ValveFault.NONE, ValveFault.ESTOP, ValveFault.HEARTBEAT_LOST


@dataclass
class EmulatorCounters:
    """What the emulator reports in its summary."""

    steps: int = 0
    frames_sent: int = 0
    frames_received: int = 0
    frames_rejected: int = 0
    clamp_events: int = 0
    watchdog_trips: int = 0
    safe_stops: int = 0
    rejected_by_reason: dict[str, int] = field(default_factory=dict)


class EmulatorNode:
    """The emulator as a `hil.runtime.loop.Node`.

    Parameters
    ----------
    rig : RigParams
    cfg : NodeConfig
        Loop period, timing mode, transport delay, valve watchdog, heartbeat timeout.
    scenario : Scenario
        The load force applied to each leg (``LegScenario.load``) and the run length.
    buses : mapping
        ``{"valves": bus, "sensors": bus}``.
    recorder : Recorder, optional
    faults : FaultPlan, optional
        Timed faults to inject (`plant_emulator.faults`: frames, sensors, valves, supply,
        bus flood, E-stop); each start and end is logged as a ``fault`` event.
    """

    def __init__(
        self,
        rig: RigParams,
        cfg: NodeConfig,
        scenario: Scenario,
        buses: Mapping[str, can.BusABC],
        recorder: Recorder | None = None,
        faults: FaultPlan | None = None,
    ) -> None:
        self.rig, self.cfg, self.scenario, self.buses = rig, cfg, scenario, buses
        self.rec: Recorder = recorder or NullRecorder()
        self.faults = faults or FaultPlan()
        self.faults.check_legs(rig.n_legs)
        self.tampering = bool(self.faults.faults)  # else every frame goes out as packed
        self.n = rig.n_legs
        self.period_ns = cfg.loop.period_ns
        self.period_s = self.period_ns / 1e9
        self.lockstep = cfg.loop.mode == "lockstep"
        self.db = {"valves": load_bus("valves"), "sensors": load_bus("sensors")}
        self._rx_ids = {bus: consumed_ids(db, "emulator") for bus, db in self.db.items()}
        fd = {"valves": cfg.buses.valves.fd, "sensors": cfg.buses.sensors.fd}
        self.packer = {name: Packer(db, fd=fd[name]) for name, db in self.db.items()}
        self.cmd_names = [f"VALVE_CMD_{i + 1}" for i in range(self.n)]
        self.status_names = [f"VALVE_STATUS_{i + 1}" for i in range(self.n)]
        self.sensor_names = [(f"POS_{i + 1}", f"PRES_{i + 1}") for i in range(self.n)]
        self.parser = Parser(
            self.db["valves"],
            [*self.cmd_names, "CTRL_HEARTBEAT"],
            loop_period_s=self.period_s,
            accept_fd=cfg.buses.valves.fd,
        )
        self.cmd_ids = frozenset(
            self.db["valves"].get_message_by_name(n).frame_id for n in self.cmd_names
        )
        self.id_to_leg = {
            self.db["valves"].get_message_by_name(n).frame_id: i
            for i, n in enumerate(self.cmd_names)
        }
        hb = self.db["valves"].get_message_by_name("CTRL_HEARTBEAT")
        self.hb_id = hb.frame_id
        self.hb_every = self._every(hb.cycle_time)
        # what `expected` returns (read-only mappings, built once): the commands, with or
        # without the heartbeat
        self._expect_cmds = {"valves": self.cmd_ids}
        self._expect_cmds_hb = {"valves": self.cmd_ids | {self.hb_id}}
        self.estop_every = self._every(self.db["sensors"].get_message_by_name("ESTOP").cycle_time)
        #: The valve drivers' receiver of the panel: the ESTOP frames as they went out on the
        #: valves bus (after any injected fault), with the parser's checks and timeout, as the
        #: controller's own ESTOP receiver has them.
        self.panel = Parser(self.db["valves"], ["ESTOP"], loop_period_s=self.period_s)
        self.estop_id = self.db["valves"].get_message_by_name("ESTOP").frame_id
        check_timeouts(cfg.timeouts, cfg.loop.rate)  # also for configs built in code
        self.heartbeat_timeout_ns = round(cfg.timeouts.heartbeat_timeout * 1e9)
        hb_interval_ns = self.hb_every * self.period_ns  # the controller's heartbeat spacing
        if self.heartbeat_timeout_ns < 2 * hb_interval_ns:
            raise ConfigError(
                f"timeouts.heartbeat_timeout: {cfg.timeouts.heartbeat_timeout * 1e3:g} ms is "
                f"less than two heartbeat periods ({2 * hb_interval_ns / 1e6:g} ms: "
                "CTRL_HEARTBEAT's cycle time at this loop rate); the valve drivers would go "
                "SAFE between two heartbeats"
            )
        self._hb_valid_ns: int | None = None  # when the last heartbeat received arrived
        self._hb_consumed = False  # the heartbeat was valid (debounced) and not lost since
        #: what the drivers see of the stop chain at the last step (`driver_step`'s ``stop``)
        self.stop_cause = _ESTOP
        legs = scenario.legs[: self.n]
        #: the legs' load sinusoids (amplitude, omega, phase, offset) as floats, leg by leg
        self.load_sinusoids = tuple(
            (
                float(leg.load.amplitude),
                float(leg.load.omega_rad_s),
                float(leg.load.phase_rad),
                float(leg.load.offset),
            )
            for leg in legs
        )
        y0 = np.array([float(leg.reference.value(0.0)) for leg in legs])
        F0 = np.array([float(leg.load.value(0.0)) for leg in legs])
        self.plant: Plant | CoupledPlant = Plant(rig, n_legs=self.n, y0=y0, F_L0=F0)
        # the coupled plant (``--plant coupled``, or any task-space scenario): loads emerge
        self.platform: PlatformParams | None = None
        if cfg.plant == "coupled" or scenario.task is not None:
            self.platform = PlatformParams() if scenario.task is None else scenario.task.platform
            self.plant = CoupledPlant(rig, self.platform)
        self.internal_force_max_n = 0.0
        self.F_rest: list[float] = F0.tolist()
        self.load_t0_ns: int | None = None  # scenario time zero (the controller's RUNNING)
        self._hb_state: int | None = None  # the last heartbeat's State
        self.supply_factor = 1.0
        self.spool_limit = rig.valve.spool_limit
        self.drivers = [DriverState() for _ in range(self.n)]
        #: the drivers' state names for ``/emulator/truth``: a new list when one changes, else
        #: the same (never modified: records queued for the log share it)
        self.valve_state_names = [VALVE_STATE_NAMES[d.state] for d in self.drivers]
        self._to_pct = 100.0 / self.spool_limit  # spool position m -> % of x_v,max
        self._half_period_ns = self.period_ns / 2
        self.pending: list[ValveCommand | None] = [None] * self.n
        #: the drivers' spool targets of the last step, m (a new list each step)
        self.spool_targets: list[float] = [0.0] * self.n
        # in both timing modes: a command received during [t_(k-1), t_k] was computed from the
        # sensor frames of t_(k-1) and (delay 1) acts from t_k on, as on the paper's rig and in
        # the offline simulation; applying it over [t_(k-1), t_k] would leave out the time the
        # controller and the bus took, and the plant would have no delay while the controller
        # compensates one sample (real-time tracking was then 4x worse than lockstep's after
        # the start-up transient)
        delay = cfg.loop.transport_delay
        #: the targets on their way to the valves (the transport delay), oldest first
        self.in_flight: deque[list[float]] = deque([0.0] * self.n for _ in range(delay))
        self.watchdog_ns = round(cfg.timeouts.valve_watchdog * 1e9)
        self.n_steps = round(scenario.duration_s / self.period_s)
        # a real sensor saturates at the end of its range rather than sending garbage
        pos = self.db["sensors"].get_message_by_name("POS_1")
        pres = self.db["sensors"].get_message_by_name("PRES_1")
        sigs = [
            pos.get_signal_by_name("Position"),
            pos.get_signal_by_name("Velocity"),
            pres.get_signal_by_name("P1"),
            pres.get_signal_by_name("P2"),
        ]
        #: (lows, highs) of (Position, Velocity, P1, P2): the sensors report within the DBC
        self.meas_bounds = (
            [-math.inf if s.minimum is None else float(s.minimum) for s in sigs],
            [math.inf if s.maximum is None else float(s.maximum) for s in sigs],
        )
        self.counters = EmulatorCounters()
        self.step_k = 0
        self.stopped = False
        self.trips: list[dict[str, Any]] = []
        self.safe_since_step: int | None = None
        self.allowance_steps = round((STARTUP_ALLOWANCE_S + 5.0) / self.period_s)
        #: The generous end (`finished`), moved on by a reset: the controller then starts its
        #: scenario over, with its whole duration and start-up allowance from there.
        self.end_step = self.n_steps + self.allowance_steps

    @property
    def targets(self) -> np.ndarray:
        """The drivers' spool targets of the last step, m, shape (n_legs,) (a copy)."""
        return np.array(self.spool_targets)

    def _every(self, cycle_time_ms: int | None) -> int:
        if not cycle_time_ms:
            return 1
        return max(1, round(cycle_time_ms * 1_000_000 / self.period_ns))

    # -- Node interface -------------------------------------------------------------------
    def expected(self, step: int) -> Mapping[str, frozenset[int]]:
        """In lockstep: the controller's frames of the previous step."""
        if step == 0:
            return {}
        return self._expect_cmds_hb if (step - 1) % self.hb_every == 0 else self._expect_cmds

    def on_frame(self, bus: str, msg: can.Message, t_ns: int) -> None:
        """Check a received frame; a valid valve command is kept for the drivers. A frame of
        an ID no emulated device consumes is ignored (as `ControllerNode.on_frame`)."""
        if msg.arbitration_id not in self._rx_ids[bus]:
            return
        self.rec.frame(bus, msg, t_ns, False)
        counters = self.counters
        counters.frames_received += 1
        parser = self.parser
        result = parser.update(msg, t_ns)
        if result is not _OK:
            counters.frames_rejected += 1
            reason = result.name
            counters.rejected_by_reason[reason] = counters.rejected_by_reason.get(reason, 0) + 1
            return
        leg = self.id_to_leg.get(msg.arbitration_id)
        if leg is not None:
            v = parser.values(self.cmd_names[leg])
            if v is not None:  # valid (debounced) commands only
                self.pending[leg] = ValveCommand(  # setpoint, enable, mode
                    float(v["SpoolSetpoint"]) / 100.0 * self.spool_limit,
                    bool(v["Enable"]),
                    VALVE_MODES[int(v["Mode"])],
                )
        elif msg.arbitration_id == self.hb_id:
            # the drivers' heartbeat consumer, once the heartbeat was valid (debounced): every
            # frame that passed the checks, also the ones the debounce after a bad frame holds
            # back (they are heartbeats received); after a loss, valid (debounced) again first
            if self._hb_consumed:
                self._hb_valid_ns = t_ns
            self._heartbeat(t_ns)

    def _heartbeat(self, t_ns: int) -> None:
        """The controller's state: SAFE ends the run, each start of RUNNING starts the load."""
        hb = self.parser.values("CTRL_HEARTBEAT")
        if hb is None:
            return
        self._hb_valid_ns, self._hb_consumed = t_ns, True
        state = int(hb["State"])
        if state == SAFE and self.safe_since_step is None:
            self.safe_since_step = self.step_k
        if state == WAIT_SENSORS:  # a reset, or a controller waiting for its start: the
            # run (and its start-up allowance) counts from the controller's start, whenever
            self.end_step = max(self.end_step, self.step_k + self.n_steps + self.allowance_steps)
        if state == RUNNING and self._hb_state != RUNNING:
            # the controller's scenario time zero: the cycle that sent this heartbeat (after
            # a reset the controller starts its scenario over, and so does the load)
            self.load_t0_ns = t_ns - self.period_ns if self.lockstep else t_ns
            self.rec.event(t_ns, "INFO", "scenario", "controller RUNNING: load starts")
        self._hb_state = state

    def cycle(self, step: int, t_ns: int) -> None:
        """Drivers, plant over the last period, then the sensor and status frames."""
        self.step_k = step
        if self.tampering:  # else no fault is planned: none starts or ends
            for text in self.faults.changes(t_ns):
                self.rec.event(t_ns, "WARNING", "fault", text)
        rows = self._update(t_ns) if step > 0 else self.plant.x.tolist()
        self._write(step, t_ns, rows)
        self.counters.steps = step + 1

    def finished(self) -> bool:
        """Done a few steps after the controller's heartbeat said SAFE (its run is over).

        A controller that never reports SAFE (it died, or latched a fault) leaves the emulator
        running until it is stopped or a generous end: the scenario plus the controller's
        start-up allowance (`hil.scenario.STARTUP_ALLOWANCE_S`).
        """
        if self.stopped:
            return True
        if self.safe_since_step is not None and self.step_k >= self.safe_since_step + 10:
            return True
        return self.step_k >= self.end_step

    # -- update -----------------------------------------------------------------------------
    def _stop_cause(self, t_ns: int) -> ValveFault:
        """What the drivers see of the stop chain at ``t_ns`` (`driver_step`'s ``stop``).

        ``ESTOP`` while the panel's frame on the valves bus says STOP or is not valid (never
        received yet, lost, or failing its checks: the DBC counts a lost ESTOP as STOP);
        else ``HEARTBEAT_LOST`` when no valid ``CTRL_HEARTBEAT`` arrived within
        ``timeouts.heartbeat_timeout``; else ``NONE``. The heartbeat rule is a consumer
        timeout (as CiA 301's heartbeat consumer): it starts once the heartbeat is valid (the
        parser's debounce), then its age is that of the last frame that passed the parser's
        checks, so a frame that fails them is one not received (the parser's validity would
        end at the first bad frame, and its debounce hold the next good ones back); after a
        loss the heartbeat must be valid again.
        """
        panel = self.panel
        panel.check(t_ns)
        last = self._hb_valid_ns
        hb_lost = last is None or t_ns - last > self.heartbeat_timeout_ns
        if hb_lost:  # (also while the E-stop is the cause: its release must not revive it)
            self._hb_consumed = False  # lost: it must be valid (debounced) again
        estop = panel.values("ESTOP")
        if estop is None or estop["StopRequest"]:
            return _ESTOP
        return _HEARTBEAT_LOST if hb_lost else _NO_STOP

    def _drive(self, t_ns: int) -> list[float]:
        """Step the valve drivers to ``t_ns`` with the pending commands; their spool targets."""
        drivers, pending, watchdog_ns = self.drivers, self.pending, self.watchdog_ns
        self.stop_cause = stop = self._stop_cause(t_ns)
        targets = [0.0] * self.n
        changed = False
        for i, before in enumerate(drivers):
            after, targets[i] = driver_step(before, pending[i], t_ns, watchdog_ns, stop)
            drivers[i] = after
            pending[i] = None
            if after.state is not before.state:
                self._transition(i, before.state, after, t_ns)
                changed = True
        if changed:
            self.valve_state_names = [VALVE_STATE_NAMES[d.state] for d in drivers]
        return targets

    def _transition(self, i: int, before: ValveState, after: DriverState, t_ns: int) -> None:
        """Log valve ``i``'s state change; a change to FAULT is a watchdog trip, one to SAFE a
        safe stop (E-stop or heartbeat lost)."""
        level = "ERROR" if after.state is ValveState.FAULT else "INFO"
        if after.state is ValveState.SAFE:
            level = "WARNING"
            self.counters.safe_stops += 1
        if after.state is ValveState.FAULT:
            self.counters.watchdog_trips += 1
            last = after.last_cmd_ns
            self.trips.append(
                {
                    "valve": i + 1,
                    "t_s": t_ns / 1e9,
                    "last_cmd_t_s": None if last is None else last / 1e9,
                }
            )
        self.rec.event(
            t_ns,
            level,
            f"valve{i + 1}",
            f"valve {i + 1}: {before.name} -> {after.state.name} ({after.fault.name})",
        )

    def _update(self, t_ns: int) -> list[list[float]]:
        """Drivers, faults and plant over ``[t_(k-1), t_k]``; the new state as rows.

        On Python floats: no list of the truth record is modified afterwards (the record
        queued for the log keeps its numbers); each is new, or one that no step changes
        (`valve_state_names` until a state changes, ``F_rest``).
        """
        self.spool_targets = targets = self._drive(t_ns)
        if self.tampering:  # else no fault: the targets as they are, the supply unchanged
            targets = self.faults.valve_targets(t_ns, np.array(targets), self.spool_limit).tolist()
            factor = self.faults.supply_factor(t_ns - self.period_ns)  # over [t_(k-1), t_k]
            if factor != self.supply_factor:
                self._set_supply(factor)
        if self.in_flight:
            self.in_flight.append(targets)
            applied = self.in_flight.popleft()
        else:
            applied = targets
        plant = self.plant
        extra: dict[str, Any] | None = None
        if isinstance(plant, CoupledPlant):  # the load is the platform's reaction
            plant.advance(np.array(applied), self.period_s)
            extra = coupled_truth(plant)
            F_L = list(extra["leg_force"])  # plant.leg_forces(), computed once
            self.internal_force_max_n = max(self.internal_force_max_n, abs(extra["internal_force"]))
            rows = plant.x.tolist()
        else:
            if self.load_t0_ns is None:  # nothing moves yet: no dynamic load
                F_L = self.F_rest
            else:
                t_mid = (t_ns - self._half_period_ns - self.load_t0_ns) / 1e9
                F_L = self.load_forces(t_mid)
            rows = plant.advance_lists(applied, F_L, self.period_s)
        self.counters.clamp_events = plant.clamp_events
        y, ydot, p1, p2, xv, _ = plant.x.T.tolist()
        record = {
            "t": t_ns / 1e9,
            "y": y,
            "ydot": ydot,
            "p1": p1,
            "p2": p2,
            "xv": xv,
            "F_L": F_L,
            "spool_target": self.spool_targets,
            "valve_state": self.valve_state_names,
        }
        if extra is not None:
            record.update(extra)
        self.rec.record(TRUTH_TOPIC, t_ns, record)
        return rows

    def load_forces(self, t_s: float) -> list[float]:
        """The legs' load forces at scenario time ``t_s``, N: each ``leg.load.value(t_s)``.

        ``amplitude sin(omega t + phase) + offset`` leg by leg with `math.sin` (the same
        operations as `Sinusoid.value` on floats).
        """
        sin = math.sin
        return [a * sin(w * t_s + ph) + off for a, w, ph, off in self.load_sinusoids]

    def _set_supply(self, factor: float) -> None:
        """Rebuild the plant with ``factor`` times the rig's supply pressure (fault ``supply``).

        The coefficients are frozen and the RK4 kernel and pressure clamp cache ``p_s``, so a
        new `Plant` takes over the state, time and clamp count.
        """
        fluid = replace(self.rig.fluid, supply_pressure=self.rig.fluid.supply_pressure * factor)
        rig = replace(self.rig, fluid=fluid)
        plant: Plant | CoupledPlant
        if isinstance(self.plant, CoupledPlant):
            plant = CoupledPlant(rig, self.platform)
            plant.q[:] = self.plant.q
            plant.travel_events = self.plant.travel_events
        else:
            plant = Plant(rig, n_legs=self.n)
        plant.x[:] = self.plant.x
        plant.t_s, plant.clamp_events = self.plant.t_s, self.plant.clamp_events
        self.plant, self.supply_factor = plant, factor

    # -- write ------------------------------------------------------------------------------
    def _send(self, bus: str, name: str, values: Mapping[str, Any], t_ns: int) -> None:
        """Pack message ``name`` and put it on ``bus`` as the faults let it (`FaultPlan.tamper`)."""
        msg = self.packer[bus].pack(name, values, t_ns)
        if not self.tampering:
            self._put(bus, msg, t_ns)
            return
        for out in self.faults.tamper(bus, name, msg, t_ns):  # none if dropped or held
            self._put(bus, out, t_ns)

    def _send_plain(self, bus: str, name: str, values: Mapping[str, Any], t_ns: int) -> None:
        """`_send` without faults planned: the frame goes out as packed."""
        self._put(bus, self.packer[bus].pack(name, values, t_ns), t_ns)

    def _put(self, bus: str, msg: can.Message, t_ns: int) -> None:
        """Send one frame (tampered or not); an ESTOP on the valves bus reaches the drivers."""
        self.buses[bus].send(msg)
        self.rec.frame(bus, msg, t_ns, tx=True)
        self.counters.frames_sent += 1
        if bus == "valves" and msg.arbitration_id == self.estop_id:
            self.panel.update(msg, t_ns)

    def _write(self, step: int, t_ns: int, rows: list[list[float]]) -> None:
        """The status and sensor frames of the state ``rows`` (`Plant.x` as lists) at ``t_ns``."""
        if not self.tampering:
            self._write_plain(step, t_ns, rows)
            return
        for bus, msg in self.faults.extra_frames(t_ns, self.period_ns):  # bus flood
            self._put(bus, msg, t_ns)
        to_pct = self._to_pct
        send = self._send
        for name, d, row in zip(self.status_names, self.drivers, rows, strict=True):
            spool_pct = min(max(row[4] * to_pct, -100.0), 100.0)
            values = {"SpoolActual": spool_pct, "State": int(d.state), "FaultCode": int(d.fault)}
            send("valves", name, values, t_ns)
        if step % self.estop_every == 0:
            pressed = self.faults.estop(t_ns)
            for bus in ("sensors", "valves"):
                send(bus, "ESTOP", {"StopRequest": int(pressed)}, t_ns)
        # each reading clipped to its signal's DBC range: np.clip(meas, lows, highs) leg
        # by leg in floats (same values, NaN included, without numpy's per-call overhead)
        (ylo, vlo, p1lo, p2lo), (yhi, vhi, p1hi, p2hi) = self.meas_bounds
        meas = self.faults.measurements(t_ns, self.plant.x[:, :4]).tolist()  # stuck, drift, noise
        status = self.faults.status
        for (pos, pres), m in zip(self.sensor_names, meas, strict=True):
            y, ydot, p1, p2 = m[0], m[1], m[2], m[3]
            position, velocity = min(max(y, ylo), yhi), min(max(ydot, vlo), vhi)
            values = {"Position": position, "Velocity": velocity, "Status": status(pos, t_ns)}
            send("sensors", pos, values, t_ns)
            p1, p2 = min(max(p1, p1lo), p1hi), min(max(p2, p2lo), p2hi)
            send("sensors", pres, {"P1": p1, "P2": p2, "Status": status(pres, t_ns)}, t_ns)

    def _write_plain(self, step: int, t_ns: int, rows: list[list[float]]) -> None:
        """`_write` without faults planned: the frames go out as packed, a loop per bus.

        The same frames in the same order as `_write` through `_send_plain` (status, ESTOP,
        sensors), without a call per frame: each packed, sent and logged in place. One values
        dict per message kind, every signal overwritten before each pack (`Packer.pack` only
        reads it during the call; the frames it returns are new); the value-table numbers
        (``State``, ``FaultCode``, ``Status``) as floats, which the encoder compares and
        scales faster than ints, to the same raw bits. The clipping is
        ``min(max(x, lo), hi)`` written as comparisons: the same value for ``lo <= hi`` (NaN
        passes through both ways, and a value equal to a bound is kept as it is).
        """
        log = self.rec.frame
        pack, send = self.packer["valves"].pack, self.buses["valves"].send
        to_pct = self._to_pct
        status = {"SpoolActual": 0.0, "State": 0.0, "FaultCode": 0.0}
        for name, d, row in zip(self.status_names, self.drivers, rows, strict=True):
            pct = row[4] * to_pct
            status["SpoolActual"] = -100.0 if pct < -100.0 else 100.0 if pct > 100.0 else pct
            status["State"], status["FaultCode"] = float(d.state), float(d.fault)
            msg = pack(name, status, t_ns)
            send(msg)
            log("valves", msg, t_ns, True)
        if step % self.estop_every == 0:  # every few cycles: the readable path
            stop = {"StopRequest": int(self.faults.estop(t_ns))}
            for bus in ("sensors", "valves"):
                self._send_plain(bus, "ESTOP", stop, t_ns)
        (ylo, vlo, p1lo, p2lo), (yhi, vhi, p1hi, p2hi) = self.meas_bounds
        pack, send = self.packer["sensors"].pack, self.buses["sensors"].send
        pos_values = {"Position": 0.0, "Velocity": 0.0, "Status": 0.0}
        pres_values = {"P1": 0.0, "P2": 0.0, "Status": 0.0}
        for (pos, pres), row in zip(self.sensor_names, rows, strict=True):
            y, ydot, p1, p2 = row[0], row[1], row[2], row[3]
            pos_values["Position"] = ylo if y < ylo else yhi if y > yhi else y
            pos_values["Velocity"] = vlo if ydot < vlo else vhi if ydot > vhi else ydot
            msg = pack(pos, pos_values, t_ns)
            send(msg)
            log("sensors", msg, t_ns, True)
            pres_values["P1"] = p1lo if p1 < p1lo else p1hi if p1 > p1hi else p1
            pres_values["P2"] = p2lo if p2 < p2lo else p2hi if p2 > p2hi else p2
            msg = pack(pres, pres_values, t_ns)
            send(msg)
            log("sensors", msg, t_ns, True)
        # counted once a cycle (an EncodeError ends the run anyway); ESTOP by _send_plain
        self.counters.frames_sent += 3 * self.n

    def summary(self) -> dict[str, Any]:
        """Counters and the final state, for the node's summary line."""
        c = self.counters
        return {
            "node": "emulator",
            "steps": c.steps,
            "frames_sent": c.frames_sent,
            "frames_received": c.frames_received,
            "frames_rejected": c.frames_rejected,
            "rejected_by_reason": c.rejected_by_reason,
            "clamp_events": c.clamp_events,
            "watchdog_trips": c.watchdog_trips,
            "safe_stops": c.safe_stops,
            "trips": self.trips,
            "valve_states": [d.state.name for d in self.drivers],
            **(
                {
                    "platform": {
                        "rpy_deg": np.degrees(self.plant.rpy).tolist(),
                        "internal_force_max_n": self.internal_force_max_n,
                        "travel_events": self.plant.travel_events,
                    }
                }
                if isinstance(self.plant, CoupledPlant)
                else {}
            ),
        }


def coupled_truth(plant: CoupledPlant) -> dict[str, Any]:
    """Platform fields of ``/emulator/truth``: rpy (deg), omega (rad/s), leg forces (N), the
    internal (force-fighting) force ``n . F`` (N)."""
    F = plant.leg_forces().tolist()
    return {
        "rpy_deg": np.degrees(plant.rpy).tolist(),
        "omega": plant.omega.tolist(),
        "leg_force": F,
        "internal_force": plant.internal_force(F),
    }
