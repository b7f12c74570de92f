"""Prediction of a leg's state over the transport delay, for the sampled linearisation.

The discrete law (`controller.law`) evaluates the nonlinear part of eq. (12) at the state
predicted for the middle of the interval on which its new command will act, ``t_k + (d + 1/2)
Ts``, rather than at the measurement: evaluated at ``t_k`` and held, the pressure-dependent gain
``L_g L_f^2 h`` lags by ``(d + 1/2) Ts`` and the resulting jerk error (a few parts in 1e4 of a
term of ~4000 m/s^3) leaves millimetres of tracking error (docs/model.md, "## Controller").

The prediction integrates the controller's own model (`linearization.rates`: Sec. 4, constant
volumes) with Heun steps, one per command in flight and a half step with a guess of the new
command. Second order matters: the pressures' second derivative is ``~ A_6 ydotdot / lambda_1``,
hundreds of MPa/s^2. With a second-order spool (`SpoolEstimator`), the valve opening over each
step is the spool position predicted by the spool's exact zero-order-hold model from the commands
sent (no spool measurement is needed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from controller.discrete import actuator_model, c2d_zoh
from controller.linearization import LinearizationModel, rates

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SpoolEstimator:
    """The spool ``xv'' = omega^2 (clip(u) - xv) - 2 zeta omega xv'`` sampled exactly.

    States ``s = [xv, xv']`` per leg, shape (N, 2); ``Phi`` (stored transposed: ``s @ Phi``),
    ``Gam`` advance them by ``Ts`` under a held command, ``Phi_lead``, ``Gam_lead`` by
    ``lead_s = Ts/2 + lag_s``; ``mean``, ``mean_lead`` (shape (3,), on ``[xv, xv', u]``) give
    the exact mean position over those spans. The position is clipped at ``limit`` (m) as the
    plant's spool stops there. The maps are applied as products summed left to right, not as
    matrix products (BLAS's fused multiply-adds depend on the machine): the order
    `controller.law_kernel` repeats.

    ``lag_s = 2 zeta / omega`` is the centroid of the spool's impulse response: the spool
    spreads a command over a few milliseconds centred that much later, so the gain that
    multiplies it is best evaluated there (`predict_mid_interval`).
    """

    Phi: FloatArray
    Gam: FloatArray
    Phi_lead: FloatArray
    Gam_lead: FloatArray
    mean: FloatArray
    mean_lead: FloatArray
    lead_s: float
    lag_s: float
    limit: float

    @classmethod
    def create(cls, omega_rad_s: float, zeta: float, Ts: float, limit: float) -> SpoolEstimator:
        """The estimator of a spool with natural frequency ``omega`` and damping ``zeta``."""
        A, B, _ = actuator_model(omega_rad_s, zeta)
        lag = 2.0 * zeta / omega_rad_s
        lead = 0.5 * Ts + lag
        Phi, Gam = c2d_zoh(A, B, Ts)
        Phi_l, Gam_l = c2d_zoh(A, B, lead)
        return cls(
            Phi=Phi.T.copy(),
            Gam=Gam[:, 0].copy(),
            Phi_lead=Phi_l.T.copy(),
            Gam_lead=Gam_l[:, 0].copy(),
            mean=_mean_map(A, B, Ts),
            mean_lead=_mean_map(A, B, lead),
            lead_s=lead,
            lag_s=lag,
            limit=limit,
        )

    def mean_position(self, s: FloatArray, u: FloatArray, lead: bool = False) -> FloatArray:
        """Exact mean of ``xv`` over ``Ts`` (or ``lead_s``) from ``s`` with ``u`` held, m."""
        k = self.mean_lead if lead else self.mean
        lim = self.limit
        out = s[:, 0] * k[0] + s[:, 1] * k[1] + np.clip(u, -lim, lim) * k[2]
        return np.clip(out, -lim, lim)

    def advance(self, s: FloatArray, u: FloatArray, lead: bool = False) -> FloatArray:
        """Spool states after ``Ts`` (or ``lead_s``) with the command ``u`` (m) held."""
        lim = self.limit
        uc = np.clip(u, -lim, lim)
        P, G = (self.Phi_lead, self.Gam_lead) if lead else (self.Phi, self.Gam)
        xv = s[:, 0] * P[0, 0] + s[:, 1] * P[1, 0] + uc * G[0]
        xv_dot = s[:, 0] * P[0, 1] + s[:, 1] * P[1, 1] + uc * G[1]
        out: FloatArray = np.column_stack((np.clip(xv, -lim, lim), xv_dot))
        return out


def _mean_map(A: FloatArray, B: FloatArray, h: float) -> FloatArray:
    """Row ``[k_x, k_v, k_u]``: the mean of ``x(t) = [1, 0] s(t)`` over ``[0, h]`` under a held
    input, from Van Loan's integrals ``int e^(A t)`` and ``int int e^(A tau)``."""
    n = A.shape[0]
    M = np.zeros((3 * n, 3 * n))
    M[:n, :n] = A
    M[:n, n : 2 * n] = np.eye(n)
    M[n : 2 * n, 2 * n :] = np.eye(n)
    E = scipy.linalg.expm(M * h)
    I1, I2 = E[:n, n : 2 * n], E[:n, 2 * n :]
    return np.concatenate([I1[0] / h, (I2 @ B)[0] / h])


def heun(
    m: LinearizationModel, X: FloatArray, xv: FloatArray, F_L: FloatArray, h: float
) -> FloatArray:
    """One Heun (RK2) step of ``h`` s of the model on ``X = [ydot, p1, p2]`` (N, 3), ``xv``
    (the valve opening, m) and ``F_L`` (N) held."""
    k0 = rates(m, X, xv, F_L)
    k1 = rates(m, X + h * k0, xv, F_L)
    k0 += k1
    k0 *= 0.5 * h
    k0 += X
    return k0


def predict_mid_interval(
    m: LinearizationModel,
    X: FloatArray,
    F_L: FloatArray,
    u_in_flight: FloatArray,
    u_next: FloatArray,
    Ts: float,
    spool: SpoolEstimator | None = None,
    s0: FloatArray | None = None,
) -> FloatArray:
    """``X = [ydot, p1, p2]`` when the next command takes effect.

    That is the middle of the interval it acts on, ``t_k + (d + 1/2) Ts``, and with a spool
    model ``lag_s`` later still (`SpoolEstimator`).

    Parameters
    ----------
    m : LinearizationModel
    X : ndarray, shape (N, 3)
        Measured ``ydot`` (m/s), ``p1``, ``p2`` (Pa) at ``t_k``.
    F_L : ndarray, shape (N,)
        Load model, N (held over the horizon).
    u_in_flight : ndarray, shape (N, d)
        Commands in flight, oldest first: the one acting on ``[t_k, t_(k+1))`` first.
    u_next : ndarray, shape (N,)
        The new command (or a guess of it), acting from ``t_(k+d)``.
    Ts : float
        Sampling period, s.
    spool, s0 : SpoolEstimator and ndarray (N, 2), optional
        Second-order spool model and its state at ``t_k``; without them the valve opening
        is the (clipped) command itself.

    Returns
    -------
    ndarray, shape (N, 3)
        The predicted ``[ydot, p1, p2]`` at ``t_k + (d + 1/2) Ts`` (+ ``lag_s``).
    """
    lim = m.spool_limit
    d = u_in_flight.shape[1]
    if spool is None or s0 is None:
        for j in range(d):
            X = heun(m, X, np.clip(u_in_flight[:, j], -lim, lim), F_L, Ts)
        return heun(m, X, np.clip(u_next, -lim, lim), F_L, 0.5 * Ts)
    s = s0
    for j in range(d):
        u = u_in_flight[:, j]
        X = heun(m, X, spool.mean_position(s, u), F_L, Ts)  # the mean opening, exactly
        s = spool.advance(s, u)
    return heun(m, X, spool.mean_position(s, u_next, lead=True), F_L, spool.lead_s)
