"""``limits.start_tolerance``: RUNNING begins only with every leg near where the scenario
starts it.

RUNNING's first tick is the scenario at tau = 0, and so is the first tick after a reset,
wherever the fault left the legs: a leg 1 m away from y_ref(0) saw a 1 m step of its
reference, driven at full spool. The start now waits (auto) or is refused (operator) with the
leg, where it stands and where the scenario starts it.
"""

from __future__ import annotations

import pytest

from controller.states import Fault, Mode
from hil.nodeconfig import NodeConfig, with_changes
from hil.runtime.recorder import MemoryRecorder
from hil.scenario import load_scenario
from tests.controller import test_reset
from tests.controller.test_node import CFG, RIG

Y0 = [float(leg.reference.value(0.0)) for leg in load_scenario("paper", RIG.n_legs, 30.0).legs]


def _run(  # type: ignore[no-untyped-def]
    panel: test_reset.Panel, steps: int, faults: list[str], cfg: NodeConfig = CFG
):
    """The pair of test_reset with ``cfg`` (default start tolerance); returns the final mode,
    fault, modes entered, runs begun and the ``start`` and ``state`` events."""
    rec = MemoryRecorder()
    old = test_reset.CFG
    test_reset.CFG = cfg
    try:
        mode, fault, modes, runs = test_reset._run(panel, steps, faults, rec=rec)
    finally:
        test_reset.CFG = old
    said = [(round(e[0] / 1e9, 3), e[1], e[3]) for e in rec.events if e[2] == "start"]
    states = [(round(e[0] / 1e9, 3), e[3]) for e in rec.events if e[2] == "state"]
    return mode, fault, modes, runs, said, states


def _held(leg: int, y: float) -> str:
    return (
        f"POS_{leg}: leg {leg} at {y:.4f} m, the scenario starts it at {Y0[leg - 1]:.4f} m "
        "(limits.start_tolerance 10 mm)"
    )


def test_a_leg_away_from_the_start_holds_the_start_and_says_so_once() -> None:
    mode, fault, modes, runs, said, _ = _run(lambda k: None, 300, ["offset:POS_2.Position=0.05"])
    assert (mode, fault, runs) == (Mode.WAIT_SENSORS, Fault.NONE, 0), modes
    assert said == [(0.022, "WARNING", f"start held: {_held(2, Y0[1] + 0.05)}")]


def test_a_leg_within_the_tolerance_starts() -> None:
    mode, fault, modes, runs, said, _ = _run(lambda k: None, 300, ["offset:POS_2.Position=0.009"])
    assert (mode, fault, runs) == (Mode.RUNNING, Fault.NONE, 1), modes
    assert said == []


def test_the_start_follows_once_the_leg_is_at_the_start() -> None:
    """The leg reads 5 cm off until 0.3 s: READY only then."""
    mode, _, modes, runs, _, states = _run(
        lambda k: None, 300, ["offset:POS_3.Position=-0.05@0-0.3"]
    )
    assert (mode, runs) == (Mode.RUNNING, 1), modes
    ready = [t for t, text in states if text == "WAIT_SENSORS -> READY"]
    assert ready and ready[0] >= 0.3, states


def test_an_operators_press_is_refused_while_a_leg_is_away() -> None:
    operator = with_changes(CFG, loop={"start": "operator"})
    press = test_reset._every_100ms(lambda k: int(k == 300))  # after three valid 0s
    mode, _, modes, runs, said, _ = _run(press, 400, ["offset:POS_1.Position=0.2"], operator)
    assert (mode, runs) == (Mode.WAIT_SENSORS, 0), modes
    assert said[0] == (0.022, "WARNING", f"start held: {_held(1, Y0[0] + 0.2)}")
    assert [e[:2] for e in said[1:]] == [(0.6, "WARNING")], said  # the leg sags meanwhile
    assert said[1][2].startswith("start refused: POS_1: leg 1 at 0.19"), said


@pytest.mark.parametrize("start", ["auto", "operator"])
def test_a_reset_is_refused_while_a_leg_is_away_from_the_start(start: str) -> None:
    """E-stop at 0.5-0.7 s; from 1.0 s leg 1 reads 0.3 m off (it stands elsewhere now); a
    valid press at 1.4 s: the restart would begin at tau = 0 with a 0.3 m step. Refused,
    naming the leg (a reset accepted and the start only held would start the rig by itself
    once the leg came back, with no one's press)."""
    panel = test_reset._every_100ms(lambda k: 0 if 600 <= k < 700 else 1)
    faults = ["estop@0.5-0.7", "offset:POS_1.Position=0.3@1.0"]
    cfg = with_changes(CFG, loop={"start": start})
    rec = MemoryRecorder()
    old = test_reset.CFG
    test_reset.CFG = cfg
    try:
        mode, fault, modes, runs = test_reset._run(panel, 900, faults, rec=rec)
    finally:
        test_reset.CFG = old
    # operator: no press before the E-stop, so no run; the reset press would have been its start
    assert (mode, fault, runs) == (Mode.FAULT, Fault.ESTOP, int(start == "auto")), modes
    refused = [
        (round(e[0] / 1e9, 3), e[3])
        for e in rec.events
        if e[2] == "reset" and e[3].startswith("reset refused")
    ]
    assert [t for t, _ in refused] == [1.4], refused
    assert refused[0][1].startswith("reset refused: POS_1: leg 1 at 0.29"), refused
    assert refused[0][1].endswith(
        "the scenario starts it at 0.0000 m (limits.start_tolerance 10 mm)"
    )


def test_a_leg_that_moves_away_during_ready_is_a_fault() -> None:
    """READY at 22 ms (valves asked to enable at spool 0), RUNNING due at 24 ms: leg 4 reads
    5 cm off from 23 ms. RUNNING would begin the scenario with that step: TRACKING_ERROR."""
    mode, fault, modes, runs, _, states = _run(
        lambda k: None, 100, ["offset:POS_4.Position=0.05@0.023"]
    )
    assert (mode, fault, runs) == (Mode.FAULT, Fault.TRACKING_ERROR, 0), modes
    assert modes == ["WAIT_SENSORS", "READY", "FAULT"]
    assert states[-1][1].startswith("READY -> FAULT (TRACKING_ERROR: POS_4: leg 4 at 0.05"), states


def test_the_task_space_start_is_the_inverse_kinematics_at_tau_zero() -> None:
    """For `tilt` the start is the legs' strokes at the reference pose of tau = 0: level, where
    the coupled platform rests (before session 11: 3 deg pitch, +-62 mm)."""
    from controller.node import ControllerNode
    from hil.can.membus import MemoryNetwork
    from hil.runtime.loop import close_all
    from hil.session import design, memory_buses

    scenario = load_scenario("tilt", RIG.n_legs, 2.0)
    buses = memory_buses(MemoryNetwork(), "controller")
    try:
        ctl = ControllerNode(RIG, CFG, scenario, buses, design(CFG, RIG, scenario))
    finally:
        close_all(buses.values())
    assert ctl.targets is not None
    assert ctl._y_start == [float(y) for y in ctl.targets.targets.strokes(0.0)]
    assert max(map(abs, ctl._y_start)) < 1e-12
