"""Scalar RK4 of `hydraulics.derivatives` for the emulator's inner loops (compiled by mypyc).

`hydraulics.derivatives` is the readable statement of eqs. (3)-(5) over ``(N, 6)`` arrays and
`integrator.rk4_step` its RK4 step with the clamps. At 4 legs their cost is numpy's per-call
overhead, not arithmetic (16 right-hand sides per 2 ms period), so `ScalarRk4` computes the
same thing over Python floats: `ScalarRk4.advance_rows` integrates `integrator.Plant`'s
independent legs, and `ScalarRk4.rates` and `ScalarRk4.clamp` serve `platform.CoupledPlant`,
whose legs are coupled through the platform in every stage. The tests check both against the
reference.

This module imports the standard library only, so that mypyc can compile it (`hil.native`):
`ScalarRk4` is then a native class, its coefficients C doubles and its methods C functions
calling each other on unboxed floats, with the same floating-point operations in the same
order as the ``.py`` (bit for bit the same results, pure or compiled). Written for that: no
closures or callables held, typed attributes, ``list``/``tuple`` arguments, ``math.pow``
rather than ``**`` (which mypyc leaves to a call on boxed floats). `rk4_adapter.scalar_rk4`
builds it from a `hydraulics.CylinderCoefficients`.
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
