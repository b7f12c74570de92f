"""Tests of plant_emulator.integrator: RK4 step rule, Plant, and the physics it must keep."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from hil.config import RigParams, SpoolModel, VolumeModel, load_rig
from hil.errors import ConfigError
from plant_emulator.hydraulics import (
    P1,
    P2,
    XV,
    XV_DOT,
    YDOT,
    CylinderCoefficients,
    Y,
    chamber_volumes,
    coefficients,
    derivatives,
    hydraulic_natural_frequency,
    orifice_flows,
    steady_pressures,
)
from plant_emulator.integrator import (
    Plant,
    mode_rates,
    pressure_bounds,
    rk4_step,
    stable_step,
)
from tests.plant_emulator.rigs import MODELS, variant

RNG = np.random.default_rng(11)


def _run(
    plant: Plant, u: np.ndarray, F: np.ndarray, duration_s: float, chunk_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Advance in chunks; return the times and the states at the chunk boundaries."""
    n = round(duration_s / chunk_s)
    xs = np.empty((n + 1, *plant.x.shape))
    xs[0] = plant.x
    for k in range(n):
        xs[k + 1] = plant.advance(u, F, chunk_s)
    return np.arange(n + 1) * chunk_s, xs


# --- equilibrium -----------------------------------------------------------------------------


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_at_rest_stays_put_without_leakage(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    """Zero spool, zero velocity, the load balanced by the steady pressures: nothing moves."""
    rig = variant(volume_model=volume_model, spool_model=spool_model, lossless=True)
    F = np.array([0.0, 6000.0, -6000.0, 2500.0])
    plant = Plant(rig, y0=np.array([0.0, 1.5, -1.9, 0.4]), F_L0=F)
    x0 = plant.x.copy()
    _run(plant, np.zeros(4), F, 0.5, 0.01)  # four periods of the hydraulic mode
    np.testing.assert_allclose(plant.x[:, Y], x0[:, Y], rtol=0, atol=1e-12)
    np.testing.assert_allclose(plant.x[:, YDOT], 0.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plant.x[:, P1 : P2 + 1], x0[:, P1 : P2 + 1], rtol=1e-12)
    assert plant.clamp_events == 0
    assert plant.t_s == pytest.approx(0.5)


def test_at_tank_pressure_stays_put_with_leakage() -> None:
    """With the paper's leakage the only closed-valve equilibrium at zero load is p = p_0."""
    plant = Plant(load_rig())
    plant.x[:, P1 : P2 + 1] = plant.c.p_0
    x0 = plant.x.copy()
    _run(plant, np.zeros(4), np.zeros(4), 1.0, 0.01)
    np.testing.assert_array_equal(plant.x, x0)


# --- mass balance ----------------------------------------------------------------------------


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_mass_balance(volume_model: VolumeModel, spool_model: SpoolModel) -> None:
    """Integrated valve flow = chamber volume change + compressibility + leakage, eqs. (3)-(4).

    ``"constant"``: int(q5 - leak1) dt = A6 dy + xi1 dp1 (and likewise chamber 2).
    ``"stroke"``: with W = V(y) + E hose (so xi = W/E, dW/dt = +/-A y'), eq. (3) reads
    ``q5 - leak1 = exp(-p1/E) d/dt (W1 exp(p1/E))``: int(exp(p1/E)(q5 - leak1)) = d(W1 exp(p1/E)).
    """
    rig = variant(
        volume_model=volume_model,
        spool_model=spool_model,
        hoses={"l9": 1.0, "l10": 0.5},
        cylinder={"Ci": 1e-11, "Ce": 5e-12},  # enough leakage to weigh in the balance
    )
    plant = Plant(rig, n_legs=2, y0=np.array([0.0, -1.0]))
    c = plant.c
    h1, h2 = rig.hose_compliance
    half = 0.5e-4  # each ZOH interval of 0.1 ms is two equal RK4 steps: one Simpson panel
    n = 1500  # 0.15 s
    xs = np.empty((2 * n + 1, 2, 6))
    us = np.empty((n, 2))
    xs[0] = plant.x
    F = np.array([3000.0, -2000.0])
    for k in range(n):
        tk = 2 * k * half
        us[k] = c.spool_limit * np.array([0.15 * math.sin(2 * math.pi * 7 * tk), 0.2 + 0.5 * tk])
        xs[2 * k + 1] = plant.advance(us[k], F, half)
        xs[2 * k + 2] = plant.advance(us[k], F, half)
    assert plant.clamp_events == 0  # clamping is the one place mass is not kept
    lim = c.spool_limit

    def rates(x: np.ndarray) -> tuple[np.ndarray, ...]:
        """Per panel: flow into chamber 1 net of leakage, net flow into chamber 2, |q5|."""
        xv = np.clip(us if spool_model == "ideal" else x[..., XV], -lim, lim)
        p1, p2 = x[..., P1], x[..., P2]
        q5, q6 = orifice_flows(c, xv, p1, p2)
        net1 = q5 - c.Ci * (p1 - p2) - c.Ce * (p1 - c.p_0)
        net2 = c.Ci * (p1 - p2) - c.Ce * (p2 - c.p_0) - q6
        if volume_model == "stroke":
            net1, net2 = net1 * np.exp(p1 / c.E), net2 * np.exp(p2 / c.E)
        return net1, net2, np.abs(q5)

    # Simpson per panel: the command (and an ideal spool) jumps between panels
    left, mid, right = rates(xs[0:-1:2]), rates(xs[1::2]), rates(xs[2::2])
    lhs1, lhs2, through = (
        (half / 3 * (a + 4 * b + d)).sum(axis=0) for a, b, d in zip(left, mid, right, strict=True)
    )
    y, p1, p2 = xs[..., Y], xs[..., P1], xs[..., P2]
    if volume_model == "constant":
        xi1, xi2 = c.V01 / c.E + h1, c.V02 / c.E + h2
        rhs1 = c.A6 * (y[-1] - y[0]) + xi1 * (p1[-1] - p1[0])
        rhs2 = -c.A7 * (y[-1] - y[0]) + xi2 * (p2[-1] - p2[0])
    else:
        V1, V2 = chamber_volumes(c, y)
        W1 = (V1 + c.E * h1) * np.exp(p1 / c.E)
        W2 = (V2 + c.E * h2) * np.exp(p2 / c.E)
        rhs1, rhs2 = W1[-1] - W1[0], W2[-1] - W2[0]
    assert np.all(through > 1e-4)  # the pistons really moved: 0.1 L and more through the valve
    np.testing.assert_allclose(lhs1, rhs1, rtol=0, atol=1e-7 * through.max())
    np.testing.assert_allclose(lhs2, rhs2, rtol=0, atol=1e-7 * through.max())


# --- natural frequency -----------------------------------------------------------------------


def _measured_frequency(t: np.ndarray, v: np.ndarray) -> float:
    """Angular frequency from the zero crossings of an oscillating signal (linear interp.)."""
    s = np.sign(v)
    idx = np.nonzero(s[:-1] * s[1:] < 0)[0]
    tc = t[idx] - v[idx] * (t[idx + 1] - t[idx]) / (v[idx + 1] - v[idx])
    half_periods = np.diff(tc)
    assert len(half_periods) >= 10
    return math.pi / float(np.mean(half_periods))


@pytest.mark.parametrize(
    ("volume_model", "y0", "hoses"),
    [("constant", 0.0, 0.0), ("stroke", 1.5, 0.0), ("stroke", -1.0, 2.0)],
)
def test_free_oscillation_at_hydraulic_natural_frequency(
    volume_model: VolumeModel, y0: float, hoses: float
) -> None:
    rig = variant(volume_model=volume_model, lossless=True, hoses={"l9": hoses, "l10": hoses})
    plant = Plant(rig, n_legs=1, y0=np.array([y0]))
    plant.x[:, P1] += 2e4  # small pressure step in chamber 1, spool closed
    t, xs = _run(plant, np.zeros(1), np.zeros(1), 0.7, 1e-3)  # about 12 half periods
    w_meas = _measured_frequency(t, xs[:, 0, YDOT])
    w_expect = hydraulic_natural_frequency(plant.c, np.array([y0]))[0]
    assert w_meas == pytest.approx(w_expect, rel=0.02)
    assert np.ptp(xs[:, 0, Y]) < 1e-3  # small: the linearisation holds
    assert np.max(np.abs(xs[:, 0, XV])) == 0.0


# --- steady motion --------------------------------------------------------------------------


@pytest.mark.parametrize(("volume_model", "duration_s"), [("constant", 3.0), ("stroke", 1.0)])
def test_steady_velocity_extending_and_retracting(
    volume_model: VolumeModel, duration_s: float
) -> None:
    """Constant spool +/-xv: the velocity settles where eqs. (1)-(2) deliver A6 v and A7 v
    and eq. (5) balances, e.g. extending
    ``A6 (p_s - (A6 v / (k5 xv))^2) - A7 (A7 v / (k6 xv))^2 = k_f v + F_L``."""
    rig = variant(
        volume_model=volume_model,
        spool_model="ideal",
        cylinder={"Ci": 0.0, "Ce": 0.0, "k_f": 2e4},  # damped, to settle within the test
    )
    F = 2000.0
    plant = Plant(rig, n_legs=2, F_L0=np.full(2, F))
    c = plant.c
    xv = 1e-3
    _run(plant, np.array([xv, -xv]), np.full(2, F), duration_s, 1e-2)

    def ext(v: float) -> float:
        p1 = c.p_s - (c.A6 * v / (c.k5 * xv)) ** 2
        p2 = (c.A7 * v / (c.k6 * xv)) ** 2
        return c.A6 * p1 - c.A7 * p2 - c.k_f * v - F

    def ret(v: float) -> float:
        p1 = (c.A6 * v / (c.k5 * xv)) ** 2
        p2 = c.p_s - (c.A7 * v / (c.k6 * xv)) ** 2
        return c.A6 * p1 - c.A7 * p2 - c.k_f * v - F

    v_ext, v_ret = brentq(ext, 0.0, 5.0), brentq(ret, -5.0, 0.0)
    assert plant.x[0, YDOT] == pytest.approx(v_ext, rel=1e-3)
    assert plant.x[1, YDOT] == pytest.approx(v_ret, rel=1e-3)
    assert -v_ret < v_ext  # the asymmetric cylinder retracts slower at the same opening


# --- robustness ------------------------------------------------------------------------------


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_full_scale_spool_reversal_stays_finite(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    """+limit to -limit every 10 ms for 1 s: no NaN/inf, states inside their clamp bounds."""
    rig = variant(volume_model=volume_model, spool_model=spool_model)
    plant = Plant(rig, n_legs=2, y0=np.array([0.0, -1.0]), F_L0=np.array([0.0, 6000.0]))
    c = plant.c
    lo, hi = pressure_bounds(c)
    F = np.array([0.0, 6000.0])
    for k in range(100):
        u = np.full(2, c.spool_limit * (1.0 if k % 2 == 0 else -1.0))
        for _ in range(10):
            x = plant.advance(u, F, 1e-3)
            assert np.all(np.isfinite(x))
            assert np.all((x[:, P1 : P2 + 1] >= lo) & (x[:, P1 : P2 + 1] <= hi))
            assert np.all(np.abs(x[:, XV]) <= c.spool_limit)
    assert plant.t_s == pytest.approx(1.0)
    assert np.ptp(plant.x[:, P1]) >= 0  # ran to the end


def test_overload_clamps_pressure_and_counts() -> None:
    """A blocked cylinder pushed beyond the relief pressure: p1 clamps, every clamp counted."""
    rig = variant()
    plant = Plant(rig, n_legs=2)
    c = plant.c
    lo, hi = pressure_bounds(c)
    assert lo == c.p_0 and hi > c.p_s
    F = np.array([2.0 * c.A6 * c.p_s, 0.0])  # leg 0 pushed in: twice what p_s holds
    _run(plant, np.zeros(2), F, 0.5, 1e-3)
    assert plant.clamp_events > 0
    assert plant.x[0, P1] == pytest.approx(hi)
    assert plant.x[1, P1] < c.p_s  # leg 1 unaffected

    x = Plant(rig, n_legs=2).x
    x[0, P1] = hi * 1.5
    x[1, P2] = c.p_0 - 1e6
    x_new, n = rk4_step(c, x, np.zeros(2), np.zeros(2), 1e-6)
    assert n == 2
    assert x_new[0, P1] == hi and x_new[1, P2] == lo
    assert x[0, P1] == hi * 1.5  # pure: input untouched


def test_spool_overshoot_clamps_at_limit_and_counts() -> None:
    """The second-order spool overshoots a full step (zeta_v = 0.8): held at its limit."""
    plant = Plant(variant(spool_model="second_order"), n_legs=1)
    lim = plant.c.spool_limit
    _run(plant, np.array([lim]), np.zeros(1), 0.02, 1e-4)
    assert plant.clamp_events > 0
    assert plant.x[0, XV] == lim

    ideal = Plant(variant(spool_model="ideal"), n_legs=1)
    ideal.advance(np.array([3 * lim]), np.zeros(1), 1e-3)
    assert ideal.x[0, XV] == lim  # the command saturates; not a clamped state
    assert ideal.clamp_events == 0


# --- vectorisation and the fast kernel -------------------------------------------------------


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_four_legs_equal_four_single_leg_runs(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    rig = variant(volume_model=volume_model, spool_model=spool_model)
    y0 = np.array([0.0, 1.0, -1.5, 0.5])
    F0 = np.array([0.0, 3000.0, -6000.0, 1000.0])
    many = Plant(rig, y0=y0, F_L0=F0)
    singles = [Plant(rig, n_legs=1, y0=y0[i : i + 1], F_L0=F0[i : i + 1]) for i in range(4)]
    lim = many.c.spool_limit
    for k in range(100):
        t = k * 1e-3
        u = lim * np.sin(2 * math.pi * np.array([3.0, 5.0, 8.0, 13.0]) * t)
        F = F0 + 500 * np.cos(2 * math.pi * 2 * t)
        many.advance(u, F, 1e-3)
        for i, s in enumerate(singles):
            s.advance(u[i : i + 1], F[i : i + 1], 1e-3)
    for i, s in enumerate(singles):
        np.testing.assert_allclose(many.x[i], s.x[0], rtol=1e-12, atol=1e-15)
    assert many.clamp_events == sum(s.clamp_events for s in singles)


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_advance_is_rk4_steps_with_shortened_last(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    """advance(T) = full stable steps of rk4_step and one shorter last step, same inputs."""
    rig = variant(volume_model=volume_model, spool_model=spool_model)
    plant = Plant(rig, n_legs=3, y0=np.array([0.0, 1.0, -1.0]))
    c = plant.c
    dt = stable_step(c)
    T = 3.4 * dt
    u = np.array([1e-3, -2e-3, 5e-3])
    F = np.array([100.0, -4000.0, 6000.0])
    x = plant.x.copy()
    for h in (dt, dt, dt, T - 3 * dt):
        x, _ = rk4_step(c, x, u, F, h)
    got = plant.advance(u, F, T)
    scale = np.abs(x).max(axis=0) + 1e-30
    np.testing.assert_allclose(got, x, rtol=1e-11, atol=1e-12 * scale.max())
    assert plant.t_s == pytest.approx(T)
    # zero duration is a no-op
    before = plant.x.copy()
    np.testing.assert_array_equal(plant.advance(u, F, 0.0), before)


# --- step size -------------------------------------------------------------------------------


def _jacobian(c: CylinderCoefficients, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    h = np.array([1e-7, 1e-7, 1.0, 1.0, 1e-10, 1e-6])
    J = np.zeros((6, 6))
    for j in range(6):
        xp, xm = x.copy(), x.copy()
        xp[0, j] += h[j]
        xm[0, j] -= h[j]
        J[:, j] = (derivatives(c, xp, u, np.zeros(1)) - derivatives(c, xm, u, np.zeros(1)))[0]
        J[:, j] /= 2 * h[j]
    return J


def _rk4_amplification(z: np.ndarray) -> np.ndarray:
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_stable_step_keeps_every_linearised_mode_stable(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    """At the stiffest states (stroke ends, full spool, zero pressure drops) every eigenvalue of
    the numerical Jacobian times stable_step lies inside RK4's stability region, and the rates
    of mode_rates bound the eigenvalues."""
    c = coefficients(variant(volume_model=volume_model, spool_model=spool_model))
    dt = stable_step(c)
    rates = mode_rates(c)
    bound = max(rates.values())
    L = c.stroke
    ys = [0.0] if volume_model == "constant" else [-L / 2, 0.0, L / 2]
    worst = 0.0
    for y in ys:
        for xv in (-c.spool_limit, -1e-4, 1e-4, c.spool_limit):
            for p1 in (c.p_0, c.p_0 + 1e3, 0.5 * c.p_s, c.p_s - 1e3, c.p_s):
                for p2 in (c.p_0, c.p_0 + 1e3, 0.5 * c.p_s, c.p_s - 1e3, c.p_s):
                    x = np.array([[y, 0.0, p1, p2, xv, 0.0]])
                    ev = np.linalg.eigvals(_jacobian(c, x, np.array([xv])))
                    worst = max(worst, float(np.abs(ev).max()))
                    # RK4 may not grow faster than the true mode (tiny positive
                    # eigenvalues appear off equilibrium, e.g. at the stroke ends)
                    growth = np.maximum(1.0, np.exp(ev.real * dt))
                    assert np.all(_rk4_amplification(ev * dt) <= growth * (1 + 1e-9))
    assert worst <= bound * 1.001
    assert worst >= 0.9 * bound  # the bound is tight, not a blind margin
    assert dt * rates["spool"] <= 1.0 + 1e-12
    assert dt * rates["hydraulic"] <= 1.0 + 1e-12


def test_stable_step_values_for_the_paper_rig() -> None:
    """Constant volumes, 0.1 bar regularisation: the pressure mode (~3200 1/s) bounds the step.

    (With a 1 bar regularisation the mode is sqrt(10) slower, ~1000 1/s, and the 100 Hz spool
    bounds the step at 1.6 ms instead.)
    """
    c = coefficients(load_rig())
    r = mode_rates(c)
    assert r["spool"] == pytest.approx(2 * math.pi * 100)
    assert r["hydraulic"] == pytest.approx(hydraulic_natural_frequency(c, np.zeros(1))[0])
    assert 2900 < r["pressure_1"] < 3500
    assert stable_step(c) == pytest.approx(2.0 / max(r["pressure_1"], r["pressure_2"]))
    slow = mode_rates(coefficients(load_rig(), dp_reg_pa=1e5))
    assert r["pressure_1"] == pytest.approx(slow["pressure_1"] * math.sqrt(10), rel=0.02)


# --- Plant API -------------------------------------------------------------------------------


def test_plant_starts_at_rest_with_steady_pressures() -> None:
    rig = load_rig()
    F0 = np.array([0.0, 1000.0, -2000.0, 6000.0])
    plant = Plant(rig, y0=np.array([0.1, 0.2, 0.3, 0.4]), F_L0=F0)
    assert plant.x.shape == (rig.n_legs, 6)
    p1, p2 = steady_pressures(plant.c, F0)
    np.testing.assert_array_equal(plant.x[:, P1], p1)
    np.testing.assert_array_equal(plant.x[:, P2], p2)
    assert not plant.x[:, [YDOT, XV, XV_DOT]].any()
    m = plant.measurements()
    assert set(m) == {"y", "ydot", "p1", "p2", "xv"}
    np.testing.assert_array_equal(m["y"], [0.1, 0.2, 0.3, 0.4])
    m["y"][0] = 99.0
    assert plant.x[0, Y] == 0.1  # measurements are copies
    assert plant.dt_max_s == stable_step(plant.c)


def _bad_rig_cases(rig: RigParams) -> list[tuple[dict, str]]:
    return [
        ({"n_legs": 0}, "n_legs"),
        ({"y0": np.zeros(3)}, r"y0: expected shape \(4,\)"),
        ({"F_L0": np.array([0.0, 0.0, math.inf, 0.0])}, "F_L0: must be finite"),
        ({"F_L0": np.full(4, 1e9)}, "F_L: the cylinder holds"),
    ]


def test_plant_rejects_bad_construction() -> None:
    rig = load_rig()
    for kwargs, msg in _bad_rig_cases(rig):
        with pytest.raises(ConfigError, match=msg):
            Plant(rig, **kwargs)
    with pytest.raises(ConfigError, match=r"y0: must lie within the stroke"):
        Plant(variant(volume_model="stroke"), y0=np.full(4, 2.3))


def test_advance_rejects_bad_inputs() -> None:
    plant = Plant(load_rig())
    with pytest.raises(ConfigError, match=r"u_cmd: expected shape \(4,\)"):
        plant.advance(np.zeros(2), np.zeros(4), 1e-3)
    with pytest.raises(ConfigError, match="F_L: must be finite"):
        plant.advance(np.zeros(4), np.full(4, math.nan), 1e-3)
    with pytest.raises(ConfigError, match="duration_s"):
        plant.advance(np.zeros(4), np.zeros(4), -1e-3)
    with pytest.raises(ConfigError, match="dt_s"):
        rk4_step(plant.c, plant.x, np.zeros(4), np.zeros(4), 0.0)
    with pytest.raises(ConfigError, match=r"x: expected shape"):
        rk4_step(plant.c, plant.x[:, :4], np.zeros(4), np.zeros(4), 1e-4)


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_advance_lists_is_advance_bit_for_bit(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    """The list form: same state, time and clamp count as `advance`, its rows new lists."""
    rig = variant(volume_model=volume_model, spool_model=spool_model)
    a = Plant(rig, n_legs=3, y0=np.array([0.0, 1.0, -1.0]))
    b = Plant(rig, n_legs=3, y0=np.array([0.0, 1.0, -1.0]))
    lim = rig.valve.spool_limit
    x_obj = b.x
    for k, T in enumerate([2e-3, 2e-3, 0.7e-3, 0.0, 3.1e-3] * 4):
        u = np.array([1.5 * lim, -lim * math.sin(k), 0.3 * lim])  # one beyond the limit
        F = np.array([100.0 * k, -4000.0, 6000.0 * math.cos(k)])
        want = a.advance(u, F, T)
        rows = b.advance_lists(u.tolist(), tuple(F.tolist()), T)
        np.testing.assert_array_equal(np.array(rows), want)
        np.testing.assert_array_equal(b.x, want)
        assert (b.t_s, b.clamp_events) == (a.t_s, a.clamp_events)
        rows[0][0] = math.nan  # the caller's lists: the plant's state is its own
        assert math.isfinite(b.x[0, 0])
    assert b.x is x_obj


def test_advance_lists_rejects_bad_inputs() -> None:
    plant = Plant(load_rig())
    before = plant.x.copy()
    with pytest.raises(ConfigError, match=r"u_cmd: expected 4 values, got 3"):
        plant.advance_lists([0.0] * 3, [0.0] * 4, 1e-3)
    with pytest.raises(ConfigError, match=r"F_L: expected 4 values, got 5"):
        plant.advance_lists([0.0] * 4, [0.0] * 5, 1e-3)
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ConfigError, match="u_cmd: must be finite"):
            plant.advance_lists([0.0, bad, 0.0, 0.0], [0.0] * 4, 1e-3)
        with pytest.raises(ConfigError, match="F_L: must be finite"):
            plant.advance_lists([0.0] * 4, [0.0, 0.0, 0.0, bad], 1e-3)
    # the two inputs are summed together: non-finite sums that cancel still name the first
    with pytest.raises(ConfigError, match="u_cmd: must be finite"):
        plant.advance_lists([0.0, math.inf, 0.0, 0.0], [0.0, -math.inf, 0.0, 0.0], 1e-3)
    for duration_s in (-1e-3, math.nan, math.inf, -math.inf):
        with pytest.raises(ConfigError, match="duration_s"):
            plant.advance_lists([0.0] * 4, [0.0] * 4, duration_s)
    np.testing.assert_array_equal(plant.x, before)
    # finite values whose sum overflows are accepted (the sum is only the fast path)
    plant.advance_lists([0.0] * 4, [1e308, 1e308, 0.0, 0.0], 0.0)
