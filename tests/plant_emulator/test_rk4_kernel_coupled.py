"""Tests of plant_emulator.rk4_kernel.CoupledRk4 and rk4_adapter.coupled_rk4.

The reference is the scalar code `platform.CoupledPlant` ran before the kernel took it over
(``_legs``, ``_rates``, ``_step`` and the substep loop of ``_integrate`` over lists, kept
here as it was): the kernel must give the same floats bit for bit, pure and compiled
(tests/hil/test_native.py runs this module in the other form too). `coupled_derivatives` is
the readable statement it approximates to rounding (tests/plant_emulator/test_platform.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.config import SpoolModel, VolumeModel
from hil.kinematics import jacobian_omega, leg_strokes
from plant_emulator.hydraulics import P1
from plant_emulator.integrator import pressure_bounds
from plant_emulator.platform import CoupledPlant, coupled_derivatives
from plant_emulator.rk4_adapter import coupled_rk4, scalar_rk4
from plant_emulator.rk4_kernel import Coupled, CoupledRk4, LegMotion, Rotation, ScalarRk4
from tests.plant_emulator.rigs import MODELS, variant

RNG = np.random.default_rng(29)


class _Reference:
    """The scalar coupled plant as `CoupledPlant` had it over lists (the bit-exact reference)."""

    def __init__(self, plant: CoupledPlant) -> None:
        g, c, p = plant.geom, plant.c, plant.params
        self.c = c
        self.leg_consts = tuple(
            (*b, *d, L0)
            for b, d, L0 in zip(
                g.platform_joints.tolist(),
                (g.centre - g.base_joints).tolist(),
                np.asarray(g.neutral_lengths, dtype=float).tolist(),
                strict=True,
            )
        )
        self.inertia = tuple(float(v) for v in p.inertia_b5)
        self.w_g = p.mass_kg * p.gravity_mps2 * p.com_height_m
        self.hydraulics = scalar_rk4(c, *pressure_bounds(c))

    def legs(self, q: list[float]) -> tuple[Rotation, list[LegMotion]]:
        roll, pitch, yaw, wx, wy, wz = q[0], q[1], q[2], q[3], q[4], q[5]
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp = math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        R = (
            cy * cp,
            cy * sp * sr - sy * cr,
            cy * sp * cr + sy * sr,
            sy * cp,
            sy * sp * sr + cy * cr,
            sy * sp * cr - cy * sr,
            -sp,
            cp * sr,
            cp * cr,
        )
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
        legs: list[LegMotion] = []
        for bx, by, bz, dx, dy, dz, L0 in self.leg_consts:
            rx = R00 * bx + R01 * by + R02 * bz
            ry = R10 * bx + R11 * by + R12 * bz
            rz = R20 * bx + R21 * by + R22 * bz
            vx, vy, vz = rx + dx, ry + dy, rz + dz
            L = math.sqrt(vx * vx + vy * vy + vz * vz)
            jx, jy, jz = (ry * dz - rz * dy) / L, (rz * dx - rx * dz) / L, (rx * dy - ry * dx) / L
            legs.append((L - L0, jx * wx + jy * wy + jz * wz, jx, jy, jz))
        return R, legs

    def rates(self, s: list[float], u_sat: list[float]) -> list[float]:
        R, legs = self.legs(s)
        c = self.c
        A6, A7, k_f = c.A6, c.A7, c.k_f
        rates = self.hydraulics.rates
        out = [0.0] * 6
        tx = ty = tz = 0.0
        k = 6
        for (y, ydot, jx, jy, jz), u in zip(legs, u_sat, strict=True):
            p1, p2, xv, xd = s[k], s[k + 1], s[k + 2], s[k + 3]
            out.extend(rates(u, 0.0, y, ydot, p1, p2, xv, xd)[P1:])
            F = A6 * p1 - A7 * p2 - k_f * ydot
            tx += jx * F
            ty += jy * F
            tz += jz * F
            k += 4
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
        wx, wy, wz = s[3], s[4], s[5]
        wg = self.w_g
        tx -= wg * R12
        ty += wg * R02
        Ix, Iy, Iz = self.inertia
        bx = R00 * wx + R10 * wy + R20 * wz
        by = R01 * wx + R11 * wy + R21 * wz
        bz = R02 * wx + R12 * wy + R22 * wz
        hx = R00 * Ix * bx + R01 * Iy * by + R02 * Iz * bz
        hy = R10 * Ix * bx + R11 * Iy * by + R12 * Iz * bz
        hz = R20 * Ix * bx + R21 * Iy * by + R22 * Iz * bz
        tx -= wy * hz - wz * hy
        ty -= wz * hx - wx * hz
        tz -= wx * hy - wy * hx
        ax = (R00 * tx + R10 * ty + R20 * tz) / Ix
        ay = (R01 * tx + R11 * ty + R21 * tz) / Iy
        az = (R02 * tx + R12 * ty + R22 * tz) / Iz
        pitch, yaw = s[1], s[2]
        cy, sy = math.cos(yaw), math.sin(yaw)
        a = (cy * wx + sy * wy) / math.cos(pitch)
        out[0] = a
        out[1] = -sy * wx + cy * wy
        out[2] = wz + math.sin(pitch) * a
        out[3] = R00 * ax + R01 * ay + R02 * az
        out[4] = R10 * ax + R11 * ay + R12 * az
        out[5] = R20 * ax + R21 * ay + R22 * az
        return out

    def step(self, s: list[float], u_sat: list[float], h: float) -> list[float]:
        f, hh = self.rates, 0.5 * h
        k1 = f(s, u_sat)
        k2 = f([a + hh * b for a, b in zip(s, k1, strict=True)], u_sat)
        k3 = f([a + hh * b for a, b in zip(s, k2, strict=True)], u_sat)
        k4 = f([a + h * b for a, b in zip(s, k3, strict=True)], u_sat)
        h6 = h / 6.0
        return [
            a + (b1 + b4 + 2.0 * (b2 + b3)) * h6
            for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)
        ]

    def integrate(
        self, q: list[float], x: np.ndarray, u_cmd: list[float], steps_s: tuple[float, ...]
    ) -> tuple[list[float], list[list[float]], int]:
        """``_integrate`` and ``_set_leg_motion``: the new ``q``, leg rows and clamp count."""
        hyd = self.hydraulics
        u_sat = [hyd.saturate(u) for u in u_cmd]
        x = x.copy()
        if hyd.ideal_spool:
            x[:, 4] = u_sat
            x[:, 5] = 0.0
        s = q + x[:, P1:].ravel().tolist()
        clamp, n_clamped = hyd.clamp, 0
        for h in steps_s:
            s = self.step(s, u_sat, h)
            for k in range(6, len(s), 4):
                s[k], s[k + 1], s[k + 2], s[k + 3], n = clamp(s[k], s[k + 1], s[k + 2], s[k + 3])
                n_clamped += n
        legs = self.legs(s[:6])[1]
        rows = [[*legs[i][:2], *s[6 + 4 * i : 10 + 4 * i]] for i in range(4)]
        return s[:6], rows, n_clamped


def _plant(volume_model: VolumeModel, spool_model: SpoolModel) -> CoupledPlant:
    """A rig where every term weighs in: tank pressure above 0, hoses, leakage."""
    rig = variant(
        volume_model=volume_model,
        spool_model=spool_model,
        fluid={"tank_pressure": 2e5},
        hoses={"l9": 0.5, "l10": 0.8},
    )
    return CoupledPlant(rig)


def _kernel(plant: CoupledPlant) -> CoupledRk4:
    c = plant.c
    return coupled_rk4(plant.geom, plant.params, scalar_rk4(c, *pressure_bounds(c)))


def _random_state(plant: CoupledPlant) -> tuple[list[float], np.ndarray, list[float]]:
    """A platform state beyond the workspace, leg states beyond every bound, commands."""
    c = plant.c
    p_lo, p_hi = pressure_bounds(c)
    q = [*RNG.uniform(-0.4, 0.4, 3).tolist(), *RNG.uniform(-2, 2, 3).tolist()]
    x = np.empty((4, 6))
    x[:, :2] = RNG.normal(size=(4, 2))  # y, ydot: not read
    x[:, P1 : P1 + 2] = RNG.uniform(p_lo - 1e6, p_hi + 1e6, (4, 2))
    x[:, 4] = RNG.uniform(-1.3, 1.3, 4) * c.spool_limit
    x[:, 5] = RNG.uniform(-50, 50, 4)
    x[0, 4] = 0.0  # the orifice edges switch at xv = 0
    u = (RNG.uniform(-1.5, 1.5, 4) * c.spool_limit).tolist()
    return q, x, u


def _coupled(q: list[float], x: np.ndarray) -> Coupled:
    a, b, c, d = (tuple(row) for row in x[:, P1:].tolist())
    return (q[0], q[1], q[2], q[3], q[4], q[5]), a, b, c, d


def _flat(s: Coupled) -> list[float]:
    return [v for part in s for v in part]


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_rates_are_the_scalar_reference(volume_model: VolumeModel, spool_model: SpoolModel) -> None:
    plant = _plant(volume_model, spool_model)
    kernel, ref = _kernel(plant), _Reference(plant)
    for _ in range(20):
        q, x, u = _random_state(plant)
        u_sat = [ref.hydraulics.saturate(v) for v in u]
        u1, u2, u3, u4 = u_sat
        got = _flat(kernel.rates(_coupled(q, x), (u1, u2, u3, u4)))
        assert got == ref.rates(q + x[:, P1:].ravel().tolist(), u_sat)


def test_rates_approximate_coupled_derivatives() -> None:
    plant = _plant("stroke", "second_order")
    kernel = _kernel(plant)
    q, x, u = _random_state(plant)
    lim = plant.c.spool_limit
    u1, u2, u3, u4 = np.clip(u, -lim, lim).tolist()
    q_a, u_a = np.array(q), np.array(u)
    dq_ref, dx_ref = coupled_derivatives(plant.c, plant.geom, plant.params, q_a, x, u_a)
    d = kernel.rates(_coupled(q, x), (u1, u2, u3, u4))
    np.testing.assert_allclose(d[0], dq_ref, rtol=1e-12, atol=1e-12 * np.abs(dq_ref).max())
    ref = dx_ref[:, P1:]
    np.testing.assert_allclose(d[1:], ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_advance_rows_is_the_reference_substep_loop(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    """Same platform state, leg rows and clamp count, bit for bit, with clamps on the way."""
    plant = _plant(volume_model, spool_model)
    kernel, ref = _kernel(plant), _Reference(plant)
    dt = plant.dt_max_s
    n_total = 0
    for steps in ((dt, dt, dt, 0.4 * dt), (0.3 * dt,)):
        for _ in range(5):
            q, x, u = _random_state(plant)
            q_ref, rows_ref, n_ref = ref.integrate(list(q), x, u, steps)
            rows = x.tolist()
            old = list(rows)
            n = kernel.advance_rows(q, rows, u, steps)
            assert (q, rows, n) == (q_ref, rows_ref, n_ref)
            assert all(new is not row for new, row in zip(rows, old, strict=True))
            n_total += n
    assert n_total > 0


def test_advance_rows_without_substeps_sets_the_leg_motion_only() -> None:
    """No substeps: ``q`` and the hydraulic columns stay (an ideal spool too), ``y``,
    ``ydot`` are those of the pose, nothing is clamped."""
    plant = _plant("constant", "ideal")
    kernel, ref = _kernel(plant), _Reference(plant)
    q, x, u = _random_state(plant)
    rows, q0 = x.tolist(), list(q)
    assert kernel.advance_rows(q, rows, u, ()) == 0
    assert q == q0
    legs = ref.legs(q)[1]
    assert rows == [[*leg[:2], *row[P1:]] for leg, row in zip(legs, x.tolist(), strict=True)]


def test_motion_is_the_legs_kinematics() -> None:
    plant = _plant("constant", "second_order")
    kernel, ref = _kernel(plant), _Reference(plant)
    for _ in range(10):
        lim = np.asarray(plant.geom.rpy_limit_rad)  # the workspace: the kinematics checks it
        q = [*(RNG.uniform(-1, 1, 3) * lim).tolist(), *RNG.uniform(-2, 2, 3).tolist()]
        roll, pitch, yaw, wx, wy, wz = q
        m = kernel.motion((roll, pitch, yaw, wx, wy, wz))
        assert list(m) == ref.legs(q)[1]
        rpy, w = np.array(q[:3]), np.array(q[3:])
        J = jacobian_omega(plant.geom, rpy)
        np.testing.assert_allclose([leg[0] for leg in m], leg_strokes(plant.geom, rpy), atol=1e-14)
        np.testing.assert_allclose([leg[2:] for leg in m], J, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose([leg[1] for leg in m], J @ w, rtol=1e-12, atol=1e-14)


def test_adapter_reads_the_geometry_and_the_platform() -> None:
    plant = _plant("stroke", "second_order")
    ref = _Reference(plant)
    hyd = ref.hydraulics
    kernel = coupled_rk4(plant.geom, plant.params, hyd)
    assert kernel.legs == ref.leg_consts
    assert kernel.inertia == ref.inertia
    assert kernel.w_g == ref.w_g
    assert kernel.hydraulics is hyd
    assert isinstance(kernel.hydraulics, ScalarRk4)
    with pytest.raises(AttributeError):  # its attributes only, pure as compiled
        setattr(kernel, "w_g_nm", 1.0)  # noqa: B010
