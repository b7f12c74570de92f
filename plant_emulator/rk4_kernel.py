"""Scalar RK4 of `hydraulics.derivatives` for the emulator's inner loops (compiled by mypyc).

`hydraulics.derivatives` is the readable statement of eqs. (3)-(5) over ``(N, 6)`` arrays and
`integrator.rk4_step` its RK4 step with the clamps. At 4 legs their cost is numpy's per-call
overhead, not arithmetic (16 right-hand sides per 2 ms period), so `ScalarRk4` computes the
same thing over Python floats: `ScalarRk4.advance_rows` integrates `integrator.Plant`'s
independent legs, and `CoupledRk4.advance_rows` the substeps of `platform.CoupledPlant`, whose
legs (`ScalarRk4.rates`, `ScalarRk4.clamp`) are coupled through the platform in every stage
(`platform.coupled_derivatives`). The tests check both against the reference.

This module imports the standard library only, so that mypyc can compile it (`hil.native`):
`ScalarRk4` and `CoupledRk4` are then native classes, their coefficients C doubles and their
methods C functions calling each other on unboxed floats (fixed-length tuples are C structs:
the coupled state is a tuple of tuples, no list inside the substep loop), with the same
floating-point operations in the same order as the ``.py`` (bit for bit the same results,
pure or compiled). Written for that: no closures or callables held, typed attributes,
``list``/``tuple`` arguments, ``math.pow`` rather than ``**`` (which mypyc leaves to a call on
boxed floats). `rk4_adapter.scalar_rk4` builds `ScalarRk4` from a
`hydraulics.CylinderCoefficients`, `rk4_adapter.coupled_rk4` `CoupledRk4` from the geometry
and the platform.
"""

from __future__ import annotations

import math
from typing import TypeAlias

LegState: TypeAlias = tuple[float, float, float, float, float, float]
"""One leg's state or its time derivative, the columns of `hydraulics.STATE_NAMES`."""
Clamped: TypeAlias = tuple[float, float, float, float, int]
"""``(p1, p2, xv, xv_dot, n)``: the clamped values and how many of them were clamped."""


class ScalarRk4:
    """Classical RK4 of one leg's eqs. (3)-(5) over floats, with the clamps.

    The arithmetic of `integrator.rk4_step` substep after substep (stages, the
    ``(k1 + k4) + 2 (k2 + k3)`` sum, clamping), computed leg by leg over floats, so a 2 ms
    period of 4 legs and 4 substeps costs no numpy call. `rates` is the right-hand side of
    `hydraulics.derivatives`: eq. (5), eqs. (3)-(4) with the orifice flows of eqs. (1)-(2)
    (`hydraulics.orifice_flows`, regularised square root) and the compliances of
    `hydraulics.compliances`, and the spool model.

    Built from plain numbers, the fields of `hydraulics.CylinderCoefficients` by name
    (keyword only), by `rk4_adapter.scalar_rk4`.

    Parameters
    ----------
    A6, A7 : float
        Piston and rod side areas, m^2.
    k_f, M_a : float
        Viscous friction (N s/m) and moving mass (kg), eq. (5).
    Ci, Ce : float
        Internal and external leakage coefficients, m^3/(s Pa).
    p_0, p_s : float
        Tank and supply pressure, Pa.
    k5, k6 : float
        Orifice gains of eqs. (1)-(2), m^2/(s sqrt(Pa)) (`CylinderCoefficients.k5`, ``k6``).
    dp_reg : float
        Regularisation pressure of the orifice square root, Pa.
    E : float
        Bulk modulus, Pa.
    V01, V02 : float
        Chamber volumes of the ``"constant"`` volume model, m^3.
    stroke, V_d1, V_d2 : float
        Stroke (m) and dead volumes (m^3) of the ``"stroke"`` volume model.
    hose1, hose2 : float
        Hose compliances, m^3/Pa.
    spool_limit : float
        Spool stroke limit, m.
    omega_v, zeta_v : float
        Spool natural frequency (rad/s) and damping (-).
    ideal_spool : bool
        Spool model ``"ideal"`` (the spool is ``clip(u_cmd)``), else ``"second_order"``.
    stroke_volumes : bool
        Volume model ``"stroke"``, else ``"constant"``.
    p_lo, p_hi : float
        Clamp range of the chamber pressures, Pa (`integrator.pressure_bounds`).

    Attributes
    ----------
    xi1, xi2 : float
        Compliances ``V/E + hose`` of the chambers at mid-stroke (``"stroke"``) or of
        ``V01``, ``V02`` (``"constant"``), m^3/Pa.
    slope1, slope2 : float
        ``A6/E``, ``A7/E``: their change with ``y`` (``"stroke"``), m^2/Pa.
    half_stroke : float
        ``stroke / 2``, m: ``y`` is held within ``+/- half_stroke`` in the compliances.
    dp_reg2, w2, zw2 : float
        ``dp_reg**2`` (Pa^2), ``omega_v**2`` (1/s^2) and ``2 zeta_v omega_v`` (1/s).
    """

    # the attributes set in __init__: a compiled native class has these and no others, and
    # the .py does the same (and reads them faster)
    __slots__ = (
        "A6",
        "A7",
        "Ce",
        "Ci",
        "M_a",
        "dp_reg2",
        "half_stroke",
        "ideal_spool",
        "k5",
        "k6",
        "k_f",
        "p_0",
        "p_hi",
        "p_lo",
        "p_s",
        "slope1",
        "slope2",
        "spool_limit",
        "stroke_volumes",
        "w2",
        "xi1",
        "xi2",
        "zw2",
    )

    def __init__(
        self,
        *,
        A6: float,
        A7: float,
        k_f: float,
        M_a: float,
        Ci: float,
        Ce: float,
        p_0: float,
        p_s: float,
        k5: float,
        k6: float,
        dp_reg: float,
        E: float,
        V01: float,
        V02: float,
        stroke: float,
        V_d1: float,
        V_d2: float,
        hose1: float,
        hose2: float,
        spool_limit: float,
        omega_v: float,
        zeta_v: float,
        ideal_spool: bool,
        stroke_volumes: bool,
        p_lo: float,
        p_hi: float,
    ) -> None:
        self.A6 = A6
        self.A7 = A7
        self.k_f = k_f
        self.M_a = M_a
        self.Ci = Ci
        self.Ce = Ce
        self.p_0 = p_0
        self.p_s = p_s
        self.k5 = k5
        self.k6 = k6
        self.spool_limit = spool_limit
        self.ideal_spool = ideal_spool
        self.stroke_volumes = stroke_volumes
        self.p_lo = p_lo
        self.p_hi = p_hi
        half = 0.5 * stroke
        self.half_stroke = half
        if stroke_volumes:  # xi = V/E + hose with V at mid-stroke, plus its slope times clip(y)
            self.xi1 = (V_d1 + A6 * half) / E + hose1
            self.xi2 = (V_d2 + A7 * half) / E + hose2
        else:
            self.xi1 = V01 / E + hose1
            self.xi2 = V02 / E + hose2
        self.slope1 = A6 / E
        self.slope2 = A7 / E
        self.dp_reg2 = dp_reg * dp_reg
        self.w2 = omega_v * omega_v
        self.zw2 = 2.0 * zeta_v * omega_v

    def saturate(self, u: float) -> float:
        """``u`` clipped to ``+/- spool_limit``, m (NaN is left as it is)."""
        lim = self.spool_limit
        return lim if u > lim else -lim if u < -lim else u

    def rates(
        self,
        u_sat: float,
        F_L: float,
        y: float,
        v: float,
        p1: float,
        p2: float,
        xv: float,
        xd: float,
    ) -> LegState:
        """``d(y, ydot, p1, p2, xv, xv_dot)/dt`` of one leg, eqs. (1)-(5) and the spool model.

        Parameters
        ----------
        u_sat : float
            Spool command, m, already saturated at the spool limit (`saturate`).
        F_L : float
            Load force, N.
        y, v, p1, p2, xv, xd : float
            The leg's state, the columns of `hydraulics.STATE_NAMES` (m, m/s, Pa, Pa, m, m/s).

        Returns
        -------
        tuple of 6 floats
            The time derivative of the state, in the same columns.
        """
        if self.ideal_spool:  # the flows see clip(u_cmd); the spool columns stay put
            xc, dxv, dxd = u_sat, 0.0, 0.0
        else:
            lim = self.spool_limit
            xc = lim if xv > lim else -lim if xv < -lim else xv
            dxv, dxd = xd, self.w2 * (u_sat - xv) - self.zw2 * xd
        p_0 = self.p_0
        if xc >= 0.0:  # eqs. (1)-(2): the edges open by the sign of the spool
            d5, d6 = self.p_s - p1, p2 - p_0
        else:
            d5, d6 = p1 - p_0, self.p_s - p2
        r2 = self.dp_reg2
        # hydraulics.regularised_sqrt, its ``** -0.25`` as math.pow: both are C's pow() here
        # (the base is > 0), but mypyc compiles only math.pow to it, ``**`` to a boxed call
        q5 = self.k5 * xc * (d5 * math.pow(d5 * d5 + r2, -0.25))
        q6 = self.k6 * xc * (d6 * math.pow(d6 * d6 + r2, -0.25))
        if self.stroke_volumes:
            half = self.half_stroke
            yc = half if y > half else -half if y < -half else y
            x1, x2 = self.xi1 + self.slope1 * yc, self.xi2 - self.slope2 * yc
        else:
            x1, x2 = self.xi1, self.xi2
        A6, A7, Ce = self.A6, self.A7, self.Ce
        leak_i = self.Ci * (p1 - p2)
        return (
            v,
            (A6 * p1 - A7 * p2 - self.k_f * v - F_L) / self.M_a,  # eq. (5)
            (q5 - A6 * v - leak_i - Ce * (p1 - p_0)) / x1,  # eq. (3)
            (A7 * v + leak_i - Ce * (p2 - p_0) - q6) / x2,  # eq. (4)
            dxv,
            dxd,
        )

    def clamp(self, p1: float, p2: float, xv: float, xd: float) -> Clamped:
        """``integrator._clamp`` of one leg: the pressures, the spool and how many were clamped.

        Pressures to ``[p_lo, p_hi]`` (relief valve, tank floor), the spool to
        ``+/- spool_limit`` with the velocity pointing further out zeroed (end stops; an
        ``"ideal"`` spool is ``clip(u_cmd)`` and never beyond them). NaN is left as it is.
        """
        p_lo, p_hi, lim = self.p_lo, self.p_hi, self.spool_limit
        n = 0
        if p1 < p_lo:
            p1, n = p_lo, n + 1
        elif p1 > p_hi:
            p1, n = p_hi, n + 1
        if p2 < p_lo:
            p2, n = p_lo, n + 1
        elif p2 > p_hi:
            p2, n = p_hi, n + 1
        if xv > lim:
            xv, n = lim, n + 1
            if xd > 0.0:
                xd = 0.0
        elif xv < -lim:
            xv, n = -lim, n + 1
            if xd < 0.0:
                xd = 0.0
        return p1, p2, xv, xd, n

    def advance_rows(
        self,
        rows: list[list[float]],
        u_cmd: list[float],
        F_L: list[float],
        steps_s: tuple[float, ...],
    ) -> int:
        """RK4 substeps of lengths ``steps_s`` with ``u_cmd``, ``F_L`` held; clamp after each.

        Pressures are clamped to ``[p_lo, p_hi]``, a ``"second_order"`` spool to
        ``+/- spool_limit`` (its outward velocity zeroed); an ``"ideal"`` spool is
        ``clip(u_cmd)`` with zero velocity (`integrator.rk4_step`).

        Parameters
        ----------
        rows : list of n lists of 6 floats
            State, leg by leg in the columns of `hydraulics.STATE_NAMES`; ``rows[i]`` is
            replaced by the new state of leg ``i`` (the old row lists are not modified).
        u_cmd, F_L : list of float, length n
            Spool commands (m) and load forces (N), finite.
        steps_s : tuple of float
            Substep lengths, s (none: ``rows`` is left as it is).

        Returns
        -------
        int
            Number of state values that were clamped.
        """
        if not steps_s:
            return 0
        lim, p_lo, p_hi = self.spool_limit, self.p_lo, self.p_hi
        n_clamped = 0
        for i in range(len(rows)):
            y, v, p1, p2, xv, xd = rows[i]
            u = u_cmd[i]
            u = lim if u > lim else -lim if u < -lim else u  # saturate
            F = F_L[i]
            if self.ideal_spool:
                xv, xd = u, 0.0
            for h in steps_s:
                hh = 0.5 * h
                a0, a1, a2, a3, a4, a5 = self.rates(u, F, y, v, p1, p2, xv, xd)
                b0, b1, b2, b3, b4, b5 = self.rates(
                    u, F, y + hh * a0, v + hh * a1, p1 + hh * a2, p2 + hh * a3, xv + hh * a4,
                    xd + hh * a5,
                )  # fmt: skip
                c0, c1, c2, c3, c4, c5 = self.rates(
                    u, F, y + hh * b0, v + hh * b1, p1 + hh * b2, p2 + hh * b3, xv + hh * b4,
                    xd + hh * b5,
                )  # fmt: skip
                d0, d1, d2, d3, d4, d5 = self.rates(
                    u, F, y + h * c0, v + h * c1, p1 + h * c2, p2 + h * c3, xv + h * c4,
                    xd + h * c5,
                )  # fmt: skip
                h6 = h / 6.0
                y += (a0 + d0 + 2.0 * (b0 + c0)) * h6
                v += (a1 + d1 + 2.0 * (b1 + c1)) * h6
                p1 += (a2 + d2 + 2.0 * (b2 + c2)) * h6
                p2 += (a3 + d3 + 2.0 * (b3 + c3)) * h6
                xv += (a4 + d4 + 2.0 * (b4 + c4)) * h6
                xd += (a5 + d5 + 2.0 * (b5 + c5)) * h6
                if not (p_lo <= p1 <= p_hi and p_lo <= p2 <= p_hi and -lim <= xv <= lim):
                    p1, p2, xv, xd, n = self.clamp(p1, p2, xv, xd)
                    n_clamped += n
            rows[i] = [y, v, p1, p2, xv, xd]
        return n_clamped


Platform: TypeAlias = tuple[float, float, float, float, float, float]
"""The platform's state ``(roll, pitch, yaw, omega_x, omega_y, omega_z)`` (rad, rad/s, the
`platform.PLATFORM_STATE_NAMES`) or its time derivative."""
Hydraulic: TypeAlias = tuple[float, float, float, float]
"""One leg's hydraulic state ``(p1, p2, xv, xv_dot)`` (Pa, Pa, m, m/s) or its derivative."""
Coupled: TypeAlias = tuple[Platform, Hydraulic, Hydraulic, Hydraulic, Hydraulic]
"""The coupled plant's state (the platform, then legs 1-4), or its time derivative."""
Spools: TypeAlias = tuple[float, float, float, float]
"""The four legs' spool commands, m."""
LegConstants: TypeAlias = tuple[float, float, float, float, float, float, float]
"""One leg's ``(b_x, b_y, b_z, d_x, d_y, d_z, L_0)``: its platform joint ``b`` (platform frame),
``d = B_5 - A_i`` (the leg vector is ``R b + d``) and its neutral length ``L_0``, m."""
Rotation: TypeAlias = tuple[float, float, float, float, float, float, float, float, float]
"""A rotation matrix row by row."""
LegMotion: TypeAlias = tuple[float, float, float, float, float]
"""One leg's ``(y, ydot, J_w row)``: m, m/s, m/rad (3 values)."""


def _axpy6(a: Platform, h: float, b: Platform) -> Platform:
    """``a + h b`` item by item."""
    return (
        a[0] + h * b[0], a[1] + h * b[1], a[2] + h * b[2], a[3] + h * b[3], a[4] + h * b[4],
        a[5] + h * b[5],
    )  # fmt: skip


def _axpy4(a: Hydraulic, h: float, b: Hydraulic) -> Hydraulic:
    """``a + h b`` item by item."""
    return a[0] + h * b[0], a[1] + h * b[1], a[2] + h * b[2], a[3] + h * b[3]


def _axpy(a: Coupled, h: float, b: Coupled) -> Coupled:
    """``a + h b`` of the coupled state, item by item."""
    return (
        _axpy6(a[0], h, b[0]),
        _axpy4(a[1], h, b[1]),
        _axpy4(a[2], h, b[2]),
        _axpy4(a[3], h, b[3]),
        _axpy4(a[4], h, b[4]),
    )


def _rk4_6(
    a: Platform, k1: Platform, k2: Platform, k3: Platform, k4: Platform, h6: float
) -> Platform:
    """RK4's ``a + (k1 + k4 + 2 (k2 + k3)) h/6`` item by item (``h6 = h/6``)."""
    return (
        a[0] + (k1[0] + k4[0] + 2.0 * (k2[0] + k3[0])) * h6,
        a[1] + (k1[1] + k4[1] + 2.0 * (k2[1] + k3[1])) * h6,
        a[2] + (k1[2] + k4[2] + 2.0 * (k2[2] + k3[2])) * h6,
        a[3] + (k1[3] + k4[3] + 2.0 * (k2[3] + k3[3])) * h6,
        a[4] + (k1[4] + k4[4] + 2.0 * (k2[4] + k3[4])) * h6,
        a[5] + (k1[5] + k4[5] + 2.0 * (k2[5] + k3[5])) * h6,
    )


def _rk4_4(
    a: Hydraulic, k1: Hydraulic, k2: Hydraulic, k3: Hydraulic, k4: Hydraulic, h6: float
) -> Hydraulic:
    """RK4's ``a + (k1 + k4 + 2 (k2 + k3)) h/6`` item by item (``h6 = h/6``)."""
    return (
        a[0] + (k1[0] + k4[0] + 2.0 * (k2[0] + k3[0])) * h6,
        a[1] + (k1[1] + k4[1] + 2.0 * (k2[1] + k3[1])) * h6,
        a[2] + (k1[2] + k4[2] + 2.0 * (k2[2] + k3[2])) * h6,
        a[3] + (k1[3] + k4[3] + 2.0 * (k2[3] + k3[3])) * h6,
    )


class CoupledRk4:
    """Classical RK4 of the coupled plant (`platform.coupled_derivatives`) over floats.

    The platform on B_5 and its four legs: ``d(rpy)/dt = E(rpy)^-1 omega``,
    ``I_w d(omega)/dt = J_w^T F + tau_g - omega x (I_w omega)`` with the leg forces
    ``F_i = A6 p1_i - A7 p2_i - k_f ydot_i`` (eq. (5) without the leg's mass), and each leg's
    pressures and spool by `ScalarRk4.rates` (eqs. (1)-(4)) at the ``y_i``, ``ydot_i`` of the
    pose. `advance_rows` is `platform.CoupledPlant`'s substep loop: RK4 steps of `rates`, each
    leg clamped after each (`ScalarRk4.clamp`), in one call; `motion` its legs' kinematics.

    Built from plain numbers by `rk4_adapter.coupled_rk4` (keyword only).

    Parameters
    ----------
    legs : tuple of 4 LegConstants
        Each leg's platform joint, ``B_5 - A_i`` and neutral length (`LegConstants`), m.
    inertia : tuple of 3 float
        Principal moments about B_5 along the platform axes, kg m^2
        (`platform.PlatformParams.inertia_b5`).
    w_g : float
        ``m g d``, the weight times the height of the centre of mass above B_5, N m
        (`platform.gravity_torque`).
    hydraulics : ScalarRk4
        The legs' hydraulics and clamps (no load input: ``F_L = 0``).
    """

    __slots__ = ("hydraulics", "inertia", "legs", "w_g")

    def __init__(
        self,
        *,
        legs: tuple[LegConstants, LegConstants, LegConstants, LegConstants],
        inertia: tuple[float, float, float],
        w_g: float,
        hydraulics: ScalarRk4,
    ) -> None:
        self.legs = legs
        self.inertia = inertia
        self.w_g = w_g
        self.hydraulics = hydraulics

    def rotation(self, roll: float, pitch: float, yaw: float) -> Rotation:
        """``R = R_z(yaw) R_y(pitch) R_x(roll)`` row by row (`hil.kinematics.rotation_matrix`)."""
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp = math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        return (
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

    def leg_motion(
        self, leg: LegConstants, R: Rotation, wx: float, wy: float, wz: float
    ) -> LegMotion:
        """One leg's ``(y, ydot, J_w row)`` at the rotation ``R`` and the rate ``omega``.

        ``y = L - L_0`` with ``L = |R b + d|``, ``J_w = (r x d) / L`` (``r = R b``;
        `hil.kinematics.jacobian_omega`), ``ydot = J_w . omega``.
        """
        bx, by, bz, dx, dy, dz, L0 = leg
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
        rx = R00 * bx + R01 * by + R02 * bz
        ry = R10 * bx + R11 * by + R12 * bz
        rz = R20 * bx + R21 * by + R22 * bz
        vx, vy, vz = rx + dx, ry + dy, rz + dz
        L = math.sqrt(vx * vx + vy * vy + vz * vz)
        jx, jy, jz = (ry * dz - rz * dy) / L, (rz * dx - rx * dz) / L, (rx * dy - ry * dx) / L
        return L - L0, jx * wx + jy * wy + jz * wz, jx, jy, jz

    def motion(self, q: Platform) -> tuple[LegMotion, LegMotion, LegMotion, LegMotion]:
        """`leg_motion` of the four legs at the platform state ``q``."""
        R = self.rotation(q[0], q[1], q[2])
        wx, wy, wz = q[3], q[4], q[5]
        legs = self.legs
        return (
            self.leg_motion(legs[0], R, wx, wy, wz),
            self.leg_motion(legs[1], R, wx, wy, wz),
            self.leg_motion(legs[2], R, wx, wy, wz),
            self.leg_motion(legs[3], R, wx, wy, wz),
        )

    def leg_rates(self, m: LegMotion, s: Hydraulic, u_sat: float) -> Hydraulic:
        """``d(p1, p2, xv, xv_dot)/dt`` of a leg moving with ``m`` (`ScalarRk4.rates`)."""
        d = self.hydraulics.rates(u_sat, 0.0, m[0], m[1], s[0], s[1], s[2], s[3])
        return d[2], d[3], d[4], d[5]

    def leg_force(self, m: LegMotion, s: Hydraulic) -> float:
        """The leg's force on the platform, ``A6 p1 - A7 p2 - k_f ydot``, N."""
        hyd = self.hydraulics
        return hyd.A6 * s[0] - hyd.A7 * s[1] - hyd.k_f * m[1]

    def rates(self, s: Coupled, u_sat: Spools) -> Coupled:
        """``d s/dt`` of the coupled state, `platform.coupled_derivatives`.

        ``u_sat`` are the held spool commands, saturated (`ScalarRk4.saturate`).
        """
        q = s[0]
        roll, pitch, yaw, wx, wy, wz = q
        R = self.rotation(roll, pitch, yaw)
        legs = self.legs
        m1 = self.leg_motion(legs[0], R, wx, wy, wz)
        m2 = self.leg_motion(legs[1], R, wx, wy, wz)
        m3 = self.leg_motion(legs[2], R, wx, wy, wz)
        m4 = self.leg_motion(legs[3], R, wx, wy, wz)
        tx = ty = tz = 0.0
        F = self.leg_force(m1, s[1])
        tx += m1[2] * F
        ty += m1[3] * F
        tz += m1[4] * F
        F = self.leg_force(m2, s[2])
        tx += m2[2] * F
        ty += m2[3] * F
        tz += m2[4] * F
        F = self.leg_force(m3, s[3])
        tx += m3[2] * F
        ty += m3[3] * F
        tz += m3[4] * F
        F = self.leg_force(m4, s[4])
        tx += m4[2] * F
        ty += m4[3] * F
        tz += m4[4] * F
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = R
        wg = self.w_g
        tx -= wg * R12  # gravity_torque
        ty += wg * R02
        # body-frame rates: I_w w = R I R^T w; d(w)/dt = R I^-1 R^T (tau - w x I_w w)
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
        cy, sy = math.cos(yaw), math.sin(yaw)
        a = (cy * wx + sy * wy) / math.cos(pitch)
        dq = (
            a,
            -sy * wx + cy * wy,
            wz + math.sin(pitch) * a,
            R00 * ax + R01 * ay + R02 * az,
            R10 * ax + R11 * ay + R12 * az,
            R20 * ax + R21 * ay + R22 * az,
        )
        return (
            dq,
            self.leg_rates(m1, s[1], u_sat[0]),
            self.leg_rates(m2, s[2], u_sat[1]),
            self.leg_rates(m3, s[3], u_sat[2]),
            self.leg_rates(m4, s[4], u_sat[3]),
        )

    def step(self, s: Coupled, u_sat: Spools, h: float) -> Coupled:
        """One classical RK4 step of ``h`` s of `rates` (no clamping)."""
        hh = 0.5 * h
        k1 = self.rates(s, u_sat)
        k2 = self.rates(_axpy(s, hh, k1), u_sat)
        k3 = self.rates(_axpy(s, hh, k2), u_sat)
        k4 = self.rates(_axpy(s, h, k3), u_sat)
        h6 = h / 6.0
        return (
            _rk4_6(s[0], k1[0], k2[0], k3[0], k4[0], h6),
            _rk4_4(s[1], k1[1], k2[1], k3[1], k4[1], h6),
            _rk4_4(s[2], k1[2], k2[2], k3[2], k4[2], h6),
            _rk4_4(s[3], k1[3], k2[3], k3[3], k4[3], h6),
            _rk4_4(s[4], k1[4], k2[4], k3[4], k4[4], h6),
        )

    def clamp_leg(self, s: Hydraulic) -> tuple[Hydraulic, int]:
        """`ScalarRk4.clamp` of one leg: its clamped state and how many values were clamped."""
        p1, p2, xv, xd, n = self.hydraulics.clamp(s[0], s[1], s[2], s[3])
        return (p1, p2, xv, xd), n

    def advance_rows(
        self,
        q: list[float],
        rows: list[list[float]],
        u_cmd: list[float],
        steps_s: tuple[float, ...],
    ) -> int:
        """RK4 substeps of lengths ``steps_s`` with ``u_cmd`` held, clamping after each.

        Each leg's pressures and spool are clamped after each substep (`ScalarRk4.clamp`); an
        ``"ideal"`` spool is ``clip(u_cmd)`` with zero velocity from the start (none without
        substeps). Then each leg's ``y``, ``ydot`` follow from the new platform state.

        Parameters
        ----------
        q : list of 6 floats
            The platform state (`Platform`), replaced item by item by the new one.
        rows : list of 4 lists of 6 floats
            The legs' states, columns of `hydraulics.STATE_NAMES` (``y``, ``ydot`` are not
            read); ``rows[i]`` is replaced by the new state of leg ``i`` (a new list).
        u_cmd : list of 4 floats
            Spool commands, m (saturated here).
        steps_s : tuple of float
            Substep lengths, s.

        Returns
        -------
        int
            Number of state values that were clamped.
        """
        hyd = self.hydraulics
        s: Coupled = (
            (q[0], q[1], q[2], q[3], q[4], q[5]),
            (rows[0][2], rows[0][3], rows[0][4], rows[0][5]),
            (rows[1][2], rows[1][3], rows[1][4], rows[1][5]),
            (rows[2][2], rows[2][3], rows[2][4], rows[2][5]),
            (rows[3][2], rows[3][3], rows[3][4], rows[3][5]),
        )
        n_clamped = 0
        if steps_s:
            u: Spools = (
                hyd.saturate(u_cmd[0]),
                hyd.saturate(u_cmd[1]),
                hyd.saturate(u_cmd[2]),
                hyd.saturate(u_cmd[3]),
            )
            if hyd.ideal_spool:  # the spool is clip(u_cmd), at rest (integrator.rk4_step)
                s = (
                    s[0],
                    (s[1][0], s[1][1], u[0], 0.0),
                    (s[2][0], s[2][1], u[1], 0.0),
                    (s[3][0], s[3][1], u[2], 0.0),
                    (s[4][0], s[4][1], u[3], 0.0),
                )
            for h in steps_s:
                s = self.step(s, u, h)
                l1, n1 = self.clamp_leg(s[1])
                l2, n2 = self.clamp_leg(s[2])
                l3, n3 = self.clamp_leg(s[3])
                l4, n4 = self.clamp_leg(s[4])
                s = (s[0], l1, l2, l3, l4)
                n_clamped += n1 + n2 + n3 + n4
        p = s[0]
        q[0], q[1], q[2], q[3], q[4], q[5] = p
        m1, m2, m3, m4 = self.motion(p)
        _, l1, l2, l3, l4 = s
        rows[0] = [m1[0], m1[1], l1[0], l1[1], l1[2], l1[3]]
        rows[1] = [m2[0], m2[1], l2[0], l2[1], l2[2], l2[3]]
        rows[2] = [m3[0], m3[1], l3[0], l3[1], l3[2], l3[3]]
        rows[3] = [m4[0], m4[1], l4[0], l4[1], l4[2], l4[3]]
        return n_clamped
