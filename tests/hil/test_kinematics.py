"""Tests of hil.kinematics: poses, IK/FK, Jacobians against finite differences, statics."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hil.config import load_rig
from hil.errors import ConfigError, HilError, KinematicsError
from hil.kinematics import (
    Geometry,
    condition_number,
    condition_numbers,
    distribute_torque,
    forward_kinematics,
    internal_direction,
    internal_force,
    inverse_kinematics,
    jacobian,
    jacobian_omega,
    leg_geometry,
    leg_statics,
    leg_strokes,
    leg_unit_vectors,
    null_vector,
    rotation_matrix,
    rpy_rate_matrix,
)

RNG = np.random.default_rng(5)
DEG = math.pi / 180
GEOM = Geometry.from_params(load_rig().geometry)


def _grid() -> np.ndarray:
    """+/-10 deg roll and pitch, small yaw."""
    r = np.linspace(-10, 10, 5) * DEG
    y = np.array([-3.0, 0.0, 3.0]) * DEG
    return np.stack(np.meshgrid(r, r, y, indexing="ij"), axis=-1).reshape(-1, 3)


def _random_poses(n: int) -> np.ndarray:
    lim = np.asarray(GEOM.rpy_limit_rad)
    return RNG.uniform(-1, 1, (n, 3)) * lim


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _expm_so3(w: np.ndarray) -> np.ndarray:
    """Rodrigues' rotation by the vector w (rad)."""
    th = float(np.linalg.norm(w))
    if th == 0:
        return np.eye(3)
    K = _skew(w / th)
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


# --- geometry and poses ----------------------------------------------------------------------


def test_neutral_pose_matches_section_2() -> None:
    a, b = GEOM.base_joints, GEOM.platform_joints
    side = lambda p, i, j: float(np.linalg.norm(p[i] - p[j]))  # noqa: E731
    assert side(a, 0, 1) == pytest.approx(1.8)  # A1A2 = l3
    assert side(a, 1, 2) == pytest.approx(2.0)  # A2A3 = l4
    assert side(b, 0, 1) == pytest.approx(2.4)  # B1B2 = l1
    assert side(b, 1, 2) == pytest.approx(3.6)  # B2B3 = l2
    np.testing.assert_allclose(a.mean(axis=0), 0.0, atol=1e-15)  # A5 at the origin
    np.testing.assert_allclose(GEOM.centre, [0, 0, 4.7])
    # counter-clockwise seen from above, leg 1 at the (-x, -y) corner
    assert np.all(a[0, :2] < 0) and np.all(b[0, :2] < 0)
    assert np.cross(a[1] - a[0], a[2] - a[1])[2] > 0
    # NOTES.md: a neutral leg is about 4.78 m
    L0 = math.sqrt(((2.4 - 1.8) / 2) ** 2 + ((3.6 - 2.0) / 2) ** 2 + 4.7**2)
    np.testing.assert_allclose(GEOM.neutral_lengths, L0, rtol=1e-15)
    np.testing.assert_allclose(inverse_kinematics(GEOM, np.zeros(3)), L0, rtol=1e-15)
    np.testing.assert_allclose(leg_strokes(GEOM, np.zeros(3)), 0.0, atol=1e-15)


def test_rotation_is_rz_ry_rx() -> None:
    def rx(t: float) -> np.ndarray:
        return np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])

    def ry(t: float) -> np.ndarray:
        return np.array([[math.cos(t), 0, math.sin(t)], [0, 1, 0], [-math.sin(t), 0, math.cos(t)]])

    def rz(t: float) -> np.ndarray:
        return np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])

    poses = _random_poses(6) * 3
    Rs = rotation_matrix(poses)
    assert Rs.shape == (6, 3, 3)
    for (r, p, y), R in zip(poses, Rs, strict=True):
        np.testing.assert_allclose(R, rz(y) @ ry(p) @ rx(r), atol=1e-15)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)


def test_pure_roll_closed_form() -> None:
    """Roll by phi about x through B5: B_i = (bx, by cos phi, h + by sin phi)."""
    phi = 7 * DEG
    a, b = GEOM.base_joints, GEOM.platform_joints
    B = np.stack([b[:, 0], b[:, 1] * math.cos(phi), 4.7 + b[:, 1] * math.sin(phi)], axis=1)
    expect = np.linalg.norm(B - a, axis=1)
    np.testing.assert_allclose(inverse_kinematics(GEOM, [phi, 0, 0]), expect, rtol=1e-14)
    # legs 3, 4 (y > 0) lengthen for a positive roll
    y = leg_strokes(GEOM, [phi, 0, 0])
    assert y[2] > 0 and y[3] > 0 and y[0] < 0 and y[1] < 0
    # NOTES.md: a +/-10 deg tilt changes a leg by roughly +/-0.3 m (1.8 m sin 10 deg for a
    # roll, 1.2 m sin 10 deg for a pitch)
    for tilt in ([10 * DEG, 0, 0], [0, 10 * DEG, 0]):
        assert 0.18 < np.max(np.abs(leg_strokes(GEOM, tilt))) < 0.35


def test_vectorised_over_poses() -> None:
    poses = _random_poses(12).reshape(3, 4, 3)
    L = inverse_kinematics(GEOM, poses)
    J = jacobian(GEOM, poses)
    u = leg_unit_vectors(GEOM, poses)
    assert L.shape == (3, 4, 4) and J.shape == (3, 4, 4, 3) and u.shape == (3, 4, 4, 3)
    for idx in np.ndindex(3, 4):
        np.testing.assert_allclose(L[idx], inverse_kinematics(GEOM, poses[idx]), rtol=1e-15)
        np.testing.assert_allclose(J[idx], jacobian(GEOM, poses[idx]), rtol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(u, axis=-1), 1.0, rtol=1e-15)


# --- forward kinematics ----------------------------------------------------------------------


def test_ik_fk_round_trip_over_the_workspace() -> None:
    worst_err, worst_res, worst_it = 0.0, 0.0, 0
    for rpy in _grid():
        res = forward_kinematics(GEOM, inverse_kinematics(GEOM, rpy))
        worst_err = max(worst_err, float(np.max(np.abs(res.rpy - rpy))))
        worst_res = max(worst_res, res.residual_m)
        worst_it = max(worst_it, res.iterations)
    assert worst_err < 1e-12
    assert worst_res < 1e-13
    assert worst_it <= 6  # quadratic convergence from rpy = 0
    # warm start, as in a loop: a 0.5 deg move converges in a few steps
    rpy = np.array([5.0, -4.0, 2.0]) * DEG
    res = forward_kinematics(GEOM, inverse_kinematics(GEOM, rpy), rpy0=rpy + 0.5 * DEG)
    assert res.iterations <= 4
    np.testing.assert_allclose(res.rpy, rpy, atol=1e-12)


def test_noisy_leg_shows_in_the_residual() -> None:
    """One leg off by e: the residual is |n_i e| / 2 to first order in e (the part of e along
    the null direction n; the rest moves the pose)."""
    rpy = np.array([4.0, -6.0, 1.0]) * DEG
    L = inverse_kinematics(GEOM, rpy)
    n = internal_direction(GEOM, rpy)
    for e, rel in ((1e-4, 3e-3), (5e-3, 0.1)):
        for i in range(4):
            noisy = L.copy()
            noisy[i] += e
            res = forward_kinematics(GEOM, noisy, rpy0=rpy)
            assert res.residual_m == pytest.approx(abs(n[i] * e) / 2, rel=rel)
            assert res.residual_m > 0.15 * e  # clearly visible: ~e/4 near neutral
            assert np.max(np.abs(res.rpy - rpy)) < 4 * e  # rad per m: yaw is the weak one
    with pytest.raises(KinematicsError, match="inconsistent leg lengths"):
        forward_kinematics(GEOM, noisy, residual_max_m=1e-4)
    # the same lengths within tolerance pass
    assert forward_kinematics(GEOM, L, residual_max_m=1e-9).residual_m < 1e-12


def test_fk_rejects_unreachable_and_non_converging() -> None:
    wide = dataclasses.replace(GEOM, rpy_limit_rad=(40 * DEG, 40 * DEG, 30 * DEG))
    L_far = inverse_kinematics(wide, [25 * DEG, 0.0, 0.0])
    with pytest.raises(KinematicsError, match=r"unreachable.*roll = 25\.000 deg"):
        forward_kinematics(GEOM, L_far)
    assert forward_kinematics(wide, L_far).rpy[0] == pytest.approx(25 * DEG)
    with pytest.raises(KinematicsError, match="did not converge in 1 iterations"):
        forward_kinematics(GEOM, inverse_kinematics(GEOM, [8 * DEG, 8 * DEG, 0]), max_iterations=1)
    for bad in ([4.7, 4.7, 4.7], [4.7, 4.7, -1.0, 4.7], [4.7, np.nan, 4.7, 4.7]):
        with pytest.raises(KinematicsError, match="L_measured"):
            forward_kinematics(GEOM, bad)


# --- Jacobians -------------------------------------------------------------------------------


def test_jacobian_matches_central_differences() -> None:
    h = 1e-6
    for rpy in _random_poses(8) * 0.9:
        J = jacobian(GEOM, rpy)
        fd = np.empty((4, 3))
        for k in range(3):
            d = np.zeros(3)
            d[k] = h
            fd[:, k] = (inverse_kinematics(GEOM, rpy + d) - inverse_kinematics(GEOM, rpy - d)) / (
                2 * h
            )
        np.testing.assert_allclose(J, fd, rtol=0, atol=1e-8)


def test_jacobian_omega_matches_small_rotations() -> None:
    """dL = J_w dphi for a small rotation exp([dphi]x) R about B5, dphi in the base frame."""
    h = 1e-6
    for rpy in _random_poses(8):
        R = rotation_matrix(rpy)
        Jw = jacobian_omega(GEOM, rpy)
        fd = np.empty((4, 3))
        for k in range(3):
            d = np.zeros(3)
            d[k] = h
            Lp = leg_geometry(GEOM, _expm_so3(d) @ R)[2]
            Lm = leg_geometry(GEOM, _expm_so3(-d) @ R)[2]
            fd[:, k] = (Lp - Lm) / (2 * h)
        np.testing.assert_allclose(Jw, fd, rtol=0, atol=1e-8)


def test_rpy_rate_matrix_gives_the_angular_velocity() -> None:
    """[omega]x = dR/dt R^T with omega = E(rpy) d(rpy)/dt."""
    h = 1e-6
    for rpy in _random_poses(5):
        rate = RNG.normal(size=3)
        dR = (rotation_matrix(rpy + h * rate) - rotation_matrix(rpy - h * rate)) / (2 * h)
        W = dR @ rotation_matrix(rpy).T
        w = rpy_rate_matrix(rpy) @ rate
        np.testing.assert_allclose(W, _skew(w), atol=1e-8)


def test_workspace_is_well_conditioned() -> None:
    """The paper's geometry has no singular pose in the default workspace."""
    lim = np.asarray(GEOM.rpy_limit_rad)
    for rpy in np.stack(np.meshgrid(*[[-1, 0, 1]] * 3), -1).reshape(-1, 3) * lim:
        assert condition_number(GEOM, rpy) < 50  # cond_max is 1000


# --- statics ---------------------------------------------------------------------------------


def test_distribute_torque_is_minimum_norm() -> None:
    for rpy in _random_poses(6):
        tau = RNG.normal(size=3) * [3e3, 3e3, 3e2]
        F = distribute_torque(GEOM, rpy, tau)
        Jw = jacobian_omega(GEOM, rpy)
        np.testing.assert_allclose(Jw.T @ F, tau, rtol=1e-12, atol=1e-9)
        F_lstsq = np.linalg.lstsq(Jw.T, tau, rcond=None)[0]  # minimum norm, underdetermined
        np.testing.assert_allclose(F, F_lstsq, rtol=1e-10, atol=1e-9)
        assert abs(internal_force(GEOM, rpy, F)) < 1e-9 * np.linalg.norm(F)
        # the torque really is the sum of the leg forces' moments about B5
        r, u, _ = leg_geometry(GEOM, rotation_matrix(rpy))
        np.testing.assert_allclose(np.cross(r, F[:, None] * u).sum(axis=0), tau, atol=1e-8)


def test_preload_lies_in_the_null_space() -> None:
    n0 = internal_direction(GEOM, np.zeros(3))
    np.testing.assert_allclose(n0, 0.5, rtol=1e-12)  # near neutral: all legs push equally
    for rpy in _random_poses(6):
        n = internal_direction(GEOM, rpy)
        Jw = jacobian_omega(GEOM, rpy)
        assert np.linalg.norm(n) == pytest.approx(1.0)
        np.testing.assert_allclose(Jw.T @ n, 0.0, atol=1e-12)
        assert n.sum() > 0
        tau = np.array([500.0, -800.0, 40.0])
        F0 = distribute_torque(GEOM, rpy, tau)
        F = distribute_torque(GEOM, rpy, tau, preload=4000.0)
        np.testing.assert_allclose(Jw.T @ F, tau, atol=1e-8)  # the preload adds no torque
        np.testing.assert_allclose(F - F0, 4000.0 * n, atol=1e-9)
        assert internal_force(GEOM, rpy, F) == pytest.approx(4000.0)


def test_statics_of_a_stack_of_poses_are_those_of_each_pose() -> None:
    poses = _random_poses(7).reshape(7, 3)
    tau = RNG.normal(size=(7, 3)) * [3e3, 3e3, 3e2]
    F = distribute_torque(GEOM, poses, tau, preload=300.0)
    assert F.shape == (7, 4)
    for k in range(7):
        np.testing.assert_allclose(F[k], distribute_torque(GEOM, poses[k], tau[k], 300.0))
    # the closed-form pseudo-inverse, null vector and condition number against the SVD
    J = jacobian_omega(GEOM, poses)
    J_pinv, n, cond = leg_statics(J)
    for k in range(7):
        np.testing.assert_allclose(J_pinv[k], np.linalg.pinv(J[k]), rtol=1e-10, atol=1e-12)
        U, s, _ = np.linalg.svd(J[k])
        np.testing.assert_allclose(n[k], U[:, 3] * np.sign(U[:, 3].sum()), atol=1e-12)
        assert s[0] / s[-1] * (1 - 1e-12) <= cond[k] < 3 * s[0] / s[-1]  # an upper bound
        assert condition_numbers(J[k]) == pytest.approx(s[0] / s[-1], rel=1e-12)
        np.testing.assert_allclose(null_vector(J[k].tolist()), n[k], atol=1e-12)
    assert leg_statics(np.zeros((4, 3)))[2] == math.inf


def test_forward_kinematics_steps_are_the_array_forms_in_scalars() -> None:
    """FK's scalar lengths and Jacobian rows (one pose) equal `inverse_kinematics` and
    `jacobian`, and its step is the SVD least-squares step."""
    from hil.kinematics import _least_squares_step, _legs, _lengths_and_jacobian

    for rpy in _random_poses(5):
        L, J = _lengths_and_jacobian(_legs(GEOM), rpy.tolist())
        np.testing.assert_allclose(L, inverse_kinematics(GEOM, rpy), rtol=1e-15, atol=0)
        np.testing.assert_allclose(J, jacobian(GEOM, rpy), rtol=1e-13, atol=1e-15)
        r = RNG.normal(size=4) * 1e-3
        d, cond = _least_squares_step(J, r.tolist())
        np.testing.assert_allclose(d, np.linalg.lstsq(np.array(J), r, rcond=None)[0], rtol=1e-10)
        s = np.linalg.svd(np.array(J), compute_uv=False)
        assert cond == pytest.approx(s[0] / s[-1], rel=1e-9)


def test_singular_pose_is_rejected() -> None:
    """Equal rectangles: at neutral all legs are parallel to z, no leg resists a yaw."""
    square = dataclasses.replace(GEOM, l1=GEOM.l3, l2=GEOM.l4)
    assert condition_number(square, np.zeros(3)) > 1e12
    cases = [
        lambda: distribute_torque(square, np.zeros(3), [0.0, 0.0, 1.0]),
        lambda: internal_direction(square, np.zeros(3)),
        lambda: forward_kinematics(square, inverse_kinematics(square, np.zeros(3))),
    ]
    for call in cases:
        with pytest.raises(KinematicsError, match="singular pose") as exc:
            call()
        assert "\n" not in str(exc.value)
    # the paper's geometry is fine at the same pose
    assert condition_number(GEOM, np.zeros(3)) < 25


# --- errors ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("rpy", "needle"),
    [
        ([20 * DEG, 0, 0], r"roll = 20\.000 deg is outside the workspace \+/-15\.000 deg"),
        ([0, -16 * DEG, 0], "pitch = -16.000 deg"),
        ([0, 0, 11 * DEG], "yaw = 11.000 deg"),
        ([0.0, 0.0], r"expected shape \(\.\.\., 3\)"),
        ([0.0, np.inf, 0.0], "must be finite"),
    ],
)
def test_bad_poses_raise_one_line(rpy: list[float], needle: str) -> None:
    for call in (inverse_kinematics, jacobian, jacobian_omega, leg_strokes):
        with pytest.raises(KinematicsError, match=needle) as exc:
            call(GEOM, rpy)
        assert "\n" not in str(exc.value)
        assert isinstance(exc.value, HilError) and isinstance(exc.value, ValueError)


def test_bad_statics_inputs() -> None:
    with pytest.raises(KinematicsError, match="torque"):
        distribute_torque(GEOM, np.zeros(3), [1.0, 2.0])
    with pytest.raises(KinematicsError, match="preload"):
        distribute_torque(GEOM, np.zeros(3), np.zeros(3), preload=math.nan)
    with pytest.raises(KinematicsError, match="F: expected 4"):
        internal_force(GEOM, np.zeros(3), [1.0, 2.0, 3.0])
    with pytest.raises(KinematicsError, match=r"torque: .*shape \(2, 3\)"):
        distribute_torque(GEOM, np.zeros((2, 3)), np.zeros(3))


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"h": 0.0}, "geometry.h"),
        ({"l1": -2.4}, "geometry.l1"),
        ({"rpy_limit_rad": (0.1, 1.6, 0.1)}, "pitch limit"),
        ({"rpy_limit_rad": (0.1, 0.1)}, "expected 3 angles"),
        ({"cond_max": 0.5}, "cond_max"),
    ],
)
def test_bad_geometry_is_a_config_error(change: dict[str, object], needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        dataclasses.replace(GEOM, **change)  # type: ignore[arg-type]


def test_near_singular_stacks_are_decided_by_the_svd() -> None:
    """A rank-2 J_w whose rounded Gram determinant is not 0 (the bound of cond then says
    ~4e8) is singular for the statics, at any scale; a finite cond_max is required."""
    from controller.redundancy import leg_space_inertia
    from hil.errors import DesignError

    J = 0.7 * np.array([[1.0, 2, 3], [4, 5, 6], [7, 8, 9], [2, 1, 0]])  # rank 2
    assert np.isfinite(leg_statics(J)[2])  # the bound alone would let it through
    for scale in (1.0, 0.01, 1e-60, 1e60):
        with pytest.raises(DesignError, match="singular"):
            leg_space_inertia(J * scale, np.eye(3))
    # scaling by a power of two inside leg_statics is exact: the same bits at any scale
    Jw = jacobian_omega(GEOM, _random_poses(3))
    for got, want in zip(leg_statics(Jw * 2.0**-70), leg_statics(Jw), strict=True):
        scale = 2.0**70 if got.ndim == 3 else 1.0  # J_pinv scales back; n and the bound not
        np.testing.assert_array_equal(got / scale, want)
    with pytest.raises(ConfigError, match="cond_max: must be finite"):
        dataclasses.replace(GEOM, cond_max=math.inf)
    with pytest.raises(KinematicsError, match="rank-deficient"):
        null_vector([[1.0, 0.0, 0.0]] * 4)
