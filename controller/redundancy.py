"""The per-leg law on the coupled platform: leg-space inertia and the internal-force loop.

On the coupled plant (`plant_emulator.platform`) the four legs drive one rigid body with three
degrees of freedom, so the single-leg model ``M_a y'' = F - F_L`` of Section 4 is wrong twice:

- the legs' accelerations are coupled, ``y'' = y_ref'' + M_inv (F - F_ref)`` near the reference
  motion, with ``M_inv = J_w I_w^-1 J_w^T`` (4 x 4, rank 3; ``F_ref`` the inverse dynamics of
  `hil.taskspace`), whose modal masses are ~180 kg per leg in roll / pitch and ~1e5 kg in yaw,
  not ``M_a``;
- along the internal direction ``n`` (``J_w^T n = 0``, `hil.kinematics.internal_direction`) the
  legs cannot move: only their internal force ``n^T F`` changes there.

The law keeps four per-leg servo loops with the paper's gains (Steps 8-9, the ``"naive"``
sampled design), in error coordinates with the reference's feedforward::

    eps = (y - y_ref, ydot - y_ref', a_hat - y_ref''),   a_hat = y_ref'' + M_inv (F - F_ref)
    v   = y_ref''' - K_b eps - K_c z_c                   (leg jerks, m/s^3)

and turns the jerks into leg force rates through the leg-space inertia
``M_leg = J_w^+T I_w J_w^+`` (the pseudo-inverse of ``M_inv``; ``M_inv M_leg`` is the projector
onto the range of ``J_w``), replacing the component along ``n`` by a first-order loop that
drives the internal force to the scenario's preload::

    F' = P (F_ref' + M_leg (v - y_ref''')) + n k_n (F_pre - n^T F),   P = I - n n^T.

Each leg then realises its force rate with the feedback linearisation of eq. (12)
(`linearization.solve_input`), which is mass-free: the leg's hydraulic force rate
``A6 p1' - A7 p2'`` is ``M_a`` times its jerk there, whatever ``M_a`` is, so the rig's ``M_a``
only scales and cancels. The friction term uses ``a_hat`` for the leg's acceleration.

The hydraulic stiffness term of eq. (12) (``A6 ydot`` in ``xi_5``, ``A7 ydot`` in ``xi_6``) is
evaluated at the commanded velocity ``ydot_c = y_ref' + lead y_ref'' + k_p (y_ref - y)``
instead of the measured one. On the platform the legs see ~700 kg (roll, pitch) through a
hydraulic spring of ``k_h`` = 2.8e6 N/m: cancelling it at the measured velocity, which the
command meets ``lead`` ~ 5 ms later (transport delay, hold, spool lag), leaves an error
``~ k_h lead y''`` that dwarfs the servo's own terms (the loop then oscillates slowly and
diverges; measured). At ``ydot_c`` the spring is not cancelled but used: the valve flow makes
the leg's velocity follow ``ydot_c`` through the spring, i.e. a velocity source with a
position correction ``k_p`` (first-order convergence of the stroke error), and the servo
``v`` and its internal model act on top of it.

Along ``n`` the internal force decays at ``k_n``. ``docs/model.md`` ("## Task-space scenarios
and the inverse-dynamics load model") has the derivation and the measured figures.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import NDArray

from controller.law import ControllerParams, ControllerState, Internals, servo_update
from controller.law_kernel import KernelOut, Rows, Values
from controller.linearization import coordinates, solve_input
from hil.errors import DesignError
from hil.kinematics import BOUND_TRUSTED, condition_numbers, leg_statics

FloatArray = NDArray[np.float64]

SINGULAR_COND: Final = 1e9
"""`leg_space_inertia` calls ``J_w`` singular from this condition number on."""

INTERNAL_FORCE_RATE: Final = 10.0
"""Default ``k_n``: rate of the internal-force loop, 1/s (its time constant 0.1 s)."""

POSITION_GAIN: Final = 2.0
"""Default ``k_p``: the stroke error's share of the velocity the stiffness is cancelled at,
1/s (below the yaw mode of the hydraulic spring, ~2.6 rad/s for the default platform)."""


@dataclass(frozen=True)
class LegMotion:
    """The reference motion in leg space at one scenario time (arrays shape (4,)).

    Attributes
    ----------
    y, yd, ydd, yddd : ndarray
        Leg strokes of the inverse kinematics and their first three time derivatives,
        m, m/s, m/s^2, m/s^3.
    F, dF : ndarray
        Leg forces of the inverse dynamics (pushing, N) and their rate, N/s.
    M_inv : ndarray, shape (4, 4)
        ``J_w I_w^-1 J_w^T`` at the reference pose, 1/kg.
    M_leg : ndarray, shape (4, 4)
        ``J_w^+T I_w J_w^+``, kg.
    n : ndarray
        Unit internal direction (null vector of ``J_w^T``).

    A table of motions (`hil.taskspace.LegTargets.motions`) holds the same fields with a
    leading time axis; `at` takes one row of it.
    """

    y: FloatArray
    yd: FloatArray
    ydd: FloatArray
    yddd: FloatArray
    F: FloatArray
    dF: FloatArray
    M_inv: FloatArray
    M_leg: FloatArray
    n: FloatArray

    def at(self, i: int) -> LegMotion:
        """Row ``i`` of a table of motions (views into its arrays)."""
        return LegMotion(
            y=self.y[i],
            yd=self.yd[i],
            ydd=self.ydd[i],
            yddd=self.yddd[i],
            F=self.F[i],
            dF=self.dF[i],
            M_inv=self.M_inv[i],
            M_leg=self.M_leg[i],
            n=self.n[i],
        )


def leg_space_inertia(
    J_w: FloatArray, I_w: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``M_inv = J_w I_w^-1 J_w^T``, ``M_leg = J_w^+T I_w J_w^+`` and the unit null vector ``n``.

    Parameters
    ----------
    J_w : ndarray, shape (..., 4, 3)
        ``dL/dt = J_w omega`` (`hil.kinematics.jacobian_omega`), m; a stack of poses is
        computed at once.
    I_w : ndarray, shape (..., 3, 3)
        Platform inertia about B_5 in {A}, kg m^2, at the same poses.

    Returns
    -------
    M_inv : ndarray, shape (..., 4, 4)
        1/kg.
    M_leg : ndarray, shape (..., 4, 4)
        kg; ``M_inv @ M_leg`` is the projector onto the range of ``J_w``.
    n : ndarray, shape (..., 4)
        Unit vector with ``J_w^T n = 0`` and ``sum(n) >= 0``.

    Raises
    ------
    DesignError
        Wrong shapes or a rank-deficient ``J_w``.
    """
    if J_w.shape[-2:] != (4, 3) or I_w.shape[-2:] != (3, 3) or J_w.shape[:-2] != I_w.shape[:-2]:
        raise DesignError(
            f"leg_space_inertia: expected J_w (..., 4, 3), I_w (..., 3, 3) over the same poses, "
            f"got {J_w.shape}, {I_w.shape}"
        )
    J_pinv, n, bound = leg_statics(J_w)
    if not np.all(bound < min(SINGULAR_COND, BOUND_TRUSTED)):
        cond = condition_numbers(J_w)
        singular = ~(cond < SINGULAR_COND)
        if np.any(singular):
            first = cond[tuple(np.argwhere(singular)[0])] if singular.ndim else cond
            raise DesignError(f"leg_space_inertia: J_w is singular (condition number {first:.3g})")
    J_T = np.swapaxes(J_w, -1, -2)
    M_inv = J_w @ np.linalg.solve(I_w, J_T)
    M_leg = np.swapaxes(J_pinv, -1, -2) @ I_w @ J_pinv
    return M_inv, M_leg, n


def step(
    params: ControllerParams,
    state: ControllerState,
    y: FloatArray,
    ydot: FloatArray,
    p1: FloatArray,
    p2: FloatArray,
    ref: LegMotion,
    t_s: float,
    preload_n: float = 0.0,
    internal_rate: float = INTERNAL_FORCE_RATE,
    lead_s: float = 0.0,
    position_gain: float = POSITION_GAIN,
) -> tuple[ControllerState, FloatArray, Internals]:
    """One tick of the coupled law for the four legs (see the module docstring).

    Parameters
    ----------
    params : ControllerParams
        A ``"naive"`` design (`law.controller_params`): ``K_b``, ``K_c``, ``A_d``, ``B_d``, the
        leg model and the spool limit; its delay states, if any, are not used.
    state : ControllerState
    y, ydot, p1, p2 : ndarray, shape (4,)
        Measured strokes (m), velocities (m/s) and chamber pressures (Pa).
    ref : LegMotion
        The reference at ``t_s``.
    t_s : float
        Scenario time, s (only recorded in the internals).
    preload_n : float
        Internal-force setpoint, N.
    internal_rate : float
        ``k_n``, 1/s.
    lead_s : float
        How long after the measurement the command acts, s (`hil.taskspace.command_lead_s`).
    position_gain : float
        ``k_p``, 1/s.

    Returns
    -------
    new_state : ControllerState
    u : ndarray, shape (4,)
        Saturated spool command, m.
    internals : Internals
        ``z`` holds ``(y, ydot, a_hat)``; ``v`` the leg jerks.
    """
    m, g = params.model, params.gains
    F = m.A6 * p1 - m.A7 * p2 - m.k_f * ydot
    a_hat = ref.ydd + ref.M_inv @ (F - ref.F)
    eps = np.column_stack((y - ref.y, ydot - ref.yd, a_hat - ref.ydd))
    e = ref.y - y
    v = ref.yddd - (eps @ g.K_b + state.z_c @ g.K_c)
    n = ref.n
    dF = ref.dF + ref.M_leg @ (v - ref.yddd)
    dF += n * (internal_rate * (preload_n - n @ F) - n @ dF)
    # the hydraulic stiffness is cancelled at the commanded velocity, not the measured one
    # (module docstring); solve_input realises A6 p1' - A7 p2' = M_a jerk + k_f z3 there
    # (eq. 12 with no load, friction at the model's acceleration z3): ask for dF + k_f a_hat
    ydot_p = ref.yd + lead_s * ref.ydd + position_gain * e
    z3_p = (m.A6 * p1 - m.A7 * p2 - m.k_f * ydot_p) / m.M_a
    jerk = (dF + m.k_f * (a_hat - z3_p)) / m.M_a
    zero = np.zeros_like(y)
    u_unsat, branch, _, _ = solve_input(m, jerk, ydot_p, p1, p2, zero, zero)
    lim = params.u_limit_m
    u = np.clip(u_unsat, -lim, lim)
    saturated = u != u_unsat
    z_c = servo_update(params, state.z_c, e, saturated, u_unsat)
    z = coordinates(m, y, ydot, p1, p2)
    z[:, 2] = a_hat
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
    u_hist = np.concatenate([state.u_hist[:, 1:], u[:, None]], axis=1)
    new = ControllerState(
        z_c=z_c, w_buf=state.w_buf, u_hist=u_hist, spool=state.spool, k=state.k + 1
    )
    return new, u, internals


def reference_rows(ref: LegMotion) -> list[Rows]:
    """A table of motions (leading time axis, `hil.taskspace.LegTargets.motions`) as the
    kernel's reference rows: per time, a row per leg of `law_kernel.COUPLED_REF_COLUMNS`."""
    cols = [ref.y, ref.yd, ref.ydd, ref.yddd, ref.F, ref.dF]
    table = np.concatenate([np.stack(cols, axis=-1), ref.M_inv, ref.M_leg, ref.n[..., None]], -1)
    out: list[Rows] = table.tolist()
    return out


def step_rows(
    params: ControllerParams,
    state: Rows,
    y: Values,
    ydot: Values,
    p1: Values,
    p2: Values,
    ref: Rows,
    preload_n: float = 0.0,
    internal_rate: float = INTERNAL_FORCE_RATE,
    lead_s: float = 0.0,
    position_gain: float = POSITION_GAIN,
) -> KernelOut:
    """`step` on Python floats: the law's state as rows (`law.initial_rows`), the reference
    as `reference_rows`, through the compiled `law_kernel.LawKernel.coupled`.

    Returns ``(new_state, out)`` as `law.step_rows` does (``out``'s ``z3`` column is
    ``a_hat``). Agrees with `step` to rounding (its matrix products may sum in another order).

    Raises
    ------
    DesignError
        The inputs do not fit together (one value per leg, reference rows of
        ``6 + 2 N + 1``), or are not lists of numbers (compiled kernel).
    """
    try:
        return params.kernel.coupled(
            state, y, ydot, p1, p2, ref, preload_n, internal_rate, lead_s, position_gain
        )
    except (ValueError, TypeError) as err:  # the kernel imports no project module
        raise DesignError(f"redundancy.step_rows: {err}") from err
