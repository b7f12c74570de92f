"""The controller node's operating state machine (pure).

::

    INIT -> WAIT_SENSORS -> READY -> RUNNING -> SAFE
                 ^            |         |
                 |            +---------+--> FAULT (latched until reset)
                 +--------------------------- reset (cause cleared)

- WAIT_SENSORS: valves disabled, spool 0; wait until every sensor message is valid and every
  valve driver reports DISABLED without a fault code.
- READY: every sensor valid; valves enabled at spool 0; wait until every valve reports ENABLED
  (at most `timeouts.enable_timeout`, then FAULT VALVE_FAULT naming the driver that did not,
  VALVE_TIMEOUT if its status is not valid).
- RUNNING: the control law drives the spools.
- SAFE: the run is over (scenario finished or stop requested): spool 0, valves disabled.
- FAULT: an input failed its checks (or E-stop); spool 0, valves disabled, latched until an
  explicit reset with the cause gone (no fault found in that cycle, every sensor valid),
  then back to WAIT_SENSORS.

The valves are driven to the safe state (setpoint 0, disabled) in every state but READY and
RUNNING; see `outputs_enabled`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Mode(IntEnum):
    """Controller states; values match the ``State`` value table of ``CTRL_HEARTBEAT``."""

    INIT = 0
    WAIT_SENSORS = 1
    READY = 2
    RUNNING = 3
    SAFE = 4
    FAULT = 5


class Fault(IntEnum):
    """Latched fault causes; values match the ``FaultCode`` table of ``CTRL_HEARTBEAT``.

    The detailed reason (which message, which check) goes to the event log; the code says
    the class of fault.
    """

    NONE = 0
    SENSOR_TIMEOUT = 1
    SENSOR_INVALID = 2
    VALVE_TIMEOUT = 3
    VALVE_FAULT = 4
    ESTOP = 5
    TRACKING_ERROR = 6
    STROKE_LIMIT = 7
    PRESSURE_LIMIT = 8
    CYCLE_OVERRUN = 9
    INTERNAL = 10
    BUS_ERROR = 11
    FORCE_LIMIT = 12


@dataclass(frozen=True, slots=True)
class Inputs:
    """What the state machine looks at each cycle.

    ``fault`` is the first fault detected this cycle (`Fault.NONE` if none); ``sensors_valid``
    and ``valves_enabled`` are the parsers' debounced validity and the valves' reported state;
    ``valves_ready``: every valve driver heard and DISABLED with no fault code (what READY's
    enable commands need: a driver in SAFE or FAULT leaves it only on a disable command);
    ``runaway``: a driver still reports ENABLED `timeouts.enable_timeout` after the disable
    commands began (``fault`` is then VALVE_FAULT): it latches from any state, like the
    E-stop.
    """

    sensors_valid: bool
    valves_enabled: bool
    fault: Fault = Fault.NONE
    finished: bool = False
    reset: bool = False
    valves_ready: bool = True
    runaway: bool = False


def transition(mode: Mode, latched: Fault, inputs: Inputs) -> tuple[Mode, Fault]:
    """Next ``(mode, latched fault)`` from the current ones and this cycle's inputs."""
    if mode is Mode.FAULT:
        # a reset with the cause gone: no fault found now and every sensor (the E-stop panel's
        # frames included) valid; refused otherwise, not kept for later
        if inputs.reset and inputs.fault is Fault.NONE and inputs.sensors_valid:
            return Mode.WAIT_SENSORS, Fault.NONE
        return Mode.FAULT, latched
    if inputs.fault is not Fault.NONE and mode in (Mode.READY, Mode.RUNNING):
        return Mode.FAULT, inputs.fault
    if inputs.fault is Fault.ESTOP:
        return Mode.FAULT, Fault.ESTOP
    if inputs.runaway and mode is not Mode.INIT:  # a driver ignoring the disable commands
        return Mode.FAULT, Fault.VALVE_FAULT
    if mode is Mode.INIT:
        return Mode.WAIT_SENSORS, Fault.NONE
    if mode is Mode.WAIT_SENSORS:
        if inputs.finished:  # never started: the run's time (and start-up allowance) is up
            return Mode.SAFE, Fault.NONE
        ready = inputs.sensors_valid and inputs.valves_ready
        return (Mode.READY if ready else Mode.WAIT_SENSORS), Fault.NONE
    if mode is Mode.READY:
        if inputs.finished:
            return Mode.SAFE, Fault.NONE
        return (Mode.RUNNING if inputs.valves_enabled else Mode.READY), Fault.NONE
    if mode is Mode.RUNNING:
        return (Mode.SAFE if inputs.finished else Mode.RUNNING), Fault.NONE
    return Mode.SAFE, Fault.NONE


_OUTPUTS_ENABLED = frozenset((Mode.READY, Mode.RUNNING))


def outputs_enabled(mode: Mode) -> bool:
    """True when the valves may be enabled (READY: at spool 0; RUNNING: control law)."""
    return mode in _OUTPUTS_ENABLED
