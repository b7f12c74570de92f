"""Leg-space inertia and internal direction of the coupled law (`controller.redundancy`)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controller.law import ControllerParams, ControllerState
from controller.redundancy import FloatArray, LegMotion, leg_space_inertia
from hil.config import load_rig
from hil.errors import DesignError
from hil.kinematics import Geometry, internal_direction, jacobian_omega, rotation_matrix
from plant_emulator.platform import PlatformParams, inertia_world

GEOM = Geometry.from_params(load_rig().geometry)


def test_leg_space_inertia_inverts_on_the_range_and_spans_the_null_space() -> None:
    rpy = np.array([0.05, -0.03, 0.02])
    J = jacobian_omega(GEOM, rpy)
    I_w = inertia_world(PlatformParams(), rotation_matrix(rpy))
    M_inv, M_leg, n = leg_space_inertia(J, I_w)
    P = np.eye(4) - np.outer(n, n)
    assert np.allclose(M_inv @ M_leg, P, atol=1e-9)
    assert np.allclose(J.T @ n, 0.0, atol=1e-12) and n.sum() > 0
    assert np.allclose(n, internal_direction(GEOM, rpy))
    # a force on the range moves the platform as Euler says: leg accelerations J I^-1 J^T F
    F = P @ np.array([100.0, -50.0, 20.0, 5.0])
    assert np.allclose(M_inv @ F, J @ np.linalg.solve(I_w, J.T @ F))
    assert np.allclose(M_leg @ (M_inv @ F), F)


def test_modal_masses_at_neutral_are_the_inertias_over_the_jacobian_columns() -> None:
    J = jacobian_omega(GEOM, np.zeros(3))
    I_b5 = PlatformParams().inertia_b5
    M_inv = leg_space_inertia(J, np.diag(I_b5))[0]
    # the columns of J_w are orthogonal at neutral: eigen-masses I_k / |J_k|^2
    expected = np.sort(I_b5 / np.sum(J * J, axis=0))
    eig = np.linalg.eigvalsh(M_inv)
    assert eig[0] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(np.sort(1.0 / eig[1:]), expected, rtol=1e-9)


def test_leg_space_inertia_rejects_bad_shapes() -> None:
    with pytest.raises(DesignError, match="J_w"):
        leg_space_inertia(np.zeros((3, 3)), np.eye(3))
    with pytest.raises(DesignError, match="singular"):
        leg_space_inertia(np.zeros((4, 3)), np.eye(3))


def _tilt_law_inputs(
    seed: int,
) -> tuple[
    ControllerParams, ControllerState, FloatArray, FloatArray, FloatArray, FloatArray, LegMotion
]:
    from controller.law import initial_state
    from hil.nodeconfig import NodeConfig
    from hil.scenario import load_scenario
    from hil.session import design
    from hil.taskspace import LegTargets, tilt_task

    rig = load_rig()
    params = design(NodeConfig(), rig, load_scenario("tilt"))
    rng = np.random.default_rng(seed)
    ref = LegTargets(tilt_task(), GEOM, rig.cylinder.M_a).motion(float(rng.uniform(0, 20)))
    state = initial_state(4, params)
    state = type(state)(
        z_c=rng.normal(size=state.z_c.shape) * 1e-3,
        w_buf=state.w_buf,
        u_hist=rng.normal(size=state.u_hist.shape) * 1e-4,
        spool=state.spool,
        k=7,
    )
    big = seed >= 3  # 3-5: large errors, a spool limit that saturates some legs
    if big:
        params = dataclasses.replace(params, u_limit_m=1e-4)
    y = ref.y + rng.normal(size=4) * (1e-2 if big else 1e-4)
    ydot = ref.yd + rng.normal(size=4) * (1e-1 if big else 1e-3)
    p1 = rng.uniform(5e6, 9e6, 4)
    p2 = rng.uniform(5e6, 9e6, 4)
    return params, state, y, ydot, p1, p2, ref


@pytest.mark.parametrize("seed", range(6))
def test_step_rows_is_step_on_floats(seed: int) -> None:
    """The compiled kernel's coupled law (`step_rows`) against the array form (`step`)."""
    from controller.law import initial_rows, state_from_rows
    from controller.redundancy import reference_rows, step, step_rows

    params, state, y, ydot, p1, p2, ref = _tilt_law_inputs(seed)
    kw = {"preload_n": 300.0, "lead_s": 0.005, "internal_rate": 12.0, "position_gain": 2.5}
    new, u, internals = step(params, state, y, ydot, p1, p2, ref, 1.0, **kw)
    rows = initial_rows(4, params)
    ell = state.z_c.shape[1]
    for i, r in enumerate(rows):  # the same state as rows
        r[:ell] = state.z_c[i].tolist()
        r[ell + state.w_buf.shape[1] : ell + state.w_buf.shape[1] + state.u_hist.shape[1]] = (
            state.u_hist[i].tolist()
        )
    table = type(ref)(**{f: getattr(ref, f)[None] for f in ref.__dataclass_fields__})
    new_rows, out = step_rows(
        params,
        rows,
        y.tolist(),
        ydot.tolist(),
        p1.tolist(),
        p2.tolist(),
        reference_rows(table)[0],
        **kw,
    )
    out_a = np.array(out)
    np.testing.assert_allclose(out_a[:, 0], u, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(out_a[:, 1], internals.u_unsat, rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(out_a[:, 2], internals.branch)
    np.testing.assert_allclose(out_a[:, 3], internals.e, rtol=1e-12, atol=0)
    np.testing.assert_allclose(out_a[:, 4], internals.v, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(out_a[:, 5:8], internals.z, rtol=1e-12, atol=1e-15)
    got = state_from_rows(params, new_rows, new.k)
    np.testing.assert_allclose(got.z_c, new.z_c, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(got.u_hist, new.u_hist, rtol=1e-9, atol=1e-15)


def test_step_rows_rejects_misfit_inputs() -> None:
    from controller.law import initial_rows
    from controller.redundancy import step_rows

    params = _tilt_law_inputs(0)[0]
    with pytest.raises(DesignError, match="reference rows"):
        step_rows(
            params,
            initial_rows(4, params),
            [0.0] * 4,
            [0.0] * 4,
            [0.0] * 4,
            [0.0] * 4,
            [[0.0] * 14] * 4,
        )
