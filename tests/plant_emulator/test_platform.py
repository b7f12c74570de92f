"""Tests of plant_emulator.platform: the platform on B5 driven by the four hydraulic legs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hil.config import SpoolModel, VolumeModel, load_rig
from hil.errors import ConfigError, KinematicsError
from hil.kinematics import (
    internal_force,
    jacobian_omega,
    leg_geometry,
    leg_strokes,
    rotation_matrix,
    rpy_rate_matrix,
)
from plant_emulator.hydraulics import P1, P2, XV, XV_DOT, YDOT, Y
from plant_emulator.integrator import _clamp, mode_rates, pressure_bounds, stable_step
from plant_emulator.platform import (
    CoupledPlant,
    PlatformParams,
    coupled_derivatives,
    coupled_stable_step,
    gravity_torque,
    inertia_world,
    platform_mode_rates,
    potential_energy,
)
from tests.plant_emulator.rigs import MODELS, variant

RNG = np.random.default_rng(3)
DEG = math.pi / 180
TILT = np.array([5.0, -3.0, 2.0]) * DEG


def _hydraulic_energy(plant: CoupledPlant) -> float:
    """Stored compression energy sum xi p^2 / 2 (constant volumes: xi is constant)."""
    c, x = plant.c, plant.x
    xi1, xi2 = c.V01 / c.E + c.hose1, c.V02 / c.E + c.hose2
    return float(0.5 * (xi1 * x[:, P1] ** 2 + xi2 * x[:, P2] ** 2).sum())


def _kinetic_energy(plant: CoupledPlant) -> float:
    w = plant.omega
    return float(0.5 * w @ inertia_world(plant.params, rotation_matrix(plant.rpy)) @ w)


def _applied_torque(plant: CoupledPlant) -> np.ndarray:
    """Leg forces' and gravity's torque about B5, N m."""
    R = rotation_matrix(plant.rpy)
    return plant.jacobian_omega().T @ plant.leg_forces() + gravity_torque(plant.params, R)


def _momentum(plant: CoupledPlant) -> np.ndarray:
    """Angular momentum about B5 in the base frame, I_w omega, N m s."""
    return inertia_world(plant.params, rotation_matrix(plant.rpy)) @ plant.omega


# --- platform parameters ---------------------------------------------------------------------


def test_box_inertia_about_b5() -> None:
    p = PlatformParams(mass_kg=1200.0, size_m=(2.0, 3.0, 0.4), com_height_m=0.2)
    m, d2 = 1200.0, 1200.0 * 0.04
    expect = [m * (9 + 0.16) / 12 + d2, m * (4 + 0.16) / 12 + d2, m * (4 + 9) / 12]
    np.testing.assert_allclose(p.inertia_b5, expect, rtol=1e-15)
    q = PlatformParams(inertia_kgm2=(1.0, 2.0, 3.0), com_height_m=0.0)
    np.testing.assert_allclose(q.inertia_b5, [1.0, 2.0, 3.0])


def test_gravity_torque_tips_and_matches_the_potential() -> None:
    p = PlatformParams()
    tau = gravity_torque(p, rotation_matrix([3 * DEG, 0.0, 0.0]))
    assert tau[0] > 0  # a centre of mass above B5 tips a rolled platform further
    assert tau[0] == pytest.approx(p.mass_kg * p.gravity_mps2 * p.com_height_m * math.sin(3 * DEG))
    hanging = PlatformParams(com_height_m=-0.1)  # centre of mass below B5: restoring
    assert gravity_torque(hanging, rotation_matrix([3 * DEG, 0.0, 0.0]))[0] < 0
    h = 1e-5
    for rpy in RNG.uniform(-0.2, 0.2, (5, 3)):
        w = RNG.normal(size=3)
        rate = np.linalg.solve(rpy_rate_matrix(rpy), w)
        dV = (
            potential_energy(p, rotation_matrix(rpy + h * rate))
            - potential_energy(p, rotation_matrix(rpy - h * rate))
        ) / (2 * h)
        scale = p.mass_kg * p.gravity_mps2 * p.com_height_m  # 2.9 kJ
        assert dV == pytest.approx(-gravity_torque(p, rotation_matrix(rpy)) @ w, abs=1e-8 * scale)


# --- equilibrium, energy, momentum ------------------------------------------------------------


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_at_rest_balancing_gravity_stays_put(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    """Tilted, preloaded, valves closed, no leakage: the static pressures hold the pose."""
    rig = variant(volume_model=volume_model, spool_model=spool_model, lossless=True)
    plant = CoupledPlant(rig, rpy0=TILT, preload_n=5000.0)
    x0 = plant.x.copy()
    assert np.linalg.norm(_applied_torque(plant)) < 1e-9  # static balance at the start
    assert internal_force(plant.geom, TILT, plant.leg_forces()) == pytest.approx(5000.0)
    assert np.linalg.norm(gravity_torque(plant.params, rotation_matrix(TILT))) > 250.0
    for _ in range(50):
        plant.advance(np.zeros(4), 2e-3)
    np.testing.assert_allclose(plant.rpy, TILT, rtol=0, atol=1e-13)
    np.testing.assert_allclose(plant.omega, 0.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(plant.x[:, P1 : P2 + 1], x0[:, P1 : P2 + 1], rtol=1e-12)
    np.testing.assert_allclose(plant.x[:, Y], x0[:, Y], rtol=0, atol=1e-13)
    assert plant.clamp_events == 0
    assert plant.t_s == pytest.approx(0.1)


def test_energy_is_conserved_without_losses() -> None:
    """k_f = C_i = C_e = 0, valves closed: kinetic + gravity + compression energy is constant.

    The motion exchanges the initial kinetic energy K0 with the oil's compression (the
    platform's hydraulic oscillation) and gravity; the drift is RK4's, a small part of K0.
    """
    rig = variant(spool_model="ideal", lossless=True)
    plant = CoupledPlant(rig, rpy0=[0.03, 0.02, 0.01], omega0=[0.05, -0.03, 0.01])

    def energy() -> float:
        R = rotation_matrix(plant.rpy)
        return _kinetic_energy(plant) + potential_energy(plant.params, R) + _hydraulic_energy(plant)

    E0, K0 = energy(), _kinetic_energy(plant)
    drift, K_min = 0.0, K0
    for _ in range(100):
        plant.advance(np.zeros(4), 2e-3)
        drift = max(drift, abs(energy() - E0))
        K_min = min(K_min, _kinetic_energy(plant))
    assert K_min < 0.2 * K0  # the energy really moved into the oil
    assert drift < 1e-3 * K0


def test_angular_momentum_changes_by_the_applied_torque_impulse() -> None:
    """d(I_w omega)/dt = J_w^T F + tau_g (Euler with the gyroscopic term): integrated by Simpson
    over the run, with the legs' forces, a valve open and a fast spin."""
    rig = variant(spool_model="ideal")
    plant = CoupledPlant(rig, rpy0=TILT, omega0=[0.2, -0.1, 0.3])
    half = 2.5e-4
    u = np.array([2e-4, -1e-4, 0.0, 1e-4])
    H0 = _momentum(plant)
    taus = [_applied_torque(plant)]
    for _ in range(400):  # 0.2 s
        plant.advance(u, half)
        taus.append(_applied_torque(plant))
    t = np.array(taus)
    impulse = half / 3 * (t[0:-1:2] + 4 * t[1::2] + t[2::2]).sum(axis=0)
    dH = _momentum(plant) - H0
    assert np.linalg.norm(dH) > 50.0  # far more than the gyroscopic term's share
    np.testing.assert_allclose(dH, impulse, rtol=0, atol=1e-6 * np.abs(t).max())


# --- legs follow the platform ---------------------------------------------------------------


def test_leg_states_follow_the_platform_pose() -> None:
    plant = CoupledPlant(load_rig(), rpy0=TILT, omega0=[0.05, 0.02, -0.03])
    for k in range(20):
        plant.advance(1e-4 * np.array([1.0, -1.0, 0.5, math.sin(k)]), 2e-3)
    rpy, w = plant.rpy, plant.omega
    np.testing.assert_allclose(plant.x[:, Y], leg_strokes(plant.geom, rpy), rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        plant.x[:, YDOT], jacobian_omega(plant.geom, rpy) @ w, rtol=0, atol=1e-15
    )
    m = plant.measurements()
    for key, col in (("y", Y), ("ydot", YDOT), ("p1", P1), ("p2", P2), ("xv", XV)):
        np.testing.assert_array_equal(m[key], plant.x[:, col])


def test_reference_leg_rates_are_the_time_derivatives() -> None:
    """dx[:, Y] and dx[:, YDOT] of coupled_derivatives differentiate y(q), ydot(q) along dq."""
    plant = CoupledPlant(load_rig(), rpy0=TILT)
    geom = plant.geom
    q = np.concatenate([TILT, [0.3, -0.2, 0.4]])
    x = plant.x.copy()
    x[:, P1] += RNG.uniform(-1e6, 1e6, 4)  # unbalanced: the platform accelerates
    dq, dx = coupled_derivatives(plant.c, geom, plant.params, q, x, np.zeros(4))
    h = 1e-6

    def y_ydot(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return leg_strokes(geom, s[:3]), jacobian_omega(geom, s[:3]) @ s[3:]

    (yp, vp), (ym, vm) = y_ydot(q + h * dq), y_ydot(q - h * dq)
    np.testing.assert_allclose(dx[:, Y], (yp - ym) / (2 * h), rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(dx[:, YDOT], (vp - vm) / (2 * h), rtol=1e-6, atol=1e-9)


def test_a_step_on_one_valve_tilts_the_platform() -> None:
    """Leg 1's valve opens: leg 1 extends, so corner B1 (-x, -y) rises: roll < 0, pitch > 0;
    the diagonal leg 3 gives way, and the legs start fighting (the internal force grows)."""
    plant = CoupledPlant(load_rig())
    y0 = plant.x[:, Y].copy()
    z0 = leg_geometry(plant.geom, rotation_matrix(plant.rpy))[0][0, 2]
    f0 = plant.internal_force()
    for _ in range(25):
        plant.advance(np.array([2e-4, 0.0, 0.0, 0.0]), 2e-3)
    dy = plant.x[:, Y] - y0
    roll, pitch, _ = plant.rpy
    assert dy[0] > 1e-3 and dy[2] < -1e-3
    assert roll < 0 and pitch > 0
    assert leg_geometry(plant.geom, rotation_matrix(plant.rpy))[0][0, 2] > z0 + 1e-3
    assert plant.internal_force() > f0 + 1000.0
    assert plant.clamp_events == 0


# --- integration -----------------------------------------------------------------------------


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_fast_path_matches_the_reference(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    rig = variant(volume_model=volume_model, spool_model=spool_model, hoses={"l9": 0.5})
    plant = CoupledPlant(rig)
    c = plant.c
    for _ in range(10):
        q = np.concatenate([RNG.uniform(-0.2, 0.2, 3), RNG.uniform(-1, 1, 3)])
        x = np.empty((4, 6))
        x[:, Y : YDOT + 1] = RNG.normal(size=(4, 2))  # ignored: they follow from q
        x[:, P1 : P2 + 1] = RNG.uniform(0, 21e6, (4, 2))
        x[:, XV] = RNG.uniform(-1.2, 1.2, 4) * c.spool_limit
        x[:, XV_DOT] = RNG.uniform(-1, 1, 4)
        u = RNG.uniform(-1.2, 1.2, 4) * c.spool_limit
        dq_ref, dx_ref = coupled_derivatives(c, plant.geom, plant.params, q, x, u)
        u1, u2, u3, u4 = np.clip(u, -c.spool_limit, c.spool_limit).tolist()
        l1, l2, l3, l4 = (tuple(row) for row in x[:, P1:].tolist())
        d = plant._kernel.rates((tuple(q.tolist()), l1, l2, l3, l4), (u1, u2, u3, u4))
        dq, dx = np.array(d[0]), np.array(d[1:])
        np.testing.assert_allclose(dq, dq_ref, rtol=1e-12, atol=1e-12 * np.abs(dq_ref).max())
        ref = dx_ref[:, P1:]
        np.testing.assert_allclose(dx, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("volume_model", ["constant", "stroke"])
def test_advance_is_rk4_of_the_reference(volume_model: VolumeModel) -> None:
    """advance(T) = full RK4 steps of coupled_derivatives and a shorter last one."""
    plant = CoupledPlant(variant(volume_model=volume_model), rpy0=TILT, omega0=[0.1, 0, -0.1])
    c, geom, p = plant.c, plant.geom, plant.params
    dt = plant.dt_max_s
    u = np.array([1e-3, -5e-4, 2e-4, 0.0])
    q, x = plant.q.copy(), plant.x.copy()

    def f(s: np.ndarray) -> np.ndarray:
        dq, dx = coupled_derivatives(c, geom, p, s[:6], s[6:].reshape(4, 6), u)
        return np.concatenate([dq, dx.ravel()])

    s = np.concatenate([q, x.ravel()])
    for h in (dt, dt, dt, 0.4 * dt):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    plant.advance(u, 3.4 * dt)
    np.testing.assert_allclose(plant.q, s[:6], rtol=1e-11, atol=1e-14)
    got, ref = plant.x[:, P1:], s[6:].reshape(4, 6)[:, P1:]
    np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-12 * np.abs(ref).max())
    assert plant.t_s == pytest.approx(3.4 * dt)
    before = plant.x.copy()
    np.testing.assert_array_equal(plant.advance(u, 0.0), before)


@pytest.mark.parametrize("spool_model", ["ideal", "second_order"])
def test_advance_clamps_each_substep_like_the_reference(spool_model: SpoolModel) -> None:
    """From pressures at the relief and tank bounds and a spool racing to its stop: every
    substep is RK4 of coupled_derivatives followed by `integrator._clamp`, counts included."""
    plant = CoupledPlant(variant(spool_model=spool_model), rpy0=TILT, omega0=[0.1, 0, -0.1])
    c, geom, p = plant.c, plant.geom, plant.params
    p_lo, p_hi = pressure_bounds(c)
    lim = c.spool_limit
    u = np.array([1.5, -1.5, 0.7, -0.2]) * lim
    plant.x[:, P1] = [p_hi - 1e3, p_lo + 1e3, p_hi - 1e3, 0.5 * p_hi]
    plant.x[:, P2] = [p_lo + 1e3, p_hi - 1e3, 0.5 * p_hi, p_lo + 1e3]
    if spool_model == "ideal":
        plant.x[:, XV], plant.x[:, XV_DOT] = np.clip(u, -lim, lim), 0.0
    else:
        plant.x[:, XV], plant.x[:, XV_DOT] = [0.99 * lim, -0.99 * lim, 0.0, 0.0], [50, -50, 0, 0]
    s = np.concatenate([plant.q, plant.x.ravel()])

    def f(s: np.ndarray) -> np.ndarray:
        dq, dx = coupled_derivatives(c, geom, p, s[:6], s[6:].reshape(4, 6), u)
        return np.concatenate([dq, dx.ravel()])

    dt = plant.dt_max_s
    n_ref = 0
    for h in (dt, dt, dt, 0.4 * dt):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        n_ref += _clamp(c, s[6:].reshape(4, 6), p_lo, p_hi)  # a view: clamps s in place
    plant.advance(u, 3.4 * dt)
    assert n_ref > 0
    assert plant.clamp_events == n_ref
    np.testing.assert_allclose(plant.q, s[:6], rtol=1e-11, atol=1e-14)
    got, ref = plant.x, s[6:].reshape(4, 6)
    np.testing.assert_allclose(got[:, P1:], ref[:, P1:], rtol=1e-11, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_array_equal(np.abs(got[:2, XV]), lim)  # at the stops (or clip(u_cmd))


def _coupled_jacobian(
    plant: CoupledPlant, q: np.ndarray, x: np.ndarray, u: np.ndarray
) -> np.ndarray:
    """Numerical Jacobian over the 22 states: q and each leg's p1, p2, xv, xv_dot."""
    c, geom, p = plant.c, plant.geom, plant.params
    steps = [1e-7] * 6 + [1.0, 1.0, 1e-10, 1e-6] * 4

    def f(z: np.ndarray) -> np.ndarray:
        xx = x.copy()
        xx[:, P1:] = z[6:].reshape(4, 4)
        dq, dx = coupled_derivatives(c, geom, p, z[:6], xx, u)
        return np.concatenate([dq, dx[:, P1:].ravel()])

    z0 = np.concatenate([q, x[:, P1:].ravel()])
    J = np.empty((22, 22))
    for j, h in enumerate(steps):
        zp, zm = z0.copy(), z0.copy()
        zp[j] += h
        zm[j] -= h
        J[:, j] = (f(zp) - f(zm)) / (2 * h)
    return J


@pytest.mark.parametrize("volume_model", ["constant", "stroke"])
def test_stable_step_keeps_the_coupled_modes_stable(volume_model: VolumeModel) -> None:
    """Every eigenvalue of the linearised coupled plant times dt_max_s lies inside RK4's
    stability region, at poses across the workspace (the largest strokes: the stiffest
    chambers), full and small spool openings and near-zero pressure drops."""
    plant = CoupledPlant(variant(volume_model=volume_model))
    c, dt = plant.c, plant.dt_max_s
    lim = np.asarray(plant.geom.rpy_limit_rad)
    rates = platform_mode_rates(c, plant.geom, plant.params)
    bound = max(*rates.values(), mode_rates(c)["spool"])
    worst = 0.0
    for rpy in (np.zeros(3), lim, lim * [1, -1, -1], lim * [-1, 1, 0]):
        for xv in (-c.spool_limit, 1e-4, c.spool_limit):
            for p1, p2 in ((7e6, 14e6), (c.p_s - 1e3, c.p_0 + 1e3), (c.p_0 + 1e3, c.p_s - 1e3)):
                x = plant.x.copy()
                x[:, P1], x[:, P2], x[:, XV] = p1, p2, xv
                q = np.concatenate([rpy, np.zeros(3)])
                ev = np.linalg.eigvals(_coupled_jacobian(plant, q, x, np.full(4, xv)))
                worst = max(worst, float(np.abs(ev).max()))
                z = ev * dt
                amp = np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)
                assert np.all(amp <= np.maximum(1.0, np.exp(ev.real * dt)) * (1 + 1e-9))
    assert worst <= 1.01 * bound
    assert worst >= 0.5 * bound  # the bound is not a blind margin (the travel has 1.5)


def test_leaving_the_travel_is_counted() -> None:
    plant = CoupledPlant(load_rig())
    assert plant.travel_m == pytest.approx(
        1.5 * np.abs(leg_strokes(plant.geom, plant.geom.rpy_limit_rad)).max(), rel=0.05
    )
    plant.advance(np.zeros(4), 2e-3)
    assert plant.travel_events == 0
    plant.q[:3] = [40 * DEG, 0.0, 0.0]  # far outside the workspace: no end stops, only a count
    plant.advance(np.zeros(4), 2e-3)
    assert plant.travel_events == 1
    assert np.all(np.isfinite(plant.x))


def test_platform_rate_for_the_paper_rig() -> None:
    """At neutral J_w's columns are orthogonal: omega^2 = 4 k_h j^2 / I for roll and pitch;
    the workspace maximum is a little above it; the legs' own pressure mode (0.1 bar orifice
    regularisation) bounds the shipped step, as for a single leg."""
    plant = CoupledPlant(load_rig())
    c = plant.c
    k_h = c.A6**2 / (c.V01 / c.E) + c.A7**2 / (c.V02 / c.E)
    Jw = jacobian_omega(plant.geom, np.zeros(3))
    inertia = plant.params.inertia_b5
    w_neutral = [math.sqrt(k_h * float(Jw[:, k] @ Jw[:, k]) / inertia[k]) for k in range(3)]
    rates = platform_mode_rates(c, plant.geom, plant.params)
    assert max(w_neutral) <= rates["platform"] < 1.2 * max(w_neutral)
    assert 100 < rates["platform"] < 150  # rad/s: about 20 Hz with the 2000 kg platform
    assert plant.dt_max_s == pytest.approx(stable_step(c))
    assert plant.dt_max_s < 1 / rates["platform"]
    assert coupled_stable_step(c, plant.geom, plant.params) == plant.dt_max_s


# --- API -------------------------------------------------------------------------------------


def test_leg_forces_and_internal_force_of_the_state() -> None:
    """leg_forces is the column expression bit for bit; internal_force of given forces is
    that of leg_forces, and it is n . F."""
    plant = CoupledPlant(load_rig(), rpy0=TILT)
    c = plant.c
    plant.x[:, YDOT] = RNG.uniform(-1, 1, 4)
    plant.x[:, P1 : P2 + 1] = RNG.uniform(0, 21e6, (4, 2))
    F = plant.leg_forces()
    assert F.shape == (4,)
    ref = c.A6 * plant.x[:, P1] - c.A7 * plant.x[:, P2] - c.k_f * plant.x[:, YDOT]
    assert F.tolist() == ref.tolist()
    f = plant.internal_force()
    assert plant.internal_force(F.tolist()) == f
    assert f == pytest.approx(internal_force(plant.geom, TILT, F), rel=1e-12)
    assert plant.internal_force([1.0, 0.0, 0.0, 0.0]) != f


def test_bad_construction_and_inputs() -> None:
    rig = load_rig()
    with pytest.raises(ConfigError, match="n_legs"):
        CoupledPlant(dataclasses.replace(rig, n_legs=3))
    with pytest.raises(KinematicsError, match=r"roll = 30\.000 deg"):
        CoupledPlant(rig, rpy0=[30 * DEG, 0, 0])
    with pytest.raises(ConfigError, match="omega0"):
        CoupledPlant(rig, omega0=[0.0, 1.0])
    for kw, needle in (
        ({"mass_kg": 0.0}, "mass_kg"),
        ({"size_m": (1.0, 2.0)}, "size_m"),
        ({"inertia_kgm2": (1.0, -2.0, 3.0)}, "inertia_kgm2"),
        ({"gravity_mps2": -9.8}, "gravity_mps2"),
        ({"com_height_m": math.nan}, "com_height_m"),
    ):
        with pytest.raises(ConfigError, match=needle):
            PlatformParams(**kw)
    plant = CoupledPlant(rig)
    with pytest.raises(ConfigError, match=r"u_cmd: expected shape \(4,\)"):
        plant.advance(np.zeros(3), 2e-3)
    with pytest.raises(ConfigError, match="u_cmd"):
        plant.advance(np.array([0.0, math.nan, 0.0, 0.0]), 2e-3)
    with pytest.raises(ConfigError, match="duration_s"):
        plant.advance(np.zeros(4), -1e-3)
