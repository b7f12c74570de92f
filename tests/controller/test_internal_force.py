"""``limits.internal_force_max``: the legs of the platform pushing against each other.

On the 4-SPS/S platform, equal strokes on the four legs (a leg-space scenario such as
``paper``) are pure internal force: the platform does not move and the legs push against
each other up to the cylinders' stall force (267 kN in the coupled emulator), loading the
structure and the passive leg, and nothing saw it: the run ended SAFE. Now FORCE_LIMIT.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from controller.node import ControllerNode
from controller.states import Fault, Mode
from hil.can.membus import MemoryNetwork
from hil.config import RigParams
from hil.errors import ConfigError
from hil.nodeconfig import NodeConfig, with_changes
from hil.runtime.loop import close_all
from hil.scenario import load_scenario
from hil.session import design, memory_buses
from plant_emulator.faults import FaultPlan
from plant_emulator.node import EmulatorNode
from tests.controller.test_node import CFG, RIG, _step


def _pair(
    cfg: NodeConfig,
    name: str,
    steps: int,
    faults: list[str] | None = None,
    rig: RigParams = RIG,
) -> ControllerNode:
    """The pair in lockstep for ``steps`` cycles or to the first FAULT."""
    net = MemoryNetwork()
    scenario = load_scenario(name, rig.n_legs, 10.0)
    plan = FaultPlan.parse(faults or [])
    emu = EmulatorNode(rig, cfg, scenario, memory_buses(net, "emulator"), None, plan)
    ctl = ControllerNode(rig, cfg, scenario, memory_buses(net, "controller"), design(cfg, rig))
    try:
        for k in range(steps):
            _step(k, emu, ctl)
            if ctl.mode is Mode.FAULT:
                break
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
    return ctl


def test_a_leg_space_scenario_on_the_platform_is_a_force_limit() -> None:
    ctl = _pair(with_changes(CFG, plant="coupled"), "paper", 1500)  # 3 s
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.FORCE_LIMIT), ctl.transitions
    t_fault = ctl.transitions[-1][0]
    assert 1.0 < t_fault < 2.5, ctl.transitions  # 1.85 s: the force builds up over the run
    assert ctl.fault_detail.startswith("internal force 10")
    assert ctl.internal_force_max_n > 100e3  # the summary's
    assert ctl.fault_detail.endswith(
        "kN (the legs pushing against each other, n . F at level) over "
        "limits.internal_force_max 100 kN"
    )


def test_the_check_is_off_at_zero() -> None:
    cfg = with_changes(CFG, plant="coupled", limits={"internal_force_max": 0.0})
    ctl = _pair(cfg, "paper", 1500)
    assert (ctl.mode, ctl.fault) == (Mode.RUNNING, Fault.NONE)
    assert ctl.internal_force_max_n == 0.0  # not computed when off


def test_the_force_is_n_dot_f_of_the_cylinders_at_level() -> None:
    """n = (1, 1, 1, 1) / 2 at level: four equal leg forces A6 p1 - A7 p2 give twice one."""
    net = MemoryNetwork()
    scenario = load_scenario("paper", RIG.n_legs, 1.0)
    buses = memory_buses(net, "controller")
    try:
        ctl = ControllerNode(RIG, CFG, scenario, buses, design(CFG, RIG))
    finally:
        close_all(buses.values())
    a6, a7 = RIG.cylinder.A6, RIG.cylinder.A7
    p2 = 1e6
    p1_at_limit = (100e3 / 2 + a7 * p2) / a6  # n . F = 2 (A6 p1 - A7 p2) = 100 kN
    ctl._p2 = [p2] * 4
    ctl._p1 = [p1_at_limit * (1 - 1e-9)] * 4
    assert ctl._internal_force_over() == ""
    ctl._p1 = [p1_at_limit * (1 + 1e-9)] * 4
    assert ctl._internal_force_over().startswith("internal force 100.0 kN")
    ctl._p1 = [p1_at_limit * 1.01, 0.0, p1_at_limit, p1_at_limit]  # one leg pulling less
    assert ctl._internal_force_over() == ""


def test_one_failed_transducer_stays_a_pressure_limit() -> None:
    """A reading of 40 MPa on one chamber alone gives 132 kN of n . F: the check waits for
    the pressures to be within their limits, so the supervisor names the reading."""
    ctl = _pair(CFG, "paper", 300, ["offset:PRES_1.P1=40000000@0.5"])
    assert (ctl.mode, ctl.fault) == (Mode.FAULT, Fault.PRESSURE_LIMIT), ctl.fault_detail


def test_a_start_and_a_reset_wait_under_a_share_of_the_limit() -> None:
    """0.8 x the limit to start or reset, so READY does not fault again at once."""
    net = MemoryNetwork()
    buses = memory_buses(net, "controller")
    try:
        ctl = ControllerNode(
            RIG, CFG, load_scenario("paper", RIG.n_legs, 1.0), buses, design(CFG, RIG)
        )
    finally:
        close_all(buses.values())
    ctl._p1, ctl._p2 = [90e3 / 2 / RIG.cylinder.A6] * 4, [0.0] * 4  # n . F = 90 kN
    assert ctl._internal_force_over() == ""
    assert ctl._internal_force_over(0.8) == (
        "internal force 90.0 kN (the legs pushing against each other, n . F at level) over "
        "0.8 x limits.internal_force_max 80 kN"
    )


def test_a_rig_of_other_than_four_legs_has_no_such_check() -> None:
    """Two legs: no internal direction (a traceback in READY's first cycle before)."""
    ctl = _pair(CFG, "paper", 100, rig=replace(RIG, n_legs=2))
    assert (ctl.mode, ctl.fault) == (Mode.RUNNING, Fault.NONE)


def test_a_preload_over_the_limit_is_refused_at_start_up() -> None:
    scenario = load_scenario("tilt", RIG.n_legs, 2.0)
    assert scenario.task is not None
    heavy = replace(scenario, task=replace(scenario.task, preload_n=150e3))
    buses = memory_buses(MemoryNetwork(), "controller")
    try:
        with pytest.raises(ConfigError, match=r"^limits.internal_force_max: 100 kN is below"):
            ControllerNode(RIG, CFG, heavy, buses, design(CFG, RIG, heavy))
    finally:
        close_all(buses.values())
