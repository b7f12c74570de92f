"""Sampled-data servo design: the paper's LQR designed for the sampling period and the delay.

The paper designs in continuous time (Steps 5-7); the controller runs at ``Ts`` with a
zero-order hold on the spool command and ``d`` samples of transport delay (the command computed
from the measurement at ``t_k`` acts on ``[t_(k+d), t_(k+d+1))``). Discretising the continuous
gains naively costs accuracy (NOTES.md: 5.8 mm at 1 kHz with one sample of delay), mostly because
the feedback linearisation of eq. (12), evaluated at ``t_k`` and held, cancels the hydraulic
stiffness term of ``L_f^3 h`` (``-(A_6^2/lambda_1 + A_7^2/lambda_3) ydot / M_a``, a resonance
at omega_h ~ 53 rad/s) only at the sample instant.

`discrete_servo_lqr` therefore

1. keeps that linear part in the model the LQR sees instead of pretending it is cancelled:
   the plant is ``z' = (A_b - B_b F) z + B_b w`` with ``w = v + F z`` the held input (what the
   linearisation applies, `controller.linearization.retained_feedback` gives ``F``);
2. discretises plant and cost exactly for a zero-order hold on ``w`` (``expm``; Van Loan's
   integral for the cost of the continuous weights ``Q``, ``R`` on ``[z; z_c]`` and the
   paper's virtual input ``v = w - F z``);
3. discretises the internal model of Step 4 exactly (ZOH on the sampled error);
4. appends the ``d`` commands in flight as states (``w_(k-d), ..., w_(k-1)``);
5. solves the discrete Riccati equation (scipy ``solve_discrete_are`` with the cross term).

As ``Ts -> 0`` (no delay) the gains expressed on ``v`` tend to the continuous ``K_T``: the paper's
weights stay the default. The law is ``v_k = -K_b z_k - K_c z_c,k - K_d [w_(k-d) ... w_(k-1)]``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from controller.design import (
    FloatArray,
    ServoDesign,
    _weights,
    check_controllable,
    check_dimensions,
    check_rank_condition,
    check_system,
    internal_model,
    internal_model_roots,
    lqr,
    servo_lqr,
)
from hil.errors import DesignError


def _check_period(Ts: float) -> float:
    if not np.isfinite(Ts) or Ts <= 0:
        raise DesignError(f"Ts: sampling period must be > 0 s, got {Ts}")
    return float(Ts)


#: The longest transport delay a design accepts, in samples: the augmented state grows with
#: it (and the rig's delay is one sample); an unbounded one allocated GBs of matrices.
MAX_DELAY_SAMPLES = 10


def _check_delay(delay_samples: int) -> int:
    if int(delay_samples) != delay_samples or not 0 <= delay_samples <= MAX_DELAY_SAMPLES:
        raise DesignError(
            f"delay_samples: expected an integer 0..{MAX_DELAY_SAMPLES}, got {delay_samples}"
        )
    return int(delay_samples)


def c2d_zoh(A: ArrayLike, B: ArrayLike, Ts: float) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation ``x_(k+1) = Phi x_k + Gamma u_k``.

    ``expm([[A, B], [0, 0]] Ts) = [[Phi, Gamma], [0, I]]``.
    """
    A_ = np.atleast_2d(np.asarray(A, dtype=float))
    B_ = np.atleast_2d(np.asarray(B, dtype=float))
    n = A_.shape[0]
    if A_.shape != (n, n) or B_.shape[0] != n:
        raise DesignError(f"A, B: incompatible shapes {A_.shape} and {B_.shape}")
    Ts = _check_period(Ts)
    p = B_.shape[1]
    M = np.zeros((n + p, n + p))
    M[:n, :n] = A_
    M[:n, n:] = B_
    E = scipy.linalg.expm(M * Ts)
    return E[:n, :n], E[:n, n:]


def internal_model_zoh(A_c: ArrayLike, B_c: ArrayLike, Ts: float) -> tuple[FloatArray, FloatArray]:
    """The internal model of Step 4 discretised exactly: ``z_c,(k+1) = A_d z_c,k + B_d e_k``.

    Its eigenvalues are ``exp(lambda_i Ts)`` for the roots ``lambda_i`` of phi(s): for
    ``sin(w t)`` they sit on the unit circle at ``exp(+/- j w Ts)``.
    """
    return c2d_zoh(A_c, B_c, Ts)


def sampled_cost(
    A: ArrayLike, B: ArrayLike, W: ArrayLike, Ts: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Van Loan's discretisation of a quadratic cost under a zero-order hold.

    For ``x' = A x + B u`` with ``u`` held over one period, returns ``(Q_d, R_d, N_d)`` with
    ``integral_0^Ts [x; u]' W [x; u] dt = [x_k; u_k]' [[Q_d, N_d], [N_d', R_d]] [x_k; u_k]``.

    Parameters
    ----------
    W : array_like, shape (n + p, n + p)
        Symmetric weight of the continuous cost on ``[x; u]``.
    """
    A_ = np.atleast_2d(np.asarray(A, dtype=float))
    B_ = np.atleast_2d(np.asarray(B, dtype=float))
    n, p = B_.shape
    W_ = np.asarray(W, dtype=float)
    if W_.shape != (n + p, n + p):
        raise DesignError(f"W: expected shape {(n + p, n + p)}, got {W_.shape}")
    Ts = _check_period(Ts)
    m = n + p
    F = np.zeros((m, m))
    F[:n, :n] = A_
    F[:n, n:] = B_
    M = np.block([[-F.T, W_], [np.zeros((m, m)), F]]) * Ts
    E = scipy.linalg.expm(M)
    Wd = E[m:, m:].T @ E[:m, m:]
    Wd = 0.5 * (Wd + Wd.T)
    return Wd[:n, :n], Wd[n:, n:], Wd[:n, n:]


def check_sampling(A: ArrayLike, Ts: float) -> None:
    """Raise `DesignError` if sampling at ``Ts`` is pathological for ``A`` (Kalman-Ho-Narendra).

    A controllable continuous pair stays controllable under a zero-order hold unless two
    eigenvalues with the same real part differ in imaginary part by a multiple of 2 pi / Ts
    (e.g. the internal model's +/- j w when ``w Ts`` is a multiple of pi).
    """
    Ts = _check_period(Ts)
    lam = np.linalg.eigvals(np.atleast_2d(np.asarray(A, dtype=float)))
    for i in range(lam.size):
        for j in range(i + 1, lam.size):
            dr = abs(lam[i].real - lam[j].real)
            di = abs(lam[i].imag - lam[j].imag) * Ts / (2 * np.pi)
            k = round(di)
            if k >= 1 and dr <= 1e-9 * (1 + abs(lam[i])) and abs(di - k) < 1e-9:
                raise DesignError(
                    f"Ts = {Ts:g} s: pathological sampling, modes {lam[i]:.6g} and {lam[j]:.6g}"
                    " alias onto each other (controllability is lost)"
                )


def dlqr(
    A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, N: ArrayLike | None = None
) -> tuple[FloatArray, FloatArray, NDArray[np.complex128]]:
    """Discrete LQR ``u_k = -K x_k`` minimising ``sum x'Qx + u'Ru + 2 x'N u``.

    Returns ``(K, S, E)`` like python-control's ``dlqr``: gain, Riccati solution, closed-loop
    eigenvalues of ``A - B K``.
    """
    A_ = np.atleast_2d(np.asarray(A, dtype=float))
    B_ = np.atleast_2d(np.asarray(B, dtype=float))
    Q_, R_ = _weights(Q, R, A_.shape[0], B_.shape[1])
    N_ = np.zeros(B_.shape) if N is None else np.asarray(N, dtype=float).reshape(B_.shape)
    try:
        S = scipy.linalg.solve_discrete_are(A_, B_, Q_, R_, s=N_)
    except (np.linalg.LinAlgError, ValueError) as err:
        raise DesignError(f"discrete Riccati equation has no stabilising solution: {err}") from err
    K = np.linalg.solve(R_ + B_.T @ S @ B_, B_.T @ S @ A_ + N_.T)
    E = np.linalg.eigvals(A_ - B_ @ K)
    if np.max(np.abs(E)) >= 1:
        raise DesignError("discrete LQR closed loop is not stable")
    return K, S, E


def delayed_system(
    Phi: ArrayLike, Gamma: ArrayLike, delay_samples: int
) -> tuple[FloatArray, FloatArray]:
    """Append ``d`` samples of input delay as states ``[x; w_(k-d); ...; w_(k-1)]``.

    The input applied over ``[t_k, t_(k+1))`` is ``w_(k-d)``; the new command ``w_k`` enters
    the last slot. ``d = 0`` returns the system unchanged.
    """
    P = np.atleast_2d(np.asarray(Phi, dtype=float))
    G = np.atleast_2d(np.asarray(Gamma, dtype=float))
    d = _check_delay(delay_samples)
    if d == 0:
        return P, G
    n, p = G.shape
    N = n + p * d
    A = np.zeros((N, N))
    B = np.zeros((N, p))
    A[:n, :n] = P
    A[:n, n : n + p] = G
    for i in range(d - 1):  # shift the buffer towards the oldest slot
        A[n + i * p : n + (i + 1) * p, n + (i + 1) * p : n + (i + 2) * p] = np.eye(p)
    B[N - p :, :] = np.eye(p)
    return A, B


@dataclass(frozen=True)
class DiscreteServoDesign:
    """Gains of the sampled servo law (see the module docstring).

    ``v_k = -K_b z_k - K_c z_c,k - K_d [w_(k-d); ...; w_(k-1)]`` with ``w = v + F z`` the
    held input stored in the delay buffer.

    Attributes
    ----------
    Ts : float
        Sampling period, s.
    delay_samples : int
        Transport delay ``d`` in samples.
    K_b : ndarray, shape (p, n)
    K_c : ndarray, shape (p, q l)
    K_d : ndarray, shape (p, p d)
    F : ndarray, shape (p, n)
        Linear part of the plant kept in the model (``w = v + F z``).
    A_d, B_d : ndarray
        Exactly discretised internal model.
    poles_z : ndarray
        Closed-loop eigenvalues of the sampled loop on the design model (unit circle = 1).
    poles_s : ndarray
        The same as ``log(z) / Ts`` (rad/s), comparable with the continuous poles; the delay
        states give poles at ``z ~ 0`` that map to very negative values.
    method : str
        ``"discrete"`` (designed for Ts and delay) or ``"naive"`` (continuous gains sampled).
    K_a : ndarray, shape (p, n_a)
        On the actuator states ``[w_a, w_a']`` (``n_a = 0`` without an actuator model); the
        law is then ``v_k = ... - K_a a_k``.
    actuator : (omega_rad_s, zeta) or None
        The actuator model the design assumed.
    """

    Ts: float
    delay_samples: int
    K_b: FloatArray
    K_c: FloatArray
    K_d: FloatArray
    F: FloatArray
    A_d: FloatArray
    B_d: FloatArray
    poles_z: NDArray[np.complex128]
    poles_s: NDArray[np.complex128]
    method: str
    K_a: FloatArray = dataclasses.field(default_factory=lambda: np.zeros((1, 0)))
    actuator: tuple[float, float] | None = None

    @property
    def K_T(self) -> FloatArray:
        """``[K_b, K_c]`` on ``[z; z_c]``, comparable with the continuous ``K_T``."""
        return np.hstack([self.K_b, self.K_c])


def _design_model(
    A_p: FloatArray,
    B_p: FloatArray,
    C_p: FloatArray,
    D_p: FloatArray,
    A_c: FloatArray,
    B_c: FloatArray,
    Ts: float,
    delay_samples: int,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Sampled series system on ``[x_p; z_c; buffer]`` with the held input ``w``.

    ``x_p' = A_p x_p + B_p w`` is the design plant (``A_b - B_b F``, possibly with actuator
    states); returns also the discretised internal model ``A_d, B_d``.
    """
    Phi_p, Gam_p = c2d_zoh(A_p, B_p, Ts)
    A_d, B_d = internal_model_zoh(A_c, B_c, Ts)
    n, m = A_p.shape[0], A_c.shape[0]
    # z_c,(k+1) = A_d z_c,k + B_d e_k, e_k = y_r - C_p x_k - D_p w_k (y_r is exogenous)
    Phi_X = np.block([[Phi_p, np.zeros((n, m))], [-B_d @ C_p, A_d]])
    Gam_X = np.vstack([Gam_p, -B_d @ D_p])
    Phi_Y, Gam_Y = delayed_system(Phi_X, Gam_X, delay_samples)
    return Phi_Y, Gam_Y, A_d, B_d


def actuator_model(omega_rad_s: float, zeta: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Second-order actuator ``w_a'' = omega^2 (w - w_a) - 2 zeta omega w_a'`` as ``(A, B, C)``.

    States ``[w_a, w_a']``; unit static gain. For the spool of the plant emulator
    (``valve.spool_model = "second_order"``), seen through the linearisation's gain.
    """
    if not (np.isfinite(omega_rad_s) and omega_rad_s > 0):
        raise DesignError(f"actuator: natural frequency must be > 0 rad/s, got {omega_rad_s}")
    if not (np.isfinite(zeta) and zeta > 0):
        raise DesignError(f"actuator: damping must be > 0, got {zeta}")
    w2 = omega_rad_s * omega_rad_s
    A = np.array([[0.0, 1.0], [-w2, -2.0 * zeta * omega_rad_s]])
    return A, np.array([[0.0], [w2]]), np.array([[1.0, 0.0]])


def _poles_s(poles_z: NDArray[np.complex128], Ts: float) -> NDArray[np.complex128]:
    """``log(z) / Ts``; a pole at ``z = 0`` (a pure delay) maps to ``-inf``."""
    z = np.asarray(poles_z, dtype=complex)
    with np.errstate(divide="ignore"):
        re = np.log(np.abs(z)) / Ts
    out: NDArray[np.complex128] = re + 1j * (np.angle(z) / Ts)
    return out


def _retained(F: ArrayLike | None, n: int, p: int) -> FloatArray:
    if F is None:
        return np.zeros((p, n))
    F_ = np.atleast_2d(np.asarray(F, dtype=float))
    if F_.shape != (p, n):
        raise DesignError(f"F: expected shape {(p, n)}, got {F_.shape}")
    if not np.all(np.isfinite(F_)):
        raise DesignError("F: contains NaN or inf")
    return F_


def discrete_servo_lqr(
    A_b: ArrayLike,
    B_b: ArrayLike,
    C_b: ArrayLike,
    D_b: ArrayLike,
    freqs_rad_s: Sequence[float],
    Q: ArrayLike,
    R: ArrayLike,
    Ts: float,
    delay_samples: int = 0,
    F: ArrayLike | None = None,
    actuator: tuple[float, float] | None = None,
) -> DiscreteServoDesign:
    """Sampled-data servo LQR for period ``Ts`` and ``delay_samples`` of transport delay.

    Parameters
    ----------
    A_b, B_b, C_b, D_b : array_like
        Continuous controlled system of eq. (13) as the linearisation would make it exactly.
    freqs_rad_s : sequence of float
        Frequencies of the reference and the disturbance (Step 2).
    Q, R : array_like
        Continuous weights on ``[z; z_c]`` and on ``v`` (the paper's, as for `servo_lqr`).
    Ts : float
        Sampling period, s.
    delay_samples : int
        Transport delay in whole samples.
    F : array_like, shape (p, n), optional
        Linear part of the plant the held input does not cancel (``w = v + F z``); zero when
        omitted.
    actuator : (omega_rad_s, zeta), optional
        Second-order actuator between the held input and the plant (`actuator_model`): the
        applied ``w`` is its output, its two states join the design (gains ``K_a``) and the
        cost is on the commanded ``v = w - F z``. None: the input acts directly.

    Raises
    ------
    DesignError
        As `servo_lqr`, plus a bad period, delay or ``F``, or no stabilising discrete solution.
    """
    A, B, C, D = check_system(A_b, B_b, C_b, D_b)
    check_dimensions(B, C)
    check_controllable(A, B, "(A_b, B_b)")
    Ts = _check_period(Ts)
    d = _check_delay(delay_samples)
    n, p = B.shape
    F_ = _retained(F, n, p)
    A_c, B_c = internal_model(freqs_rad_s, C.shape[0])
    check_rank_condition(A, B, C, D, internal_model_roots(A_c))
    m = A_c.shape[0]
    Q_, R_ = _weights(Q, R, n + m, p)

    # design plant on [z; a] (a: actuator states, none for an ideal actuator), input w
    if actuator is None:
        A_p, B_p, C_p, D_p = A - B @ F_, B, C, D
        n_a = 0
    else:
        if p != 1:
            raise DesignError("actuator: only single-input designs model an actuator")
        A_a, B_a, C_a = actuator_model(*actuator)
        n_a = A_a.shape[0]
        A_p = np.block([[A - B @ F_, B @ C_a], [np.zeros((n_a, n)), A_a]])
        B_p = np.vstack([np.zeros((n, p)), B_a])
        C_p = np.hstack([C, D @ C_a])
        D_p = np.zeros_like(D)
    n_p = n + n_a
    # weights on [z; a; z_c]: the paper's on z and z_c, none on the actuator states
    Q_p = np.zeros((n_p + m, n_p + m))
    Q_p[:n, :n] = Q_[:n, :n]
    Q_p[:n, n_p:] = Q_[:n, n:]
    Q_p[n_p:, :n] = Q_[n:, :n]
    Q_p[n_p:, n_p:] = Q_[n:, n:]

    # Continuous cost on [z; a; z_c; w] with the commanded v = w - F z, ZOH on w (Van Loan).
    A_T = np.block([[A_p, np.zeros((n_p, m))], [-B_c @ C_p, A_c]])
    B_T = np.vstack([B_p, -B_c @ D_p])
    F_T = np.hstack([F_, np.zeros((p, n_a + m))])
    W = np.block([[Q_p + F_T.T @ R_ @ F_T, -F_T.T @ R_], [-R_ @ F_T, R_]])
    Qd, Rd, Nd = sampled_cost(A_T, B_T, W, Ts)

    check_controllable(A_T, B_T, "(A_T, B_T)")
    check_sampling(A_T, Ts)
    Phi_Y, Gam_Y, A_d, B_d = _design_model(A_p, B_p, C_p, D_p, A_c, B_c, Ts, d)
    # Cost of the interval on which w_k acts, attributed to the decision w_k:
    # X_(k+d) = P Y_k + (terms of w_k: none), so the stage cost is [P Y; w]' Wd [P Y; w].
    nx = n_p + m
    P = np.linalg.matrix_power(Phi_Y, d)[:nx, :]
    Qy = P.T @ Qd @ P
    Ny = P.T @ Nd
    K, _, E = dlqr(Phi_Y, Gam_Y, 0.5 * (Qy + Qy.T), Rd, Ny)
    K_z, K_a, K_c, K_d = K[:, :n], K[:, n:n_p], K[:, n_p:nx], K[:, nx:]
    return DiscreteServoDesign(
        Ts=Ts,
        delay_samples=d,
        K_b=K_z + F_,
        K_c=K_c,
        K_d=K_d,
        K_a=K_a,
        actuator=None if actuator is None else (float(actuator[0]), float(actuator[1])),
        F=F_,
        A_d=A_d,
        B_d=B_d,
        poles_z=E,
        poles_s=_poles_s(E, Ts),
        method="discrete",
    )


def sampled_loop_poles(
    A_b: ArrayLike,
    B_b: ArrayLike,
    C_b: ArrayLike,
    D_b: ArrayLike,
    A_c: ArrayLike,
    B_c: ArrayLike,
    K_b: ArrayLike,
    K_c: ArrayLike,
    K_d: ArrayLike | None,
    F: ArrayLike | None,
    Ts: float,
    delay_samples: int,
) -> NDArray[np.complex128]:
    """Eigenvalues of a sampled servo loop ``v_k = -K_b z - K_c z_c - K_d buffer`` on the model.

    The plant is ``z' = (A_b - B_b F) z + B_b w`` with ``w_k = v_k + F z_k`` held and delayed
    by ``delay_samples``: the loop that the linearisation evaluated at the sample makes.
    """
    A, B, C, D = check_system(A_b, B_b, C_b, D_b)
    n, p = B.shape
    F_ = _retained(F, n, p)
    d = _check_delay(delay_samples)
    Ac = np.atleast_2d(np.asarray(A_c, dtype=float))
    Bc = np.atleast_2d(np.asarray(B_c, dtype=float))
    Phi_Y, Gam_Y, _, _ = _design_model(A - B @ F_, B, C, D, Ac, Bc, _check_period(Ts), d)
    Kd = np.zeros((p, p * d)) if K_d is None else np.atleast_2d(np.asarray(K_d, dtype=float))
    K_w = np.hstack([np.atleast_2d(K_b) - F_, np.atleast_2d(K_c), Kd])
    if K_w.shape != (p, Phi_Y.shape[0]):
        raise DesignError(f"gains: expected {Phi_Y.shape[0]} columns in total, got {K_w.shape[1]}")
    return np.linalg.eigvals(Phi_Y - Gam_Y @ K_w)


def naive_discrete(
    design: ServoDesign,
    A_b: ArrayLike,
    B_b: ArrayLike,
    C_b: ArrayLike,
    D_b: ArrayLike,
    Ts: float,
    delay_samples: int = 0,
    F: ArrayLike | None = None,
) -> DiscreteServoDesign:
    """The continuous design sampled as is: ``v_k = -K_b z_k - K_c z_c,k``, no delay states.

    The internal model is still discretised exactly. ``poles_z`` are those of the loop this
    makes on the design model with ``F`` (`sampled_loop_poles`), so they show what the delay
    and the held linearisation do to the continuous gains.
    """
    Ts = _check_period(Ts)
    d = _check_delay(delay_samples)
    A, B, C, D = check_system(A_b, B_b, C_b, D_b)
    n, p = B.shape
    F_ = _retained(F, n, p)
    A_d, B_d = internal_model_zoh(design.A_c, design.B_c, Ts)
    K_d = np.zeros((p, p * d))
    E = sampled_loop_poles(
        A, B, C, D, design.A_c, design.B_c, design.K_b, design.K_c, K_d, F_, Ts, d
    )
    return DiscreteServoDesign(
        Ts=Ts,
        delay_samples=d,
        K_b=design.K_b.copy(),
        K_c=design.K_c.copy(),
        K_d=K_d,
        F=F_,
        A_d=A_d,
        B_d=B_d,
        poles_z=E,
        poles_s=_poles_s(E, Ts),
        method="naive",
    )


__all__ = [
    "DiscreteServoDesign",
    "c2d_zoh",
    "delayed_system",
    "discrete_servo_lqr",
    "dlqr",
    "internal_model_zoh",
    "lqr",
    "naive_discrete",
    "sampled_cost",
    "sampled_loop_poles",
    "servo_lqr",
]
