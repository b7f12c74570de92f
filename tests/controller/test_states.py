"""Tests of the controller's operating state machine."""

from __future__ import annotations

from controller.states import Fault, Inputs, Mode, outputs_enabled, transition

OK = Inputs(sensors_valid=True, valves_enabled=True)


def run(mode: Mode, *inputs: Inputs) -> tuple[Mode, Fault]:
    fault = Fault.NONE
    for i in inputs:
        mode, fault = transition(mode, fault, i)
    return mode, fault


def test_start_up_sequence_needs_sensors_then_valves() -> None:
    no_sensors = Inputs(sensors_valid=False, valves_enabled=False, fault=Fault.SENSOR_TIMEOUT)
    assert run(Mode.INIT, no_sensors) == (Mode.WAIT_SENSORS, Fault.NONE)
    assert run(Mode.INIT, no_sensors, no_sensors) == (Mode.WAIT_SENSORS, Fault.NONE)
    sensors = Inputs(sensors_valid=True, valves_enabled=False)
    assert run(Mode.INIT, no_sensors, sensors) == (Mode.READY, Fault.NONE)
    assert run(Mode.INIT, no_sensors, sensors, sensors) == (Mode.READY, Fault.NONE)
    assert run(Mode.INIT, no_sensors, sensors, OK) == (Mode.RUNNING, Fault.NONE)


def test_a_run_whose_sensors_never_come_ends_safe() -> None:
    """WAIT_SENSORS past the run's time (duration + start-up allowance): SAFE, so a node
    with a silent rig ends instead of waiting forever."""
    silent = Inputs(sensors_valid=False, valves_enabled=False, fault=Fault.SENSOR_TIMEOUT)
    over = Inputs(sensors_valid=False, valves_enabled=False, finished=True)
    assert run(Mode.INIT, silent, silent, over) == (Mode.SAFE, Fault.NONE)


def test_fault_latches_until_reset_with_cause_cleared() -> None:
    bad = Inputs(sensors_valid=False, valves_enabled=True, fault=Fault.SENSOR_INVALID)
    mode, fault = run(Mode.RUNNING, bad)
    assert (mode, fault) == (Mode.FAULT, Fault.SENSOR_INVALID)
    mode, fault = transition(mode, fault, OK)  # cause gone, but no reset
    assert (mode, fault) == (Mode.FAULT, Fault.SENSOR_INVALID)
    reset_with_cause = Inputs(True, True, fault=Fault.SENSOR_INVALID, reset=True)
    mode, fault = transition(mode, fault, reset_with_cause)
    assert mode is Mode.FAULT
    mode, fault = transition(mode, fault, Inputs(True, True, reset=True))
    assert (mode, fault) == (Mode.WAIT_SENSORS, Fault.NONE)


def test_estop_latches_from_any_state() -> None:
    estop = Inputs(sensors_valid=True, valves_enabled=True, fault=Fault.ESTOP)
    for mode in Mode:
        assert transition(mode, Fault.NONE, estop)[0] is Mode.FAULT


def test_finished_goes_safe_and_outputs() -> None:
    done = Inputs(sensors_valid=True, valves_enabled=True, finished=True)
    assert run(Mode.RUNNING, done) == (Mode.SAFE, Fault.NONE)
    assert run(Mode.SAFE, OK) == (Mode.SAFE, Fault.NONE)
    assert [m for m in Mode if outputs_enabled(m)] == [Mode.READY, Mode.RUNNING]
