"""Input-output feedback linearisation of one hydraulic leg (paper Section 4, eqs. 7-12).

The controller's model is the paper's simplification of eq. (6) (NOTES.md): hoses dropped and
constant chamber compliances ``lambda_1 = V01/E_5``, ``lambda_3 = V02/E_5``. With the
corrections of NOTES.md the coordinates of eq. (8) and the Lie derivatives are::

    z1 = y,  z2 = ydot,  z3 = L_f^2 h = (A6 p1 - A7 p2 - k_f ydot) / M_a
    L_f^3 h   = -k_f/M_a z3 - xi_5 - xi_6                              (``B_c x2`` -> ``k_f x2``)
    xi_5      = A6/(M_a lambda_1) (A6 ydot + C_i (p1 - p2) + C_e (p1 - p_0))
    xi_6      = A7/(M_a lambda_3) (A7 ydot + C_i (p1 - p2) - C_e (p2 - p_0))
    L_g L_f^2 h = (A6 g1 - A7 g2) / M_a

with ``g1``, ``g2`` of eq. (6) including their ``1/lambda`` factors and square roots (for
``u >= 0``: ``g1 = C_d w1 sqrt(2 (p_s - p1)/rho)/lambda_1``, ``g2 = -C_d w3 sqrt(2 (p2 - p_0)/rho)
/lambda_3``; for ``u < 0`` the edges swap). The tank pressure ``p_0`` (0 in the paper) is kept
as the plant keeps it.

Load compensation (``Q~_1`` of eq. 12). The load enters ``ydot' = z3 - F_L/M_a``; the linear
design acts on the load-compensated coordinates ``zeta = (y, ydot, z3 - F_L/M_a)``
(``zeta_3`` is the acceleration), for which ``zeta_3' = L_f^3 h + L_g L_f^2 h u + q_L`` with
``q_L = k_f F_L / M_a^2 - F_L' / M_a``. With the load model ``F_L_hat``, ``dF_L_hat`` exact,
``zeta''' = v``: the triple integrator of eq. (12) without disturbance.

Sign rule (`solve_input`). Solving ``v = L_f^3 h + q_L + L_g L_f^2 h(sgn u) u`` for ``u``:
both gains ``L_g L_f^2 h(+)`` and ``L_g L_f^2 h(-)`` are >= 0 (every square root is of a
pressure drop clipped at zero), so the map ``u -> v`` is monotonic and continuous at ``u = 0``
and the self-consistent branch is the sign of ``r = v - L_f^3 h - q_L``:

- ``r > 0``: only ``u = r / L_g L_f^2 h(+) >= 0`` is consistent (branch +1);
- ``r < 0``: only ``u = r / L_g L_f^2 h(-) < 0`` is consistent (branch -1);
- ``r = 0``: both are, and both give ``u = 0`` (branch 0);
- neither: the gain of the required branch is (numerically) zero, i.e. the pressures sit on
  the rails (``p1 = p_s`` and ``p2 = p_0`` for +), so the valve has no authority in that
  direction; ``u`` is then the full spool limit in the direction of ``r`` (the gain is floored
  at `G_MIN` before dividing, so the quotient saturates), still reported as branch +/-1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from hil.config import RigParams
from hil.errors import ConfigError

FloatArray = NDArray[np.float64]

G_MIN: Final = 1e-9
"""Floor of ``L_g L_f^2 h`` (m/s^3 per m of spool) before dividing: the valve has no authority."""


@dataclass(frozen=True)
class LinearizationModel:
    """Coefficients of the controller's model of one leg (paper Sec. 4), SI units.

    Attributes
    ----------
    A6, A7 : float
        Areas, m^2.
    M_a, k_f : float
        Moving mass (kg), viscous friction (N s/m).
    Ci, Ce : float
        Internal and external leakage, m^3/(s Pa).
    lambda1, lambda3 : float
        Constant compliances ``V01/E_5`` and ``V02/E_5``, m^3/Pa.
    k5, k6 : float
        ``C_d w1 sqrt(2/rho)`` and ``C_d w3 sqrt(2/rho)``, m^2/s per (m sqrt(Pa)).
    p_s, p_0 : float
        Supply and tank pressure, Pa.
    spool_limit : float
        Spool command limit, m.
    dp_reg : float
        Laminar-region pressure of the orifice law, Pa. 0 (default): the paper's exact
        square roots of eqs. (1)-(2). > 0: ``sqrt(dp)`` becomes
        ``dp / (dp^2 + dp_reg^2)^(1/4)`` (`orifice_root`), the form the plant emulator uses,
        for a controller whose valve model is matched to such a valve.
    """

    A6: float
    A7: float
    M_a: float
    k_f: float
    Ci: float
    Ce: float
    lambda1: float
    lambda3: float
    k5: float
    k6: float
    p_s: float
    p_0: float
    spool_limit: float
    dp_reg: float = 0.0

    @classmethod
    def from_rig(cls, rig: RigParams, dp_reg_pa: float = 0.0) -> LinearizationModel:
        """The paper's Section 4 model of ``rig``: constant volumes, no hoses.

        ``dp_reg_pa`` > 0 selects the regularised orifice law (see ``dp_reg``).
        """
        if not (np.isfinite(dp_reg_pa) and dp_reg_pa >= 0):
            raise ConfigError(f"dp_reg_pa: must be >= 0 Pa, got {dp_reg_pa!r}")
        fl, va, cy = rig.fluid, rig.valve, rig.cylinder
        s = np.sqrt(2.0 / fl.rho)
        return cls(
            A6=cy.A6,
            A7=cy.A7,
            M_a=cy.M_a,
            k_f=cy.k_f,
            Ci=cy.Ci,
            Ce=cy.Ce,
            lambda1=cy.V01 / fl.bulk_modulus,
            lambda3=cy.V02 / fl.bulk_modulus,
            k5=float(va.discharge_coefficient * va.w1 * s),
            k6=float(va.discharge_coefficient * va.w3 * s),
            p_s=fl.supply_pressure,
            p_0=fl.tank_pressure,
            spool_limit=va.spool_limit,
            dp_reg=float(dp_reg_pa),
        )

    @property
    def stiffness(self) -> float:
        """``omega_h^2 = (A6^2/lambda_1 + A7^2/lambda_3) / M_a``, 1/s^2: the ``ydot`` term of
        ``-L_f^3 h``."""
        return (self.A6**2 / self.lambda1 + self.A7**2 / self.lambda3) / self.M_a

    @property
    def damping(self) -> float:
        """``k_f / M_a``, 1/s: the ``z3`` term of ``-L_f^3 h``."""
        return self.k_f / self.M_a


def orifice_root(dp: FloatArray, dp_reg: float) -> FloatArray:
    """The square root of an orifice pressure drop ``dp`` (Pa), in sqrt(Pa).

    ``dp_reg = 0``: ``sqrt(max(dp, 0))`` (the paper; a reversed drop gives no flow, so the gains
    stay >= 0 and finite). ``dp_reg > 0``: ``max(dp, 0) / (dp^2 + dp_reg^2)^(1/4)``, the
    emulator's laminar regularisation (``plant_emulator.hydraulics.regularised_sqrt``) on the
    non-negative drops, with the quartic root taken as two square roots (correctly rounded, so
    the result does not depend on the platform's ``pow``).
    """
    d = np.maximum(dp, 0.0)
    if dp_reg == 0.0:
        out: FloatArray = np.sqrt(d)
        return out
    out = d / np.sqrt(np.sqrt(d * d + dp_reg * dp_reg))
    return out


def retained_feedback(m: LinearizationModel) -> FloatArray:
    """Linear part of ``-L_f^3 h`` on ``zeta``: ``F = [[0, omega_h^2, k_f/M_a]]``, shape (1, 3).

    ``L_f^3 h + q_L = -F zeta + (leakage terms) - F_L'/M_a``; `controller.discrete` keeps
    ``-F zeta`` in the sampled design model instead of pretending the held input cancels it.
    """
    return np.array([[0.0, m.stiffness, m.damping]])


def coordinates(
    m: LinearizationModel, y: FloatArray, ydot: FloatArray, p1: FloatArray, p2: FloatArray
) -> FloatArray:
    """The coordinates ``z = (h, L_f h, L_f^2 h)`` of eq. (8), shape (N, 3).

    ``z3 = (A6 p1 - A7 p2 - k_f ydot) / M_a`` (m/s^2) is the acceleration without the load.
    """
    z = np.empty((np.shape(y)[0], 3))
    z[:, 0] = y
    z[:, 1] = ydot
    z[:, 2] = (m.A6 * p1 - m.A7 * p2 - m.k_f * ydot) / m.M_a
    return z


def lie_derivatives(
    m: LinearizationModel, ydot: FloatArray, p1: FloatArray, p2: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``L_f^3 h`` and ``L_g L_f^2 h`` for both spool directions (corrected eq. 12).

    Parameters
    ----------
    m : LinearizationModel
    ydot, p1, p2 : ndarray, shape (N,)
        Velocity (m/s) and chamber pressures (Pa).

    Returns
    -------
    Lf3h : ndarray, shape (N,)
        m/s^3.
    LgLf2h_pos, LgLf2h_neg : ndarray, shape (N,)
        ``(A6 g1 - A7 g2)/M_a`` for ``u >= 0`` and ``u < 0``, m/s^3 per m of spool (>= 0).
    """
    leak_i = m.Ci * (p1 - p2)
    z3 = (m.A6 * p1 - m.A7 * p2 - m.k_f * ydot) / m.M_a
    xi5 = m.A6 / (m.M_a * m.lambda1) * (m.A6 * ydot + leak_i + m.Ce * (p1 - m.p_0))
    xi6 = m.A7 / (m.M_a * m.lambda3) * (m.A7 * ydot + leak_i - m.Ce * (p2 - m.p_0))
    Lf3h = -m.damping * z3 - xi5 - xi6
    a1 = m.A6 * m.k5 / (m.M_a * m.lambda1)
    a2 = m.A7 * m.k6 / (m.M_a * m.lambda3)
    # g1 >= 0 and -g2 >= 0 on each branch; drops clipped at zero so no NaN
    rt = m.dp_reg
    pos = a1 * orifice_root(m.p_s - p1, rt) + a2 * orifice_root(p2 - m.p_0, rt)
    neg = a1 * orifice_root(p1 - m.p_0, rt) + a2 * orifice_root(m.p_s - p2, rt)
    return Lf3h, pos, neg


def load_jerk(m: LinearizationModel, F_L: FloatArray, dF_L: FloatArray) -> FloatArray:
    """``q_L = k_f F_L / M_a^2 - F_L' / M_a`` (m/s^3): the load terms of ``zeta_3'`` (eq. 12)."""
    return m.k_f * F_L / (m.M_a * m.M_a) - dF_L / m.M_a


def solve_input(
    m: LinearizationModel,
    v: FloatArray,
    ydot: FloatArray,
    p1: FloatArray,
    p2: FloatArray,
    F_L: FloatArray,
    dF_L: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Invert eq. (12): the spool command ``u`` that makes ``zeta_3' = v``.

    Parameters
    ----------
    m : LinearizationModel
    v : ndarray, shape (N,)
        Commanded jerk ``zeta_3'``, m/s^3.
    ydot, p1, p2 : ndarray, shape (N,)
        Measured velocity (m/s) and pressures (Pa).
    F_L, dF_L : ndarray, shape (N,)
        Load model and its derivative (N, N/s); zeros for no compensation.

    Returns
    -------
    u : ndarray, shape (N,)
        Spool command before saturation, m.
    branch : ndarray, shape (N,)
        The sign branch used: +1, -1, or 0 when ``u = 0`` (see the module docstring).
    offset : ndarray, shape (N,)
        ``L_f^3 h + q_L`` (m/s^3): the jerk at zero spool.
    gain : ndarray, shape (N,)
        ``L_g L_f^2 h`` of the chosen branch (floored at `G_MIN`), m/s^3 per m.
    """
    Lf3h, g_pos, g_neg = lie_derivatives(m, ydot, p1, p2)
    offset = Lf3h + load_jerk(m, F_L, dF_L)
    u, branch, gain = invert_gain(v - offset, g_pos, g_neg)
    return u, branch, offset, gain


def invert_gain(
    r: FloatArray, g_pos: FloatArray, g_neg: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Solve ``g(sgn u) u = r`` for ``u`` with the sign rule of the module docstring.

    Returns ``(u, branch, gain)``: the command, the branch (+1, -1, 0) and the gain used
    (floored at `G_MIN`).
    """
    branch = np.sign(r)
    gain = np.maximum(np.where(r >= 0.0, g_pos, g_neg), G_MIN)
    return r / gain, branch, gain


def jerk(
    m: LinearizationModel,
    u: FloatArray,
    ydot: FloatArray,
    p1: FloatArray,
    p2: FloatArray,
    F_L: FloatArray,
    dF_L: FloatArray,
) -> FloatArray:
    """Forward model: ``zeta_3' = L_f^3 h + L_g L_f^2 h(sgn u) u + q_L`` for a given ``u``."""
    Lf3h, g_pos, g_neg = lie_derivatives(m, ydot, p1, p2)
    return Lf3h + load_jerk(m, F_L, dF_L) + np.where(u >= 0.0, g_pos, g_neg) * u


def valve_flows(
    m: LinearizationModel, u: FloatArray, p1: FloatArray, p2: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Eqs. (1)-(2) as corrected in NOTES.md: ``q5`` into chamber 1, ``q6`` out of chamber 2.

    Exact square roots of the pressure drops clipped at zero (the controller's model; the
    plant regularises them).
    """
    ext = u >= 0.0
    dp5 = np.where(ext, m.p_s - p1, p1 - m.p_0)
    dp6 = np.where(ext, p2 - m.p_0, m.p_s - p2)
    q5 = m.k5 * u * orifice_root(dp5, m.dp_reg)
    q6 = m.k6 * u * orifice_root(dp6, m.dp_reg)
    return q5, q6


def model_derivatives(
    m: LinearizationModel,
    ydot: FloatArray,
    p1: FloatArray,
    p2: FloatArray,
    u: FloatArray,
    F_L: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The controller's model of eq. (6) (Sec. 4: constant ``lambda_1``, ``lambda_3``).

    Returns
    -------
    dy, dydot, dp1, dp2 : ndarray, shape (N,)
        m/s, m/s^2, Pa/s, Pa/s.
    """
    q5, q6 = valve_flows(m, u, p1, p2)
    leak_i = m.Ci * (p1 - p2)
    dydot = (m.A6 * p1 - m.A7 * p2 - m.k_f * ydot - F_L) / m.M_a
    dp1 = (q5 - m.A6 * ydot - leak_i - m.Ce * (p1 - m.p_0)) / m.lambda1
    dp2 = (m.A7 * ydot + leak_i - m.Ce * (p2 - m.p_0) - q6) / m.lambda3
    return ydot, dydot, dp1, dp2


def remainder(
    m: LinearizationModel,
    ydot: FloatArray,
    p1: FloatArray,
    p2: FloatArray,
    F_L: FloatArray,
    dF_L: FloatArray,
) -> FloatArray:
    """``L_f^3 h + q_L + F zeta`` (m/s^3): the nonlinear part of the jerk at zero spool.

    What is left of ``L_f^3 h + q_L`` once the linear ``-F zeta`` of `retained_feedback` is
    taken out: the leakage terms of ``xi_5``, ``xi_6`` and the load terms.
    """
    leak_i = m.Ci * (p1 - p2)
    leak = m.A6 / (m.M_a * m.lambda1) * (leak_i + m.Ce * (p1 - m.p_0)) + m.A7 / (
        m.M_a * m.lambda3
    ) * (leak_i - m.Ce * (p2 - m.p_0))
    # -k_f/M z3 + k_f F/M^2 = -k_f/M zeta_3: the load part of z3 cancels with q_L's first term
    return -leak - dF_L / m.M_a


def rates(m: LinearizationModel, X: FloatArray, u: FloatArray, F_L: FloatArray) -> FloatArray:
    """`model_derivatives` on ``X = [ydot, p1, p2]`` (shape (N, 3)): ``[ydot', p1', p2']``.

    The form the law's predictor integrates (`controller.prediction.heun`); ``u`` is the valve
    opening (m), ``F_L`` the load (N).
    """
    _, dydot, dp1, dp2 = model_derivatives(m, X[:, 0], X[:, 1], X[:, 2], u, F_L)
    out: FloatArray = np.column_stack((dydot, dp1, dp2))
    return out
