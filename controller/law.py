"""The sampled control law of one controller tick, a pure function over N legs.

Per leg and per tick ``t_k`` (all arrays shape (N,)):

1. coordinates of eq. (8) from the measured ``y, ydot, p1, p2``; the load-compensated
   ``zeta = (y, ydot, z3 - F_L_hat/M_a)`` (see `controller.linearization`);
2. tracking error ``e = y_ref - y`` (Fig. 5b);
3. servo law ``v = -K_b zeta - K_c z_c - K_d [w_(k-d) ... w_(k-1)] - K_a a`` (Steps 8-9,
   with the delay states and, for a second-order spool, the actuator states ``a`` of
   `controller.discrete`; ``K_d``, ``K_a`` are empty without delay or spool model and for the
   naive design);
4. linearisation, solving ``L_g L_f^2 h(sgn u) u = ...`` with the sign rule of
   `linearization.invert_gain`:

   - ``"naive"``: eq. (12) at the measured state, ``u = (v - L_f^3 h - q_L) / L_g L_f^2 h``;
   - ``"discrete"``: the held input ``w = v + F zeta`` of the sampled design is realised at
     the state predicted for the middle of the interval the command acts on
     (`controller.prediction`): ``u = (w - r) / L_g L_f^2 h`` with the nonlinear remainder
     ``r`` (`linearization.remainder`) and the gain evaluated there;
5. saturation at ``+/- u_limit_m``; the held input the saturated command really applies,
   ``w = r + gain u``, is kept in the delay buffer (the delay states carry what was sent,
   not what was wished);
6. internal model ``z_c <- A_d z_c + B_d e`` (exact ZOH, `discrete.internal_model_zoh`);
   spool estimate advanced with the command acting on ``[t_k, t_(k+1))``.

Anti-windup (conditional integration). On a leg whose command is saturated, the error is not
integrated (``z_c <- A_d z_c``: the internal model keeps turning freely with the sinusoid it
holds) whenever integrating it would push ``v`` further in the saturated direction
(``-K_c B_d e`` has the sign of ``u_unsat``); otherwise it integrates as usual. The switch is
off with ``ControllerParams.anti_windup = False``.

`step` reads no clock, logs nothing and does not mutate its inputs: it returns a new
`ControllerState`. Shapes are checked once by `initial_state` and `controller_params`, not in
the loop.

Two implementations, equal bit for bit: `reference_step`, the steps above as array functions
over the legs (the readable statement), and `step`, the same operations per leg in Python
floats (`controller.law_kernel`, compiled with the `ControllerParams`): at four legs numpy's
per-call overhead, not arithmetic, is the cost. `step` is `step_rows` with arrays converted at
the boundary; the controller node calls `step_rows` itself every cycle, with its measurements
and the state kept as Python lists (`initial_rows`, `state_rows`, `state_from_rows`).
Sums of products are taken left to right (`ordered_dot`), never by BLAS, so the result is also
the same on every machine.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controller.design import (
    PAPER_OMEGA_RAD_S,
    PAPER_Q,
    PAPER_R,
    servo_lqr,
    triple_integrator,
)
from controller.discrete import DiscreteServoDesign, discrete_servo_lqr, naive_discrete
from controller.law_coefficients import compile_law, state_widths
from controller.law_kernel import KernelOut, LawKernel, Rows, Values
from controller.linearization import (
    LinearizationModel,
    coordinates,
    invert_gain,
    lie_derivatives,
    remainder,
    retained_feedback,
    solve_input,
)
from controller.prediction import SpoolEstimator, predict_mid_interval
from hil.config import RigParams, SpoolModel
from hil.errors import DesignError

FloatArray = NDArray[np.float64]
DesignMethod = Literal["discrete", "naive"]
METHODS: tuple[DesignMethod, ...] = ("discrete", "naive")


@dataclass(frozen=True)
class Gains:
    """Gains of the sampled servo law for one output (q = 1, the paper's leg).

    Attributes
    ----------
    K_b : ndarray, shape (3,)
        On ``zeta``.
    K_c : ndarray, shape (l,)
        On the internal model state ``z_c``.
    K_d : ndarray, shape (d,)
        On the held inputs in flight, oldest first (empty without delay states).
    F : ndarray, shape (3,)
        Retained linear part, ``w = v + F zeta``.
    A_d : ndarray, shape (l, l)
    B_d : ndarray, shape (l,)
        Exactly discretised internal model.
    Ts : float
        Sampling period, s.
    delay_samples : int
        Transport delay the design assumed.
    method : str
        ``"discrete"`` or ``"naive"``.
    K_a : ndarray, shape (n_a,)
        On the actuator states ``a = [w_a, w_a']`` (empty without a spool model).
    spool : SpoolEstimator or None
        The spool model of the ``"discrete"`` design for a second-order spool.
    """

    K_b: FloatArray
    K_c: FloatArray
    K_d: FloatArray
    F: FloatArray
    A_d: FloatArray
    B_d: FloatArray
    Ts: float
    delay_samples: int
    method: str
    K_a: FloatArray = dataclasses.field(default_factory=lambda: np.zeros(0))
    spool: SpoolEstimator | None = None

    @classmethod
    def from_design(cls, d: DiscreteServoDesign, spool_limit_m: float = np.inf) -> Gains:
        """Single-output gains of a `DiscreteServoDesign` (``spool_limit_m`` for its spool)."""
        if d.K_b.shape[0] != 1 or d.B_d.shape[1] != 1:
            raise DesignError(
                f"Gains: the law is single-input single-output, got K_b {d.K_b.shape}"
            )
        return cls(
            K_b=d.K_b[0].copy(),
            K_c=d.K_c[0].copy(),
            K_d=d.K_d[0].copy(),
            F=d.F[0].copy(),
            A_d=d.A_d.copy(),
            B_d=d.B_d[:, 0].copy(),
            Ts=d.Ts,
            delay_samples=d.delay_samples,
            method=d.method,
            K_a=d.K_a[0].copy(),
            spool=None
            if d.actuator is None
            else SpoolEstimator.create(d.actuator[0], d.actuator[1], d.Ts, spool_limit_m),
        )


@dataclass(frozen=True)
class ControllerParams:
    """Everything the law needs, fixed at start-up.

    Attributes
    ----------
    model : LinearizationModel
        The controller's model of a leg (paper Sec. 4).
    gains : Gains
    u_limit_m : float
        Spool command saturation, m.
    anti_windup : bool
        Conditional integration of the internal model under saturation.
    load_compensation : bool
        Use ``F_L_hat``, ``dF_L_hat`` (``Q~_1`` of eq. 12); when False they are ignored.
    predict : bool
        Evaluate the linearisation at the state predicted for the middle of the interval the
        command acts on (`predict`), cancelling only the nonlinear remainder there (the
        ``"discrete"`` design); False: eq. (12) at the measured state (``"naive"``).
    kernel : LawKernel
        The law built for these parameters (`law_coefficients.compile_law`: a
        `law_kernel.LawKernel` of their plain numbers), on construction (also by
        `dataclasses.replace`); not an argument.
    state_widths : tuple of 4 int
        Widths of ``z_c``, ``w_buf``, ``u_hist``, ``spool`` in the state
        (`law_coefficients.state_widths`), also set on construction.
    """

    model: LinearizationModel
    gains: Gains
    u_limit_m: float
    anti_windup: bool = True
    load_compensation: bool = True
    predict: bool = True
    kernel: LawKernel = dataclasses.field(init=False, repr=False, compare=False)
    state_widths: tuple[int, int, int, int] = dataclasses.field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "kernel", compile_law(self))
        object.__setattr__(self, "state_widths", state_widths(self))

    def __reduce__(self) -> tuple[type[ControllerParams], tuple[object, ...]]:
        """Pickle the parameters, not the kernel (a native class when compiled with mypyc):
        unpickling builds it again."""
        args = (self.model, self.gains, self.u_limit_m, self.anti_windup)
        return (ControllerParams, (*args, self.load_compensation, self.predict))


@dataclass(frozen=True)
class ControllerState:
    """State carried from tick to tick.

    Attributes
    ----------
    z_c : ndarray, shape (N, l)
        Internal model (servo compensator) state.
    w_buf : ndarray, shape (N, d)
        Held inputs in flight ``w_(k-d), ..., w_(k-1)`` (m/s^3), oldest first.
    u_hist : ndarray, shape (N, max(d, 2))
        Spool commands ``u_(k-max(d,2)), ..., u_(k-1)`` (m), oldest first: the ones in flight
        and the last two, used to predict the state at the application time.
    spool : ndarray, shape (N, 2) or (N, 0)
        Estimated spool position and velocity ``[xv, xv']`` at ``t_k`` (m, m/s), from the
        commands sent; empty without a spool model.
    k : int
        Number of ticks taken.
    """

    z_c: FloatArray
    w_buf: FloatArray
    u_hist: FloatArray
    spool: FloatArray
    k: int = 0

    @property
    def n_legs(self) -> int:
        """Number of legs N."""
        return int(self.z_c.shape[0])


@dataclass(frozen=True)
class Internals:
    """Per-leg quantities of one tick, for logging (arrays shape (N,) unless noted).

    Attributes
    ----------
    t_s : float
        Time of the tick, s (as given to `step`).
    e : ndarray
        Tracking error ``y_ref - y``, m.
    z : ndarray, shape (N, 3)
        Coordinates of eq. (8) (``z3`` without the load), m, m/s, m/s^2.
    z_c : ndarray, shape (N, l)
        Internal model state used in this tick.
    v : ndarray
        Commanded jerk, m/s^3.
    u_unsat : ndarray
        Spool command before saturation, m.
    branch : ndarray
        Sign branch of the linearisation (+1, -1, 0).
    saturated : ndarray of bool
        The command hit the limit.
    """

    t_s: float
    e: FloatArray
    z: FloatArray
    z_c: FloatArray
    v: FloatArray
    u_unsat: FloatArray
    branch: FloatArray
    saturated: NDArray[np.bool_]


def initial_state(n_legs: int, params: ControllerParams | None = None) -> ControllerState:
    """Zero internal model and an empty delay line (as if zero had been held).

    Parameters
    ----------
    n_legs : int
        Number of legs N (>= 1).
    params : ControllerParams, optional
        Sizes the state for its gains (default: the paper's internal model, l = 2, no delay).
    """
    if isinstance(n_legs, bool) or int(n_legs) != n_legs or n_legs < 1:
        raise DesignError(f"n_legs: expected an integer >= 1, got {n_legs!r}")
    n = int(n_legs)
    ell = 2 if params is None else params.gains.A_d.shape[0]
    d = 0 if params is None else params.gains.K_d.shape[0]
    h = 2 if params is None else max(params.gains.delay_samples, 2)
    n_s = 0 if params is None or params.gains.spool is None else 2
    return ControllerState(
        z_c=np.zeros((n, ell)),
        w_buf=np.zeros((n, d)),
        u_hist=np.zeros((n, h)),
        spool=np.zeros((n, n_s)),
    )


def initial_rows(n_legs: int, params: ControllerParams) -> Rows:
    """`initial_state` as the rows of `step_rows`: ``[*z_c, *w_buf, *u_hist, *spool]`` per leg.

    Raises
    ------
    DesignError
        ``n_legs`` is not an integer >= 1.
    """
    return state_rows(initial_state(n_legs, params))


def state_rows(state: ControllerState) -> Rows:
    """The state as rows ``[*z_c, *w_buf, *u_hist, *spool]``, one per leg (`step_rows`)."""
    S = np.concatenate((state.z_c, state.w_buf, state.u_hist, state.spool), axis=1)
    rows: Rows = S.tolist()
    return rows


def state_from_rows(params: ControllerParams, rows: Rows, k: int = 0) -> ControllerState:
    """A `ControllerState` from the rows of `step_rows` (``k`` ticks taken).

    One array for the whole state; the fields are views of its columns.
    """
    a, d, h, n_s = params.state_widths
    S = np.array(rows, dtype=float).reshape(len(rows), a + d + h + n_s)
    b, c = a + d, a + d + h
    return ControllerState(z_c=S[:, :a], w_buf=S[:, a:b], u_hist=S[:, b:c], spool=S[:, c:], k=k)


def step_rows(
    params: ControllerParams,
    state: Rows,
    y: Values,
    ydot: Values,
    p1: Values,
    p2: Values,
    y_ref: Values,
    F_L_hat: Values,
    dF_L_hat: Values,
) -> KernelOut:
    """One tick of the law for N legs on Python floats: what `step` is built on.

    Parameters
    ----------
    params : ControllerParams
    state : list of list of float
        A row ``[*z_c, *w_buf, *u_hist, *spool]`` per leg (`initial_rows`, or the new state
        of the previous tick); its widths are not checked here (`state_widths`).
    y, ydot, p1, p2, y_ref, F_L_hat, dF_L_hat : list of float, one per leg
        As for `step` (m, m/s, Pa, Pa, m, N, N/s). Lists: the compiled kernel (mypyc)
        rejects other sequences.

    Returns
    -------
    new_state : list of list of float
        The rows of the new state (new lists: ``state`` is not modified).
    out : list of list of float
        A row ``[u, u_unsat, branch, e, v, y, ydot, z3]`` per leg
        (`law_kernel.OUT_COLUMNS`): the saturated command (m) and the internals of
        `Internals` (``z`` is ``(y, ydot, z3)``; ``z_c`` is the input state's).

    Raises
    ------
    DesignError
        The inputs do not all have one value per state row, or (compiled kernel) are not
        lists of numbers.
    """
    try:
        return params.kernel.step(state, y, ydot, p1, p2, y_ref, F_L_hat, dF_L_hat)
    except (ValueError, TypeError) as err:  # the kernel imports no project module
        raise DesignError(f"step_rows: {err}") from err


def ordered_dot(X: FloatArray, w: FloatArray) -> FloatArray:
    """``X @ w`` for ``X`` (N, k) and ``w`` (k,), summed left to right; zeros for ``k = 0``.

    Separate multiplies and adds in a fixed order, unlike ``@`` (BLAS, whose kernels fuse
    multiply-adds and order the sum by machine): the order `controller.law_kernel` repeats.
    """
    if w.shape[0] == 0:
        return np.zeros(X.shape[0])
    out: FloatArray = X[:, 0] * w[0]
    for j in range(1, w.shape[0]):
        out = out + X[:, j] * w[j]
    return out


def servo_update(
    params: ControllerParams,
    z_c: FloatArray,
    e: FloatArray,
    saturated: NDArray[np.bool_],
    u_unsat: FloatArray,
) -> FloatArray:
    """Internal model step ``z_c <- A_d z_c + B_d e`` (Step 9, exact ZOH) with anti-windup.

    On a saturated leg the error is not integrated when that would push ``v`` further in the
    saturated direction (conditional integration, module docstring).
    """
    g = params.gains
    z_free = np.column_stack([ordered_dot(z_c, row) for row in g.A_d])
    inject = e[:, None] * g.B_d
    if params.anti_windup and saturated.any():
        deeper = saturated & (np.sign(-ordered_dot(inject, g.K_c)) == np.sign(u_unsat))
        inject = np.where(deeper[:, None], 0.0, inject)
    out: FloatArray = z_free + inject
    return out


def step(
    params: ControllerParams,
    state: ControllerState,
    y: FloatArray,
    ydot: FloatArray,
    p1: FloatArray,
    p2: FloatArray,
    y_ref: FloatArray,
    F_L_hat: FloatArray,
    dF_L_hat: FloatArray,
    t_s: float,
) -> tuple[ControllerState, FloatArray, Internals]:
    """One tick of the law for N legs, per leg in Python floats (`step_rows`).

    Bit for bit `reference_step` (see there and the module docstring), ~5 times faster at
    four legs. Same parameters and returns.

    Raises
    ------
    DesignError
        The state's widths are not those of ``params`` (`initial_state`).
    """
    z_c, w_buf, u_hist, spool = state.z_c, state.w_buf, state.u_hist, state.spool
    widths = (z_c.shape[1], w_buf.shape[1], u_hist.shape[1], spool.shape[1])
    if widths != params.state_widths:
        raise DesignError(
            f"step: state widths (z_c, w_buf, u_hist, spool) {widths}, the params need "
            f"{params.state_widths}"
        )
    rows, out = step_rows(
        params,
        np.concatenate((z_c, w_buf, u_hist, spool), axis=1).tolist(),
        y.tolist(),
        ydot.tolist(),
        p1.tolist(),
        p2.tolist(),
        y_ref.tolist(),
        F_L_hat.tolist(),
        dF_L_hat.tolist(),
    )
    # one array each for the state and the internals; the fields are views of their columns
    S = np.array(rows)
    a, d, h, _ = widths
    b, c = a + d, a + d + h
    new = ControllerState(
        z_c=S[:, :a], w_buf=S[:, a:b], u_hist=S[:, b:c], spool=S[:, c:], k=state.k + 1
    )
    cols = np.array(out).T  # rows: law_kernel.OUT_COLUMNS
    u, u_unsat = cols[0], cols[1]
    internals = Internals(
        t_s=t_s,
        e=cols[3],
        z=cols[5:8].T,
        z_c=state.z_c,
        v=cols[4],
        u_unsat=u_unsat,
        branch=cols[2],
        saturated=u != u_unsat,
    )
    return new, u, internals


def reference_step(
    params: ControllerParams,
    state: ControllerState,
    y: FloatArray,
    ydot: FloatArray,
    p1: FloatArray,
    p2: FloatArray,
    y_ref: FloatArray,
    F_L_hat: FloatArray,
    dF_L_hat: FloatArray,
    t_s: float,
) -> tuple[ControllerState, FloatArray, Internals]:
    """One tick of the law for N legs as array operations (see the module docstring).

    Parameters
    ----------
    params : ControllerParams
    state : ControllerState
        From `initial_state` or the previous tick.
    y, ydot, p1, p2 : ndarray, shape (N,)
        Measured stroke (m), velocity (m/s) and chamber pressures (Pa).
    y_ref : ndarray, shape (N,)
        Reference stroke at ``t_s``, m.
    F_L_hat, dF_L_hat : ndarray, shape (N,)
        Load model at ``t_s`` and its derivative, N and N/s.
    t_s : float
        Time of the measurement, s (only recorded in the internals).

    Returns
    -------
    new_state : ControllerState
    u : ndarray, shape (N,)
        Saturated spool command, m.
    internals : Internals
    """
    m, g = params.model, params.gains
    if params.load_compensation:
        F_hat, dF_hat = F_L_hat, dF_L_hat
    else:
        F_hat = dF_hat = np.zeros_like(y)
    z = coordinates(m, y, ydot, p1, p2)
    zeta = z.copy()
    zeta[:, 2] -= F_hat / m.M_a
    e = y_ref - y
    v = -(
        ordered_dot(zeta, g.K_b) + ordered_dot(state.z_c, g.K_c) + ordered_dot(state.w_buf, g.K_d)
    )
    lim = params.u_limit_m
    first = state.u_hist.shape[1] - g.delay_samples  # u_hist[:, first:] are in flight
    if params.predict:
        if g.spool is not None:
            # actuator states of the design: the estimated spool seen through the gain
            _, g_pos, g_neg = lie_derivatives(m, ydot, p1, p2)
            s = state.spool
            g_s = np.where(s[:, 0] >= 0.0, g_pos, g_neg)
            r_m = remainder(m, ydot, p1, p2, F_hat, dF_hat)
            v = v - ((g_s * s[:, 0] + r_m) * g.K_a[0] + g_s * s[:, 1] * g.K_a[1])
        w_cmd = v + ordered_dot(zeta, g.F)
        # the state at mid-interval depends on the new command itself (its own first half
        # interval): the linear extrapolation of the last two commands is an O(Ts^2) guess
        u_guess = 2.0 * state.u_hist[:, -1] - state.u_hist[:, -2]
        Xp = predict_mid_interval(
            m,
            np.column_stack((ydot, p1, p2)),
            F_hat,
            state.u_hist[:, first:],
            u_guess,
            g.Ts,
            g.spool,
            state.spool,
        )
        yd_p, p1_p, p2_p = Xp[:, 0], Xp[:, 1], Xp[:, 2]
        r = remainder(m, yd_p, p1_p, p2_p, F_hat, dF_hat)
        _, g_pos, g_neg = lie_derivatives(m, yd_p, p1_p, p2_p)
        u_unsat, branch, gain = invert_gain(w_cmd - r, g_pos, g_neg)
        u = np.clip(u_unsat, -lim, lim)
        w = r + gain * u  # the held input the saturated command applies (same sign branch)
    else:
        u_unsat, branch, offset, gain = solve_input(m, v, ydot, p1, p2, F_hat, dF_hat)
        u = np.clip(u_unsat, -lim, lim)
        w = offset + gain * u + ordered_dot(zeta, g.F)
    saturated = u != u_unsat
    if g.K_d.shape[0]:
        w_buf = np.concatenate([state.w_buf[:, 1:], w[:, None]], axis=1)
    else:
        w_buf = state.w_buf
    u_hist = np.concatenate([state.u_hist[:, 1:], u[:, None]], axis=1)
    if g.spool is not None:
        u_acting = state.u_hist[:, first] if g.delay_samples else u
        spool = g.spool.advance(state.spool, u_acting)
    else:
        spool = state.spool
    z_c = servo_update(params, state.z_c, e, saturated, u_unsat)
    internals = Internals(
        t_s=t_s,
        e=e,
        z=z,
        z_c=state.z_c,
        v=v,
        u_unsat=u_unsat,
        branch=branch,
        saturated=saturated,
    )
    return (
        ControllerState(z_c=z_c, w_buf=w_buf, u_hist=u_hist, spool=spool, k=state.k + 1),
        u,
        internals,
    )


def sampled_design(
    model: LinearizationModel,
    rate_hz: float,
    delay_samples: int = 1,
    method: DesignMethod = "discrete",
    Q: ArrayLike = PAPER_Q,
    R: ArrayLike = PAPER_R,
    omega_rad_s: float | Sequence[float] = PAPER_OMEGA_RAD_S,
    spool: tuple[float, float] | None = None,
) -> DiscreteServoDesign:
    """The sampled servo design of a leg for ``rate_hz`` and ``delay_samples``.

    ``"discrete"``: `discrete.discrete_servo_lqr` on the triple integrator with the hydraulic
    stiffness of ``model`` retained (`linearization.retained_feedback`) and, when ``spool`` =
    ``(omega_rad_s, zeta)`` is given, the spool as a second-order actuator; ``"naive"``: the
    continuous paper design (`design.servo_lqr`) sampled as is (no spool model), its poles
    evaluated on the same sampled model without the spool.

    Raises
    ------
    DesignError
        Bad rate, delay or method, or a design precondition fails.
    """
    if isinstance(rate_hz, bool) or not (
        isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0
    ):
        raise DesignError(f"rate_hz: must be > 0 Hz, got {rate_hz!r}")
    if method not in METHODS:
        raise DesignError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    freqs = [float(omega_rad_s)] if isinstance(omega_rad_s, int | float) else list(omega_rad_s)
    Ts = 1.0 / rate_hz
    plant = triple_integrator()
    F = retained_feedback(model)
    if method == "discrete":
        return discrete_servo_lqr(*plant, freqs, Q, R, Ts, delay_samples, F, spool)
    return naive_discrete(servo_lqr(*plant, freqs, Q, R), *plant, Ts, delay_samples, F)


def controller_params(
    rig: RigParams,
    rate_hz: float,
    delay_samples: int = 1,
    method: DesignMethod = "discrete",
    Q: ArrayLike = PAPER_Q,
    R: ArrayLike = PAPER_R,
    omega_rad_s: float | Sequence[float] = PAPER_OMEGA_RAD_S,
    anti_windup: bool = True,
    load_compensation: bool = True,
    valve_dp_reg_pa: float = 0.0,
    spool_model: SpoolModel | None = None,
) -> ControllerParams:
    """Design the law for ``rig`` at ``rate_hz`` with ``delay_samples`` of transport delay.

    Parameters
    ----------
    rig : RigParams
    rate_hz : float
        Controller rate, Hz (> 0); ``Ts = 1/rate_hz``.
    delay_samples : int
        Transport delay in samples the ``"discrete"`` design and its prediction account for
        (the ``"naive"`` law ignores it).
    method : {"discrete", "naive"}
        See `sampled_design`. ``"discrete"`` also evaluates the linearisation at the
        predicted state (``ControllerParams.predict``).
    Q, R : array_like
        Continuous LQR weights (default: the paper's, NOTES.md).
    omega_rad_s : float or sequence of float
        Frequencies of the reference and the load (internal model).
    anti_windup, load_compensation : bool
        See `ControllerParams`.
    valve_dp_reg_pa : float
        Laminar-region pressure of the controller's orifice law (Pa); 0 is the paper's exact
        square root (`linearization.LinearizationModel.dp_reg`).
    spool_model : {"ideal", "second_order"}, optional
        The spool the ``"discrete"`` design models (default: the rig's ``valve.spool_model``,
        with ``valve.spool_bandwidth`` and ``valve.spool_damping``); ``"ideal"`` is the paper's
        ``u = x_v``.

    Raises
    ------
    DesignError
        Bad rate, delay or method, or a design precondition fails.
    """
    model = LinearizationModel.from_rig(rig, valve_dp_reg_pa)
    va = rig.valve
    kind = va.spool_model if spool_model is None else spool_model
    if kind not in ("ideal", "second_order"):
        raise DesignError(f"spool_model: expected 'ideal' or 'second_order', got {kind!r}")
    spool = (2.0 * math.pi * va.spool_bandwidth, va.spool_damping)
    design = sampled_design(
        model,
        rate_hz,
        delay_samples,
        method,
        Q,
        R,
        omega_rad_s,
        spool if kind == "second_order" and method == "discrete" else None,
    )
    return ControllerParams(
        model=model,
        gains=Gains.from_design(design, va.spool_limit),
        u_limit_m=rig.valve.spool_limit,
        anti_windup=anti_windup,
        load_compensation=load_compensation,
        predict=method == "discrete",
    )
