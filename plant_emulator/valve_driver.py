"""Behaviour of one servo-valve driver electronics (CiA 408 style), as the emulator plays it.

A pure state machine per valve::

    INIT -> DISABLED <-> ENABLED
               ^  ^         |  |  no valid command for the watchdog time
               |  |         |  v
               |  +---------|-- FAULT (CMD_TIMEOUT): spool nulled; left only by a valid
               |            |    command with Enable = 0 (the controller acknowledges)
               |            v  E-stop pressed or its frame lost (ESTOP), or the controller's
               +----------- SAFE  heartbeat lost (HEARTBEAT_LOST): spool nulled; left once the
                                  cause is gone, by a valid command with Enable = 0

The rig bus DBC's rules (``CTRL_HEARTBEAT``: "the valve drivers go SAFE when it is lost";
``ESTOP``: "every node goes SAFE on STOP or when this frame is lost"). While such a cause is
present a driver in DISABLED does not enable (a command with Enable = 1 leaves it DISABLED)
and reports the cause as its ``FaultCode``, so before the panel's and the controller's first
valid frames nothing can be enabled, and the status says why. A FAULT keeps
its own cause (the first cause stays, as in the controller).

The spool target is the commanded setpoint only in ENABLED with mode SPOOL_POSITION; in every
other case it is the safe position 0 (hydraulic null: the cylinder holds). Commands that failed
their checks never reach this machine (the parser drops them), so to the driver they are the
same as missing ones: the watchdog catches both.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class ValveState(IntEnum):
    """``State`` value table of ``VALVE_STATUS_i``."""

    INIT = 0
    DISABLED = 1
    ENABLED = 2
    FAULT = 3
    SAFE = 4


class ValveFault(IntEnum):
    """``FaultCode`` value table of ``VALVE_STATUS_i``."""

    NONE = 0
    CMD_TIMEOUT = 1
    CMD_E2E = 2
    SPOOL_FOLLOWING = 3
    SUPPLY_LOW = 4
    OVERTEMP = 5
    HEARTBEAT_LOST = 6
    ESTOP = 7
    INTERNAL = 8


class ValveMode(IntEnum):
    """``Mode`` value table of ``VALVE_CMD_i``."""

    DISABLED = 0
    SPOOL_POSITION = 1
    HOLD = 2


# the members driver_step compares with, bound once (a class attribute lookup on an enum
# costs ~10x a global's, and it runs for every valve every cycle)
_INIT, _DISABLED, _ENABLED, _FAULT, _SAFE = (
    ValveState.INIT,
    ValveState.DISABLED,
    ValveState.ENABLED,
    ValveState.FAULT,
    ValveState.SAFE,
)
_NO_FAULT, _CMD_TIMEOUT = ValveFault.NONE, ValveFault.CMD_TIMEOUT
_MODE_DISABLED, _SPOOL_POSITION = ValveMode.DISABLED, ValveMode.SPOOL_POSITION

# ValveCommand and DriverState are values: nothing modifies one after it is built (driver_step
# returns a new state). They are not frozen only because the emulator builds 8 of them per
# 2 ms cycle and a frozen dataclass's __init__ costs ~3x a plain one (object.__setattr__).


@dataclass(slots=True)
class ValveCommand:
    """A command frame that passed every check (physical values); not modified once built."""

    setpoint: float
    enable: bool
    mode: ValveMode


@dataclass(slots=True)
class DriverState:
    """State of one valve driver; ``last_cmd_ns`` is when the last valid command arrived.

    Not modified once built: `driver_step` returns a new one.
    """

    state: ValveState = ValveState.INIT
    fault: ValveFault = ValveFault.NONE
    last_cmd_ns: int | None = None
    setpoint: float = 0.0


def driver_step(
    s: DriverState,
    cmd: ValveCommand | None,
    t_ns: int,
    watchdog_ns: int,
    stop: ValveFault = _NO_FAULT,
) -> tuple[DriverState, float]:
    """Advance one valve driver to time ``t_ns``; returns ``(new state, spool target)``.

    Parameters
    ----------
    s : DriverState
        State after the previous step.
    cmd : ValveCommand or None
        The newest valid command received since the previous step, if any.
    t_ns : int
        Time of this step, ns.
    watchdog_ns : int
        A driver in ENABLED without a valid command for longer than this goes to FAULT.
    stop : ValveFault
        What the driver sees of the rig's stop chain at ``t_ns``: ``ESTOP`` (the E-stop
        pressed, or its frame not valid), ``HEARTBEAT_LOST`` (no valid controller heartbeat
        within its timeout), or ``NONE``. Anything but NONE sends an ENABLED driver to SAFE
        and keeps a DISABLED (reporting it as its fault code) or SAFE one from enabling.
    """
    last = s.last_cmd_ns if cmd is None else t_ns
    state = s.state
    if state is _INIT:
        return DriverState(_DISABLED, _NO_FAULT, last), 0.0
    if state is _FAULT:
        if cmd is not None and not cmd.enable:
            return DriverState(_DISABLED, _NO_FAULT, last), 0.0
        return DriverState(_FAULT, s.fault, last), 0.0
    if state is _ENABLED and (last is None or t_ns - last > watchdog_ns):
        return DriverState(_FAULT, _CMD_TIMEOUT, last), 0.0
    if stop is not _NO_FAULT:
        if state is _ENABLED:
            return DriverState(_SAFE, stop, last), 0.0
        if state is _SAFE:  # its first cause stays
            return DriverState(_SAFE, s.fault, last), 0.0
        return DriverState(_DISABLED, stop, last), 0.0  # DISABLED, and the code says why
    if state is _SAFE:
        if cmd is not None and not cmd.enable:
            return DriverState(_DISABLED, _NO_FAULT, last), 0.0
        return DriverState(_SAFE, s.fault, last), 0.0
    if cmd is None:
        target = s.setpoint if state is _ENABLED else 0.0
        return DriverState(state, _NO_FAULT, last, target), target
    if not cmd.enable or cmd.mode is _MODE_DISABLED:
        return DriverState(_DISABLED, _NO_FAULT, last), 0.0
    target = cmd.setpoint if cmd.mode is _SPOOL_POSITION else 0.0
    return DriverState(_ENABLED, _NO_FAULT, last, target), target
