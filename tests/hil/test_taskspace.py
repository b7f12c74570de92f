"""Task-space scenarios: orientation references, IK leg targets, inverse-dynamics load model,
and the coupled plant over CAN in lockstep."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from controller.law import initial_rows
from controller.redundancy import LegMotion
from hil.config import load_rig
from hil.errors import ConfigError, KinematicsError
from hil.kinematics import Geometry, internal_force, leg_strokes
from hil.nodeconfig import NodeConfig, with_changes
from hil.runtime.recorder import MemoryRecorder
from hil.scenario import load_scenario
from hil.session import _virtual, design, open_node_buses
from hil.taskspace import (
    MOTION_CHUNK,
    AxisSine,
    JerkLimitedStep,
    LegTargets,
    OrientationReference,
    TaskLaw,
    TaskSpace,
    check_reference,
    inverse_dynamics,
    task_controller,
    tilt_task,
)
from plant_emulator.platform import CoupledPlant, PlatformParams

RIG = load_rig()
GEOM = Geometry.from_params(RIG.geometry)


def test_jerk_limited_step_reaches_its_amplitude_with_bounded_jerk() -> None:
    st = JerkLimitedStep(axis=1, amplitude_rad=0.03, start_s=1.0, jerk_rad_s3=0.5)
    T = st.duration_s
    assert pytest.approx((32 * 0.03 / 0.5) ** (1 / 3)) == T
    t = np.linspace(0.0, 1.0 + 1.2 * T, 4001)
    x, v, a = (np.array(col) for col in zip(*(st.derivatives(float(s)) for s in t), strict=True))
    assert x[-1] == pytest.approx(0.03) and v[-1] == 0.0 and a[-1] == 0.0
    assert x[0] == v[0] == a[0] == 0.0  # before the start
    # an array of times gives the same as each time alone
    for col, arr in zip((x, v, a), st.derivatives(t), strict=True):
        np.testing.assert_array_equal(col, arr)
    dt = t[1] - t[0]
    # continuous position, velocity and acceleration; jerk within the limit
    assert np.max(np.abs(np.diff(x))) < 1e-4
    assert np.allclose(np.gradient(x, dt), v, atol=2e-4)
    assert np.allclose(np.gradient(v, dt), a, atol=2e-3)
    assert np.max(np.abs(np.diff(a) / dt)) <= 0.5 * 1.001


def test_leg_targets_follow_the_inverse_kinematics_and_rest_holds_gravity() -> None:
    task = tilt_task()
    tg = LegTargets(task, GEOM, RIG.cylinder.M_a)
    y_ref, _, dF_hat = tg(3.0)
    rpy = task.reference.evaluate(3.0)[0]
    assert np.allclose(y_ref, leg_strokes(GEOM, rpy))
    # dF_hat is the derivative of F_hat
    h = 1e-3
    dF_num = (tg(3.0 + h)[1] - tg(3.0 - h)[1]) / (2 * h)
    assert np.allclose(dF_hat, dF_num, rtol=1e-3, atol=1e-2)
    # at rest the inverse dynamics is the coupled plant's static equilibrium
    still = np.zeros(3)
    F = inverse_dynamics(GEOM, PlatformParams(), still, still, still)
    assert np.allclose(F, CoupledPlant(RIG).leg_forces(), atol=1e-6)
    assert internal_force(GEOM, still, F) == pytest.approx(0.0, abs=1e-9)


def test_inverse_dynamics_produces_the_commanded_acceleration_on_the_plant() -> None:
    p = PlatformParams(gravity_mps2=0.0)
    alpha = np.array([0.02, -0.01, 0.0])
    F = inverse_dynamics(GEOM, p, np.zeros(3), np.zeros(3), alpha)
    Jw = CoupledPlant(RIG, p).jacobian_omega()
    I_b5 = np.diag(p.inertia_b5)
    assert np.allclose(np.linalg.solve(I_b5, Jw.T @ F), alpha)


def test_scenario_file_with_a_task(tmp_path: Path) -> None:
    f = tmp_path / "tiltstep.toml"
    f.write_text(
        'duration = "12 s"\n[task]\nsettle = "4 s"\n'
        'roll = { amplitude = "2 deg", frequency = "0.1 Hz" }\n'
        '[[task.steps]]\naxis = "pitch"\namplitude = "1 deg"\nstart = "2 s"\njerk = "5 deg/s^3"\n'
    )
    s = load_scenario(str(f))
    assert s.task is not None and s.duration_s == 12.0 and s.task.settle_s == 4.0
    assert s.design_frequencies_rad_s() == pytest.approx((2 * math.pi * 0.1,))
    rpy = s.task.reference.evaluate(100.0)[0]
    assert rpy[1] == pytest.approx(math.radians(1.0))
    f.write_text('[task]\n[[task.steps]]\naxis = "heave"\n')
    with pytest.raises(ConfigError, match="axis"):
        load_scenario(str(f))


def test_design_takes_the_scenario_frequency() -> None:
    cfg = NodeConfig()
    paper = design(cfg, RIG, load_scenario("paper"))
    tilt = design(cfg, RIG, load_scenario("tilt"))
    assert np.array_equal(paper.gains.A_d, design(cfg, RIG).gains.A_d)
    assert not np.allclose(paper.gains.A_d, tilt.gains.A_d)


def test_coupled_plant_over_can_reaches_running_and_logs_the_platform() -> None:
    from controller.node import ControllerNode
    from controller.states import Mode
    from plant_emulator.node import EmulatorNode
    from tests.hil.test_session import drive

    base = with_changes(NodeConfig(), loop={"mode": "lockstep"}, plant="coupled")
    cfg = _virtual(base, "test-coupled")
    task = TaskSpace(
        reference=OrientationReference(
            sines=(AxisSine(amplitude_rad=0.01, frequency_hz=0.1), AxisSine(), AxisSine())
        )
    )
    from hil.scenario import task_scenario

    scenario = task_scenario("t", 1.0, task)
    rec = MemoryRecorder()
    emu = EmulatorNode(RIG, base, scenario, open_node_buses(cfg, "emulator"), rec)
    ctl = ControllerNode(
        RIG, base, scenario, open_node_buses(cfg, "controller"), design(base, RIG, scenario), rec
    )
    assert isinstance(emu.plant, CoupledPlant)
    drive(emu, ctl, 100)
    assert ctl.mode is Mode.RUNNING and ctl.rejected == {}
    truth = [r[2] for r in rec.records if r[0] == "/emulator/truth"]
    assert {"rpy_deg", "omega", "leg_force", "internal_force"} <= set(truth[-1])
    states = [r[2] for r in rec.records if r[0] == "/controller/state"]
    assert "rpy_ref_deg" in states[-1] and "rpy_deg" in states[-1]
    summary = ctl.summary()["orientation"]
    assert summary["fk_failures"] == 0 and summary["fk_residual_max_m"] < 1e-6
    assert "platform" in emu.summary()


def test_leg_motion_derivatives_and_task_design() -> None:
    tg = LegTargets(tilt_task(), GEOM, RIG.cylinder.M_a)
    h = 1e-3
    m0, mp, mm = tg.motion(3.0), tg.motion(3.0 + h), tg.motion(3.0 - h)
    assert np.allclose(m0.yd, (mp.y - mm.y) / (2 * h), atol=1e-8)
    assert np.allclose(m0.ydd, (mp.yd - mm.yd) / (2 * h), atol=1e-6)
    assert np.allclose(m0.yddd, (mp.ydd - mm.ydd) / (2 * h), atol=1e-4)
    assert m0.n @ m0.F == pytest.approx(0.0, abs=1e-6)  # preload 0
    # a task scenario takes the naive gains whatever the config's design says
    params = design(NodeConfig(), RIG, load_scenario("tilt"))
    assert params.gains.method == "naive" and not params.predict


def _task_law() -> TaskLaw:
    scenario = load_scenario("tilt")
    params = design(NodeConfig(), RIG, scenario)
    assert scenario.task is not None
    return TaskLaw(scenario.task, GEOM, params, lead_s=0.005)


def _same(a: LegMotion, b: LegMotion) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in LegMotion.__dataclass_fields__)


def test_task_law_reference_rows_depend_on_the_tick_only() -> None:
    """In order (the next chunk computed a part a tick), by jumps (a chunk at once) or as a
    single time, a tick's reference is the same; off the ticks it is computed alone."""
    law_, jumps = _task_law(), _task_law()
    period = law_.period_ns
    n = 3 * MOTION_CHUNK + 7
    rows = [law_.reference(k * period / 1e9) for k in range(n)]
    assert law_.chunks_at_once == 1  # chunk 0, before the loop: the rest came a part a tick
    assert law_.chunks_computed == 5  # chunks 0-3 used, 4 made ahead
    for k in (n - 1, 5, 2 * MOTION_CHUNK, MOTION_CHUNK - 1):
        assert _same(jumps.reference(k * period / 1e9), rows[k])
    assert jumps.chunks_at_once > 1
    for k in (0, MOTION_CHUNK + 3, n - 1):
        single = law_.targets.motion(k * period / 1e9)
        for f in ("y", "F", "M_inv", "M_leg", "n"):
            np.testing.assert_allclose(getattr(single, f), getattr(rows[k], f), rtol=1e-12)
    # a time off the ticks is computed alone: no chunk is computed or replaced for it
    before = (law_.chunks_computed, law_.chunks_at_once)
    off = 0.0123456
    np.testing.assert_allclose(law_.reference(off).y, leg_strokes(GEOM, _rpy(off)), rtol=1e-12)
    assert (law_.chunks_computed, law_.chunks_at_once) == before
    # negative times (a scenario time before RUNNING) are ticks like the others
    neg = [jumps.reference(-k * period / 1e9) for k in (1, MOTION_CHUNK + 1)]
    assert _same(neg[0], _task_law().reference(-period / 1e9))
    assert neg[1].y.shape == (4,)
    with pytest.raises(KinematicsError, match="tau: must be finite"):
        law_.reference(float("nan"))
    with pytest.raises(ValueError, match="read-only"):
        rows[3].y[0] = 1.0  # the rows are views into the chunk: a replay must see the same


def _rpy(t: float) -> np.ndarray:
    return tilt_task().reference.evaluate(t)[0]


def _edge_law(amplitude_deg: float) -> TaskLaw:
    """A roll sine whose peak is ``amplitude_deg`` (the workspace ends at 15 deg)."""
    task = TaskSpace(
        reference=OrientationReference(
            sines=(
                AxisSine(amplitude_rad=math.radians(amplitude_deg), frequency_hz=0.05),
                AxisSine(),
                AxisSine(),
            )
        )
    )
    params = design(NodeConfig(), RIG, load_scenario("tilt"))
    return TaskLaw(task, GEOM, params, lead_s=0.005)


def test_a_chunk_past_the_workspace_does_not_fail_the_ticks_before_it() -> None:
    """Roll 17.1887 deg sin(2 pi 0.05 t) leaves the 15 deg workspace at t = 3.3770 s: every
    tick whose difference points stay inside has its reference, in order and by jumps, and
    the first that does not raises a one-line error with its time."""
    law_ = _edge_law(17.1887)
    period = law_.period_ns
    last_ok = int((3.3770 - 0.002) * 1e9) // period  # tau + 2 h still inside
    rows = [law_.reference_rows(k * period / 1e9) for k in range(last_ok + 1)]
    assert len(rows) == last_ok + 1
    alone = _edge_law(17.1887)
    for k in (last_ok, last_ok - MOTION_CHUNK, 5):
        assert alone.reference_rows(k * period / 1e9) == rows[k]
    rows_a = initial_rows(4, law_.params)
    zero = [0.0] * 4
    with pytest.raises(KinematicsError, match=r"task reference at tau = 3\.3[67]\d s: rpy: roll"):
        for k in range(last_ok + 1, last_ok + 4):
            law_.step_rows(rows_a, zero, zero, [7e6] * 4, [7e6] * 4, k * period / 1e9)


def test_check_reference_refuses_a_reference_outside_the_workspace() -> None:
    law_ = _edge_law(17.1887)
    check_reference(law_.task, GEOM, 3.35, law_.period_ns)  # inside until 3.377 s
    with pytest.raises(ConfigError, match=r"roll = 15\.00\d deg at t = 3\.37\d+ s is outside"):
        check_reference(law_.task, GEOM, 3.6, law_.period_ns)
    scenario = dataclasses.replace(load_scenario("tilt"), task=law_.task, duration_s=10.0)
    params = design(NodeConfig(), RIG, load_scenario("tilt"))
    with pytest.raises(ConfigError, match="outside the workspace"):
        task_controller(RIG, scenario, params)


def test_motion_table_rows_are_the_motions_at_their_times() -> None:
    tg = LegTargets(tilt_task(), GEOM, RIG.cylinder.M_a)
    tau = np.array([0.0, 1.5, 3.0, 7.25])
    table = tg.motions(tau)
    assert table.y.shape == (4, 4) and table.M_leg.shape == (4, 4, 4)
    for i, t in enumerate(tau):
        one = tg.motion(float(t))
        np.testing.assert_allclose(table.at(i).F, one.F, rtol=1e-12)
        np.testing.assert_allclose(table.at(i).yd, one.yd, rtol=1e-9)
    with pytest.raises(ConfigError, match="1-d"):
        tg.motions(np.zeros((2, 2)))


def test_check_reference_counts_the_ticks_the_law_runs() -> None:
    """At the boundary: the first tick whose difference points leave the workspace is in a
    run of ``k0 P + P/4`` but not of ``k0 P`` (the node runs ticks ``k P < duration``)."""
    law_ = _edge_law(17.1887)
    P = law_.period_ns
    lim = GEOM.rpy_limit_rad[0] * (1 + 1e-12)
    k0 = next(
        k
        for k in range(1500, 2000)
        if any(abs(float(_edge_rpy(k * P / 1e9 + j * 1e-3))) > lim for j in (-2, -1, 0, 1, 2))
    )
    for duration_ns, ok in ((k0 * P, True), (k0 * P - P // 4, True), (k0 * P + P // 4, False)):
        if ok:
            check_reference(law_.task, GEOM, duration_ns / 1e9, P)
        else:
            with pytest.raises(ConfigError, match="outside the workspace"):
                check_reference(law_.task, GEOM, duration_ns / 1e9, P)
    # a step past the first block (5000 ticks, 10 s) is seen there
    late = TaskSpace(
        reference=OrientationReference(
            steps=(JerkLimitedStep(axis=0, amplitude_rad=math.radians(16), start_s=10.5),)
        )
    )
    check_reference(late, GEOM, 10.5, P)
    with pytest.raises(ConfigError, match=r"at t = 12\.1\d+ s"):
        check_reference(late, GEOM, 14.0, P)


def _edge_rpy(t: float) -> float:
    return math.radians(17.1887) * math.sin(2 * math.pi * 0.05 * t)
