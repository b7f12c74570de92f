"""Tests of the emulated servo-valve driver: enable handling, the command watchdog, and the
SAFE rules (E-stop, heartbeat lost)."""

from __future__ import annotations

from dataclasses import replace

from hil.can.database import load_bus
from plant_emulator.valve_driver import (
    DriverState,
    ValveCommand,
    ValveFault,
    ValveMode,
    ValveState,
    driver_step,
)

MS = 1_000_000
WD = 10 * MS
RUN = ValveCommand(setpoint=1.5e-3, enable=True, mode=ValveMode.SPOOL_POSITION)


def enabled_at(t_ns: int) -> DriverState:
    s, _ = driver_step(DriverState(), None, 0, WD)
    s, target = driver_step(s, RUN, t_ns, WD)
    assert s.state is ValveState.ENABLED
    assert target == RUN.setpoint
    return s


def test_init_goes_disabled_with_null_spool() -> None:
    s, target = driver_step(DriverState(), RUN, 0, WD)
    assert s.state is ValveState.DISABLED
    assert target == 0.0


def test_setpoint_is_held_between_commands_within_watchdog() -> None:
    s = enabled_at(0)
    s, target = driver_step(s, None, WD, WD)
    assert (s.state, target) == (ValveState.ENABLED, RUN.setpoint)


def test_watchdog_nulls_spool_and_latches() -> None:
    s = enabled_at(0)
    s, target = driver_step(s, None, WD + 1, WD)
    assert (s.state, s.fault, target) == (ValveState.FAULT, ValveFault.CMD_TIMEOUT, 0.0)
    s, target = driver_step(s, RUN, WD + 2 * MS, WD)  # enable alone does not clear it
    assert (s.state, target) == (ValveState.FAULT, 0.0)
    ack = ValveCommand(0.0, enable=False, mode=ValveMode.DISABLED)
    s, target = driver_step(s, ack, WD + 4 * MS, WD)
    assert (s.state, s.fault, target) == (ValveState.DISABLED, ValveFault.NONE, 0.0)


def test_disable_and_hold_null_the_spool() -> None:
    s = enabled_at(0)
    hold = ValveCommand(2e-3, enable=True, mode=ValveMode.HOLD)
    s2, target = driver_step(s, hold, MS, WD)
    assert (s2.state, target) == (ValveState.ENABLED, 0.0)
    off = ValveCommand(2e-3, enable=False, mode=ValveMode.SPOOL_POSITION)
    s3, target = driver_step(s, off, MS, WD)
    assert (s3.state, target) == (ValveState.DISABLED, 0.0)


def test_driver_step_leaves_its_inputs_as_they_were() -> None:
    """States and commands are values (not frozen, for speed): a step builds a new state."""
    ack = ValveCommand(0.0, enable=False, mode=ValveMode.DISABLED)
    # INIT -> DISABLED -> ENABLED -> ENABLED -> FAULT -> FAULT -> DISABLED
    steps = [(0, None), (MS, RUN), (2 * MS, None), (WD + 3 * MS, None), (WD + 4 * MS, RUN)]
    s = DriverState()
    for t_ns, cmd in [*steps, (WD + 5 * MS, ack)]:
        s_copy, cmd_copy = replace(s), None if cmd is None else replace(cmd)
        new, _ = driver_step(s, cmd, t_ns, WD)
        assert new is not s
        assert s == s_copy and cmd == cmd_copy
        s = new
    assert s.state is ValveState.DISABLED


ACK = ValveCommand(0.0, enable=False, mode=ValveMode.DISABLED)


def test_a_stop_cause_sends_an_enabled_driver_safe_and_blocks_enabling() -> None:
    for cause in (ValveFault.ESTOP, ValveFault.HEARTBEAT_LOST):
        s = enabled_at(0)
        s, target = driver_step(s, RUN, MS, WD, cause)
        assert (s.state, s.fault, target) == (ValveState.SAFE, cause, 0.0)
        s, target = driver_step(s, RUN, 2 * MS, WD, cause)  # enable while it lasts: SAFE
        assert (s.state, s.fault, target) == (ValveState.SAFE, cause, 0.0)
        s, target = driver_step(s, ACK, 3 * MS, WD, cause)  # ack while it lasts: SAFE
        assert (s.state, target) == (ValveState.SAFE, 0.0)
        s, target = driver_step(s, RUN, 4 * MS, WD)  # gone, but enable is no ack
        assert (s.state, s.fault, target) == (ValveState.SAFE, cause, 0.0)
        s, target = driver_step(s, None, 40 * MS, WD)  # no watchdog in SAFE
        assert (s.state, target) == (ValveState.SAFE, 0.0)
        s, target = driver_step(s, ACK, 41 * MS, WD)
        assert (s.state, s.fault, target) == (ValveState.DISABLED, ValveFault.NONE, 0.0)
        s, target = driver_step(s, RUN, 42 * MS, WD)
        assert (s.state, target) == (ValveState.ENABLED, RUN.setpoint)


def test_a_disabled_driver_does_not_enable_while_a_stop_cause_lasts() -> None:
    s, _ = driver_step(DriverState(), None, 0, WD, ValveFault.ESTOP)  # INIT -> DISABLED
    assert s.state is ValveState.DISABLED
    for k, cause in enumerate([ValveFault.ESTOP] * 3 + [ValveFault.HEARTBEAT_LOST] * 2, 1):
        s, target = driver_step(s, RUN, k * MS, WD, cause)  # blocked: the code says why
        assert (s.state, s.fault, target) == (ValveState.DISABLED, cause, 0.0)
    s, target = driver_step(s, None, 6 * MS, WD)  # the cause is gone: no code
    assert (s.state, s.fault, target) == (ValveState.DISABLED, ValveFault.NONE, 0.0)
    s, target = driver_step(s, RUN, 7 * MS, WD)
    assert (s.state, s.fault, target) == (ValveState.ENABLED, ValveFault.NONE, RUN.setpoint)


def test_the_watchdog_comes_first_and_a_fault_keeps_its_cause() -> None:
    s = enabled_at(0)
    s, _ = driver_step(s, None, WD + 1, WD, ValveFault.ESTOP)  # both: the watchdog's FAULT
    assert (s.state, s.fault) == (ValveState.FAULT, ValveFault.CMD_TIMEOUT)
    s, _ = driver_step(s, RUN, WD + 2 * MS, WD, ValveFault.ESTOP)
    assert (s.state, s.fault) == (ValveState.FAULT, ValveFault.CMD_TIMEOUT)
    s, _ = driver_step(s, ACK, WD + 3 * MS, WD, ValveFault.ESTOP)  # ack: DISABLED
    assert (s.state, s.fault) == (ValveState.DISABLED, ValveFault.NONE)
    s, _ = driver_step(s, RUN, WD + 4 * MS, WD, ValveFault.ESTOP)  # blocked, says why
    assert (s.state, s.fault) == (ValveState.DISABLED, ValveFault.ESTOP)


def test_fault_codes_are_the_dbc_value_table() -> None:
    db = load_bus("valves")
    for name in ("State", "FaultCode"):
        choices = db.get_message_by_name("VALVE_STATUS_1").get_signal_by_name(name).choices
        enum = ValveState if name == "State" else ValveFault
        assert choices is not None
        assert {int(k): str(v) for k, v in choices.items()} == {m.value: m.name for m in enum}
