"""Tests of controller.linearization: the inversion v -> u of eq. (12) and the sign rule."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controller.linearization import (
    G_MIN,
    LinearizationModel,
    coordinates,
    jerk,
    lie_derivatives,
    load_jerk,
    model_derivatives,
    orifice_root,
    rates,
    remainder,
    retained_feedback,
    solve_input,
)
from hil.config import load_rig
from hil.errors import ConfigError

RIG = load_rig()
M = LinearizationModel.from_rig(RIG)
M_P0 = dataclasses.replace(M, p_0=0.3e6)  # a non-zero tank pressure exercises every p_0 term


def _states(m: LinearizationModel, n: int = 40, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "ydot": rng.uniform(-1.6, 1.6, n),
        "p1": rng.uniform(m.p_0 + 1e5, m.p_s - 1e5, n),
        "p2": rng.uniform(m.p_0 + 1e5, m.p_s - 1e5, n),
        "F": rng.uniform(-6000, 6000, n),
        "dF": rng.uniform(-4712, 4712, n),
        "v": rng.uniform(-50, 50, n),
    }


def _third_derivative(m: LinearizationModel, s: dict[str, np.ndarray], u: np.ndarray) -> np.ndarray:
    """zeta_3' = d/dt (A6 p1 - A7 p2 - k_f ydot - F_L)/M_a from the model's own eq. (6)."""
    _, dyd, dp1, dp2 = model_derivatives(m, s["ydot"], s["p1"], s["p2"], u, s["F"])
    return (m.A6 * dp1 - m.A7 * dp2 - m.k_f * dyd - s["dF"]) / m.M_a


@pytest.mark.parametrize("m", [M, M_P0, dataclasses.replace(M, dp_reg=1e5)])
def test_solved_input_gives_back_v_in_the_model(m: LinearizationModel) -> None:
    s = _states(m)
    u, branch, offset, gain = solve_input(m, s["v"], s["ydot"], s["p1"], s["p2"], s["F"], s["dF"])
    assert np.all(np.isfinite(u))
    assert (u > 0).any() and (u < 0).any()  # both branches exercised
    np.testing.assert_allclose(_third_derivative(m, s, u), s["v"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(
        jerk(m, u, s["ydot"], s["p1"], s["p2"], s["F"], s["dF"]), s["v"], rtol=1e-9, atol=1e-9
    )
    # the branch used is the sign of u: self-consistent
    np.testing.assert_array_equal(branch, np.sign(u))
    np.testing.assert_allclose(offset + gain * u, s["v"], rtol=1e-12, atol=1e-9)


def test_branch_rule() -> None:
    s = _states(M, n=3)
    Lf3h, g_pos, g_neg = lie_derivatives(M, s["ydot"], s["p1"], s["p2"])
    assert np.all(g_pos > 0) and np.all(g_neg > 0)
    q = load_jerk(M, s["F"], s["dF"])
    v = Lf3h + q + np.array([1.0, -1.0, 0.0])
    u, branch, _, gain = solve_input(M, v, s["ydot"], s["p1"], s["p2"], s["F"], s["dF"])
    np.testing.assert_array_equal(branch, [1, -1, 0])
    assert u[0] == pytest.approx(1.0 / g_pos[0])
    assert u[1] == pytest.approx(-1.0 / g_neg[1])
    assert u[2] == 0.0
    assert gain[0] == g_pos[0] and gain[1] == g_neg[1]


def test_no_authority_on_the_rails_gives_a_huge_finite_command() -> None:
    # p1 = p_s and p2 = p_0: extending needs flow the valve cannot deliver (g+ = 0)
    one = np.ones(1)
    p1, p2 = M.p_s * one, M.p_0 * one
    _, g_pos, g_neg = lie_derivatives(M, 0 * one, p1, p2)
    assert g_pos[0] == 0.0 and g_neg[0] > 0
    u, branch, _, gain = solve_input(M, 1e3 * one, 0 * one, p1, p2, 0 * one, 0 * one)
    assert branch[0] == 1 and gain[0] == G_MIN
    assert np.isfinite(u[0]) and u[0] > 100 * M.spool_limit  # saturates in the law


def test_pressures_outside_the_rails_give_no_nan() -> None:
    p = np.array([-1e6, 0.0, 25e6])
    Lf3h, g_pos, g_neg = lie_derivatives(M, np.zeros(3), p, p[::-1])
    assert np.all(np.isfinite(Lf3h)) and np.all(g_pos >= 0) and np.all(g_neg >= 0)


def test_rates_are_the_model_derivatives() -> None:
    s = _states(M_P0, seed=3)
    u = np.random.default_rng(4).uniform(-4e-3, 4e-3, s["v"].size)
    X = np.column_stack([s["ydot"], s["p1"], s["p2"]])
    ref = np.column_stack(model_derivatives(M_P0, s["ydot"], s["p1"], s["p2"], u, s["F"])[1:])
    np.testing.assert_array_equal(rates(M_P0, X, u, s["F"]), ref)
    # opening the valve to extend fills chamber 1 and drains chamber 2
    closed, open_ = rates(M_P0, X[[0, 0]], np.array([0.0, 1e-3]), s["F"][[0, 0]])
    assert open_[1] > closed[1] and open_[2] < closed[2] and open_[0] == closed[0]


def test_orifice_root_is_the_plants_law_on_forward_drops() -> None:
    from plant_emulator.hydraulics import regularised_sqrt

    dp = np.array([-2e5, -1.0, 0.0, 1.0, 3e3, 2e5, 2e7])
    np.testing.assert_array_equal(orifice_root(dp, 0.0), np.sqrt(np.maximum(dp, 0.0)))
    reg = orifice_root(dp, 1e4)
    np.testing.assert_array_equal(reg[:3], 0.0)
    np.testing.assert_allclose(reg[3:], regularised_sqrt(dp[3:], 1e4), rtol=1e-15)


def test_remainder_is_what_the_retained_linear_part_leaves() -> None:
    s = _states(M_P0, seed=5)
    Lf3h, _, _ = lie_derivatives(M_P0, s["ydot"], s["p1"], s["p2"])
    y = np.zeros_like(s["ydot"])
    zeta = coordinates(M_P0, y, s["ydot"], s["p1"], s["p2"])
    zeta[:, 2] -= s["F"] / M_P0.M_a
    F = retained_feedback(M_P0)
    np.testing.assert_allclose(
        Lf3h + load_jerk(M_P0, s["F"], s["dF"]) + zeta @ F[0],
        remainder(M_P0, s["ydot"], s["p1"], s["p2"], s["F"], s["dF"]),
        rtol=1e-9,
        atol=1e-9,
    )


def test_coordinates_eq8() -> None:
    z = coordinates(M, np.array([0.5]), np.array([0.2]), np.array([8e6]), np.array([12e6]))
    assert z.shape == (1, 3)
    np.testing.assert_allclose(z[0, :2], [0.5, 0.2])
    assert z[0, 2] == pytest.approx((M.A6 * 8e6 - M.A7 * 12e6 - M.k_f * 0.2) / M.M_a)


def test_model_uses_constant_volumes_of_section_4() -> None:
    assert pytest.approx(RIG.cylinder.V01 / RIG.fluid.bulk_modulus) == M.lambda1
    assert pytest.approx(RIG.cylinder.V02 / RIG.fluid.bulk_modulus) == M.lambda3
    # the stiffness kept in the sampled design is the plant's omega_h^2 (constant volumes)
    from plant_emulator.hydraulics import coefficients, hydraulic_natural_frequency

    omega_h = hydraulic_natural_frequency(coefficients(RIG), np.zeros(1))[0]
    assert np.sqrt(M.stiffness) == pytest.approx(omega_h, rel=1e-12)
    assert retained_feedback(M)[0, 1] == pytest.approx(M.stiffness)


def test_bad_regularisation_rejected() -> None:
    with pytest.raises(ConfigError, match="dp_reg_pa"):
        LinearizationModel.from_rig(RIG, -1.0)
