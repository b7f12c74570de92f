"""``loop.start = "operator"``: a run starts on a press of the reset button, not by itself.

A controller started at boot, after a power restore or by a remote `systemctl start` went
READY -> RUNNING as soon as every device was valid, moving the rig with no one at it.
"""

from __future__ import annotations

import pytest

from controller.states import Fault, Mode
from hil.nodeconfig import with_changes
from hil.runtime.recorder import MemoryRecorder
from tests.controller import test_reset

OPERATOR = with_changes(test_reset.CFG, loop={"start": "operator"})  # any start position


def _run(panel: test_reset.Panel, steps: int, faults: list[str] | None = None):  # type: ignore[no-untyped-def]
    rec = MemoryRecorder()
    old = test_reset.CFG
    test_reset.CFG = OPERATOR  # the pair of test_reset, with the operator's start
    try:
        mode, fault, modes, runs = test_reset._run(panel, steps, faults, rec=rec)
    finally:
        test_reset.CFG = old
    said = [(round(e[0] / 1e9, 3), e[1], e[3]) for e in rec.events if e[2] == "start"]
    return mode, fault, modes, runs, said


def _every_100ms(values: test_reset.Panel) -> test_reset.Panel:
    return lambda k: values(k) if k % 50 == 0 else None


def test_nothing_starts_without_a_press() -> None:
    mode, fault, modes, runs, said = _run(_every_100ms(lambda k: 0), 400)
    assert (mode, fault, runs) == (Mode.WAIT_SENSORS, Fault.NONE, 0), modes
    assert said == [
        (0.022, "INFO", "every device valid: waiting for the operator's start (a CTRL_RESET press)")
    ]


def test_a_press_starts_the_run_and_only_that_run() -> None:
    """Pressed at 0.6 s (the 0s before it: the released button) -> READY, RUNNING at once."""
    mode, fault, modes, runs, said = _run(_every_100ms(lambda k: int(k == 300)), 600)
    assert (mode, fault, runs) == (Mode.RUNNING, Fault.NONE, 1), modes
    assert said[-1] == (0.6, "INFO", "started by the operator (CTRL_RESET press)")


def test_a_press_before_every_device_is_valid_is_refused_not_kept() -> None:
    """Released (0) for 3 frames, pressed at 6 ms and held: the press comes before the
    devices are valid (22 ms); refused, and the held button never starts the run."""
    mode, _, modes, runs, said = _run(lambda k: 0 if k < 3 else 1, 400)
    assert (mode, runs) == (Mode.WAIT_SENSORS, 0), modes
    assert said[0][:2] == (0.006, "WARNING") and said[0][2].startswith("start refused: "), said
    assert said[1:] == [
        (0.022, "INFO", "every device valid: waiting for the operator's start (a CTRL_RESET press)")
    ]


def test_after_a_reset_the_reset_press_is_the_start() -> None:
    """E-stop at 0.8-0.9 s; the reset press at 1.2 s starts the run again (no second press)."""
    press = {300, 600}
    mode, fault, modes, runs, _ = _run(
        _every_100ms(lambda k: int(k in press)), 900, ["estop@0.8-0.9"]
    )
    assert (mode, fault, runs) == (Mode.RUNNING, Fault.NONE, 2), modes


def test_waiting_for_the_press_has_no_deadline(monkeypatch: pytest.MonkeyPatch) -> None:
    """The node ended `duration + 10 s` after its own start however long the operator took:
    with a 1 s scenario, a press at 12 s found it gone ("never RUNNING"). While every device
    is valid it waits; the press (here at 1.5 s of a 0.2 s allowance) starts the run."""
    monkeypatch.setattr("controller.node.STARTUP_ALLOWANCE_S", 0.2)
    old = test_reset.load_scenario
    monkeypatch.setattr(test_reset, "load_scenario", lambda name, n, duration: old(name, n, 0.1))
    mode, _, modes, runs, said = _run(_every_100ms(lambda k: int(k == 750)), 800)
    assert runs == 1 and "RUNNING" in modes and mode is Mode.RUNNING, (modes, said)


def test_a_reset_press_grant_is_withdrawn_if_a_device_fails_before_ready() -> None:
    """The reset press at 1.0 s counted as the start; POS_1 then failed (CRC, 1.002-3.0 s)
    and the rig enabled at 3.0 s, 2 s after the only press. Now withdrawn, and said."""
    mode, _, modes, runs, said = _run(
        _every_100ms(lambda k: int(k in (150, 500))), 1700, ["estop@0.5-0.7", "crc:POS_1@1.002-3.0"]
    )
    assert runs == 1 and modes.count("READY") == 1, modes  # only the first run
    assert mode is Mode.WAIT_SENSORS
    assert any(
        level == "WARNING" and text.startswith("start withdrawn: POS_1: ")
        for _, level, text in said
    ), said


def test_the_start_press_is_refused_while_a_measurement_is_over_its_limit() -> None:
    """A pressure over its limit from 0.12 s: 'every device valid' was said and the press
    at 1.0 s went READY -> FAULT in one cycle; now refused, naming the reading."""
    mode, _, modes, runs, said = _run(
        _every_100ms(lambda k: int(k == 500)), 600, ["drift:PRES_2.P1=1e9@0.1"]
    )
    assert (mode, runs) == (Mode.WAIT_SENSORS, 0) and "READY" not in modes, modes
    refused = [text for _, level, text in said if level == "WARNING"]
    assert len(refused) == 1 and refused[0].startswith("start refused: leg 2: p1 "), said


def test_the_emulator_waits_as_long_as_the_controller(monkeypatch: pytest.MonkeyPatch) -> None:
    """The emulator kept its own deadline (duration + allowance): a late press found it gone.
    While the controller's heartbeat says WAIT_SENSORS, it waits too."""
    from controller.node import ControllerNode
    from hil.can.membus import MemoryNetwork
    from hil.runtime.loop import close_all
    from hil.scenario import load_scenario
    from hil.session import design, memory_buses
    from plant_emulator.node import EmulatorNode
    from tests.controller.test_node import RIG, _step

    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 0.1)
    emu = EmulatorNode(RIG, OPERATOR, scenario, memory_buses(net, "emulator"))
    emu.allowance_steps = 50  # its deadline at 0.3 s (the controller waits for the press)
    emu.end_step = emu.n_steps + emu.allowance_steps
    ctl = ControllerNode(
        RIG, OPERATOR, scenario, memory_buses(net, "controller"), design(OPERATOR, RIG)
    )
    try:
        for k in range(500):
            _step(k, emu, ctl)
        assert not emu.finished() and ctl.mode is Mode.WAIT_SENSORS
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
