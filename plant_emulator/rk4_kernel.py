"""Scalar RK4 of `hydraulics.derivatives` for the emulator's inner loops.

`hydraulics.derivatives` is the readable statement of eqs. (3)-(5) over ``(N, 6)`` arrays and
`integrator.rk4_step` its RK4 step with the clamps. At 4 legs their cost is numpy's per-call
overhead, not arithmetic (16 right-hand sides per 2 ms period), so the loops compute the same
thing over Python floats: `ScalarRk4.advance` integrates `integrator.Plant`'s independent legs,
and `ScalarRk4.rates` and `ScalarRk4.clamp` serve `platform.CoupledPlant`, whose legs are
coupled through the platform in every stage. The tests check both against the reference.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from plant_emulator.hydraulics import CylinderCoefficients, FloatArray

LegState = tuple[float, float, float, float, float, float]
"""One leg's state or its time derivative, the columns of `hydraulics.STATE_NAMES`."""
LegRates = Callable[[float, float, float, float, float, float], LegState]


class ScalarRk4:
    """Classical RK4 of one leg's eqs. (3)-(5) over Python floats, with the clamps.

    The arithmetic of `integrator.rk4_step` substep after substep (stages, the
    ``(k1 + k4) + 2 (k2 + k3)`` sum, clamping), computed leg by leg over Python floats, so a
    2 ms period of 4 legs and 4 substeps costs no numpy call but the conversions in and out.
    `rates` is the right-hand side of `hydraulics.derivatives`: eq. (5), eqs. (3)-(4) with
    the orifice flows of eqs. (1)-(2) (`hydraulics.orifice_flows`, regularised square root)
    and the compliances of `hydraulics.compliances`, and the spool model.

    Parameters
    ----------
    c : CylinderCoefficients
    p_lo, p_hi : float
        Clamp range of the chamber pressures, Pa (`integrator.pressure_bounds`).
    """

    def __init__(self, c: CylinderCoefficients, p_lo: float, p_hi: float) -> None:
        self.ideal = c.spool_model == "ideal"
        self.stroke = c.volume_model == "stroke"
        self.spool_limit = c.spool_limit
        self.p_lo, self.p_hi = p_lo, p_hi
        half = 0.5 * c.stroke
        if self.stroke:  # xi = V/E + hose with V at mid-stroke, plus its slope times clip(y)
            xi1 = (c.V_d1 + c.A6 * half) / c.E + c.hose1
            xi2 = (c.V_d2 + c.A7 * half) / c.E + c.hose2
        else:
            xi1, xi2 = c.V01 / c.E + c.hose1, c.V02 / c.E + c.hose2
        w = c.omega_v
        self._rates = _rates_factory(
            (c.A6, c.A7, c.k_f, c.M_a, c.Ci, c.Ce, c.p_0, c.p_s),
            (c.k5, c.k6, c.dp_reg * c.dp_reg, c.spool_limit, w * w, 2.0 * c.zeta_v * w),
            (xi1, xi2, c.A6 / c.E, c.A7 / c.E, half),
            self.ideal,
            self.stroke,
        )

    def rates(self, u_sat: float, F_L: float) -> LegRates:
        """The right-hand side ``f(y, ydot, p1, p2, xv, xv_dot)`` for held inputs.

        Parameters
        ----------
        u_sat : float
            Spool command, m, already saturated at the spool limit.
        F_L : float
            Load force, N.

        Returns
        -------
        callable
            ``f(*state) -> d(state)/dt``, both in the columns of `hydraulics.STATE_NAMES`.
        """
        return self._rates(u_sat, F_L)

    def clamp(
        self, p1: float, p2: float, xv: float, xd: float
    ) -> tuple[float, float, float, float, int]:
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

    def advance(
        self, x: FloatArray, u_cmd: Sequence[float], F_L: Sequence[float], steps_s: Sequence[float]
    ) -> int:
        """RK4 substeps of lengths ``steps_s`` with ``u_cmd``, ``F_L`` held; clamp after each.

        `advance_rows` on ``x.tolist()``, written back to ``x`` once at the end.

        Parameters
        ----------
        x : ndarray, shape (n, 6)
            State, updated in place (written once, at the end).
        u_cmd, F_L : sequence of float, length n
            Spool commands (m) and load forces (N), finite.
        steps_s : sequence of float
            Substep lengths, s (none: ``x`` is left as it is).

        Returns
        -------
        int
            Number of state values that were clamped.
        """
        if not steps_s:
            return 0
        rows = x.tolist()
        n_clamped = self.advance_rows(rows, u_cmd, F_L, steps_s)
        x[:] = rows
        return n_clamped

    def advance_rows(
        self,
        rows: list[list[float]],
        u_cmd: Sequence[float],
        F_L: Sequence[float],
        steps_s: Sequence[float],
    ) -> int:
        """`advance` on the state as rows of Python floats, each row replaced by a new list.

        Pressures are clamped to ``[p_lo, p_hi]``, a ``"second_order"`` spool to
        ``+/- spool_limit`` (its outward velocity zeroed); an ``"ideal"`` spool is
        ``clip(u_cmd)`` with zero velocity (`integrator.rk4_step`).

        Parameters
        ----------
        rows : list of n lists of 6 floats
            State, leg by leg in the columns of `hydraulics.STATE_NAMES`; ``rows[i]`` is
            replaced by the new state of leg ``i`` (the old row lists are not modified).
        u_cmd, F_L : sequence of float, length n
            Spool commands (m) and load forces (N), finite.
        steps_s : sequence of float
            Substep lengths, s (none: ``rows`` is left as it is).

        Returns
        -------
        int
            Number of state values that were clamped.
        """
        if not steps_s:
            return 0
        lim, p_lo, p_hi, ideal = self.spool_limit, self.p_lo, self.p_hi, self.ideal
        rates = self._rates
        n_clamped = 0
        for i, (y, v, p1, p2, xv, xd) in enumerate(rows):
            u = u_cmd[i]
            u = lim if u > lim else -lim if u < -lim else u
            if ideal:
                xv, xd = u, 0.0
            f = rates(u, F_L[i])
            for h in steps_s:
                hh = 0.5 * h
                a0, a1, a2, a3, a4, a5 = f(y, v, p1, p2, xv, xd)
                b0, b1, b2, b3, b4, b5 = f(
                    y + hh * a0, v + hh * a1, p1 + hh * a2, p2 + hh * a3, xv + hh * a4, xd + hh * a5
                )
                c0, c1, c2, c3, c4, c5 = f(
                    y + hh * b0, v + hh * b1, p1 + hh * b2, p2 + hh * b3, xv + hh * b4, xd + hh * b5
                )
                d0, d1, d2, d3, d4, d5 = f(
                    y + h * c0, v + h * c1, p1 + h * c2, p2 + h * c3, xv + h * c4, xd + h * c5
                )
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


def _rates_factory(
    constants: tuple[float, float, float, float, float, float, float, float],
    spool: tuple[float, float, float, float, float, float],
    volumes: tuple[float, float, float, float, float],
    ideal: bool,
    stroke: bool,
) -> Callable[[float, float], LegRates]:
    """`ScalarRk4.rates` with the rig's constants bound once: a call builds only ``f``.

    ``constants`` are ``(A6, A7, k_f, M_a, Ci, Ce, p_0, p_s)``, ``spool``
    ``(k5, k6, dp_reg**2, spool_limit, omega_v**2, 2 zeta_v omega_v)``, ``volumes``
    ``(xi1, xi2, A6/E, A7/E, stroke/2)`` (the compliances at mid-stroke and their slopes).
    """
    A6, A7, k_f, M_a, Ci, Ce, p_0, p_s = constants
    k5, k6, r2, lim, w2, zw2 = spool
    xi1, xi2, slope1, slope2, half = volumes

    def rates(u_sat: float, F_L: float) -> LegRates:
        def f(y: float, v: float, p1: float, p2: float, xv: float, xd: float) -> LegState:
            if ideal:  # the flows see clip(u_cmd); the spool columns stay put
                xc, dxv, dxd = u_sat, 0.0, 0.0
            else:
                xc = lim if xv > lim else -lim if xv < -lim else xv
                dxv, dxd = xd, w2 * (u_sat - xv) - zw2 * xd
            if xc >= 0.0:  # eqs. (1)-(2): the edges open by the sign of the spool
                d5, d6 = p_s - p1, p2 - p_0
            else:
                d5, d6 = p1 - p_0, p_s - p2
            q5 = k5 * xc * (d5 * (d5 * d5 + r2) ** -0.25)  # hydraulics.regularised_sqrt
            q6 = k6 * xc * (d6 * (d6 * d6 + r2) ** -0.25)
            if stroke:
                yc = half if y > half else -half if y < -half else y
                x1, x2 = xi1 + slope1 * yc, xi2 - slope2 * yc
            else:
                x1, x2 = xi1, xi2
            leak_i = Ci * (p1 - p2)
            return (
                v,
                (A6 * p1 - A7 * p2 - k_f * v - F_L) / M_a,  # eq. (5)
                (q5 - A6 * v - leak_i - Ce * (p1 - p_0)) / x1,  # eq. (3)
                (A7 * v + leak_i - Ce * (p2 - p_0) - q6) / x2,  # eq. (4)
                dxv,
                dxd,
            )

        return f

    return rates
