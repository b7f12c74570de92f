"""`controller.law.step` per leg in Python floats, for the controller's 2 ms cycle.

`law.reference_step` is the readable statement of the law: array functions over the legs
(`linearization.coordinates`, `lie_derivatives`, `remainder`, `solve_input`,
`prediction.predict_mid_interval`, `law.servo_update`; eqs. (7)-(12), Steps 8-9). At four legs
its one to two hundred numpy calls cost 150-250 us of per-call overhead and almost no
arithmetic, so
`compile_law` turns a `ControllerParams` into a closure that does the same arithmetic on Python
floats, one leg at a time, with the model coefficients and gains bound as locals at design
time.

Both run the same floating-point operations in the same order: elementwise ``+ - * /``,
``sqrt``, comparisons, and every sum of products left to right (the array side has no matrix
products, whose BLAS kernels fuse multiply-adds depending on the machine). ``step`` and
``reference_step`` therefore agree bit for bit (tests/controller/test_law_kernel.py), and the
law's output does not depend on the CPU numpy's BLAS was dispatched for.

The kernel takes and returns nested lists: the state as one row per leg,
``[*z_c, *w_buf, *u_hist, *spool]`` (`state_widths`), in the layout it returns, so a caller
that keeps the state as lists (the controller node, through `law.step_rows`) passes it from
tick to tick without conversions; `law.step` converts its arrays at the boundary.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from math import sqrt
from typing import TYPE_CHECKING, Final, TypeAlias

import numpy as np
from numpy.typing import NDArray

from controller.linearization import G_MIN

if TYPE_CHECKING:
    from controller.law import ControllerParams

FloatArray = NDArray[np.float64]

Rows: TypeAlias = list[list[float]]
Values: TypeAlias = Sequence[float]
"""One float per leg."""
KernelOut: TypeAlias = tuple[Rows, Rows]
"""``(state, out)``, a row per leg: ``state = [*z_c, *w_buf, *u_hist, *spool]`` of the new
state (the layout of the kernel's ``state`` argument) and ``out = [u, u_unsat, branch, e, v,
y, ydot, z3]`` (`OUT_COLUMNS`): the saturated command and the internals of `law.Internals`."""

OUT_COLUMNS: Final = ("u", "u_unsat", "branch", "e", "v", "y", "ydot", "z3")
"""The columns of the kernel's ``out`` rows."""

NO_SPOOL: Final[tuple[float, ...]] = ()

LawKernel: TypeAlias = Callable[
    [Rows, Values, Values, Values, Values, Values, Values, Values],
    KernelOut,
]
"""``kernel(state, y, ydot, p1, p2, y_ref, F_L_hat, dF_L_hat)``, ``state`` a row
``[*z_c, *w_buf, *u_hist, *spool]`` per leg (`state_widths`)."""


def state_widths(params: ControllerParams) -> tuple[int, int, int, int]:
    """Widths of ``z_c``, ``w_buf``, ``u_hist`` and ``spool`` in a state row of the kernel.

    ``(l, d_K, max(d, 2), 2 or 0)``: the internal model's order, the delay states of the
    gains, the command history and the spool estimate (`law.initial_state`'s shapes).
    """
    g = params.gains
    n_s = 0 if g.spool is None else 2
    return int(g.A_d.shape[0]), int(g.K_d.shape[0]), max(int(g.delay_samples), 2), n_s


def dot_with(w: Iterable[float]) -> Callable[[Sequence[float]], float]:
    """``x -> sum_j x[j] w[j]``, summed left to right (0.0 for no terms): `law.ordered_dot`
    for one row, written out for the short rows of the law (the loop costs more than the
    arithmetic)."""
    c = tuple(float(k) for k in w)
    if not c:
        return lambda x: 0.0
    if len(c) == 1:
        (c0,) = c
        return lambda x: x[0] * c0
    if len(c) == 2:
        c0, c1 = c
        return lambda x: x[0] * c0 + x[1] * c1
    if len(c) == 3:
        c0, c1, c2 = c
        return lambda x: x[0] * c0 + x[1] * c1 + x[2] * c2

    def dot(x: Sequence[float]) -> float:
        acc = x[0] * c[0]
        for j in range(1, len(c)):
            acc = acc + x[j] * c[j]
        return acc

    return dot


def servo_with(
    A_d: FloatArray, B_d: FloatArray, K_c: FloatArray, anti_windup: bool
) -> Callable[[list[float], float, bool, float], list[float]]:
    """``(z_c, e, saturated, u_unsat) -> z_c+``: `law.servo_update` for one leg.

    ``z_c+ = A_d z_c + B_d e`` (Step 9), the error not integrated on a saturated leg when
    ``-K_c B_d e`` has the sign of ``u_unsat`` (conditional integration). Written out for the
    paper's internal model (``l = 2``), a loop otherwise.
    """
    A = tuple(tuple(float(a) for a in row) for row in A_d)
    B = tuple(float(b) for b in B_d)
    dot_Kc = dot_with(K_c)
    if len(B) == 2:
        (a00, a01), (a10, a11) = A
        b0, b1 = B

        def servo2(zc: list[float], e: float, saturated: bool, u_unsat: float) -> list[float]:
            i0, i1 = e * b0, e * b1
            if anti_windup and saturated:
                push = -dot_Kc((i0, i1))
                if (push > 0.0) - (push < 0.0) == (u_unsat > 0.0) - (u_unsat < 0.0):
                    i0 = i1 = 0.0
            z0, z1 = zc
            return [z0 * a00 + z1 * a01 + i0, z0 * a10 + z1 * a11 + i1]

        return servo2
    dot_A = [dot_with(row) for row in A]

    def servo(zc: list[float], e: float, saturated: bool, u_unsat: float) -> list[float]:
        inject = [e * b for b in B]
        if anti_windup and saturated:
            push = -dot_Kc(inject)
            if (push > 0.0) - (push < 0.0) == (u_unsat > 0.0) - (u_unsat < 0.0):
                inject = [0.0] * len(B)
        return [f(zc) + i for f, i in zip(dot_A, inject, strict=True)]

    return servo


def compile_law(params: ControllerParams) -> LawKernel:
    """The per-leg kernel of `law.step` for ``params`` (see the module docstring).

    Parameters
    ----------
    params : ControllerParams

    Returns
    -------
    LawKernel
        A pure function of its arguments: it reads no clock and mutates nothing.
    """
    m, g = params.model, params.gains
    A6, A7, M, kf = float(m.A6), float(m.A7), float(m.M_a), float(m.k_f)
    Ci, Ce, l1, l3 = float(m.Ci), float(m.Ce), float(m.lambda1), float(m.lambda3)
    k5, k6, ps, p0 = float(m.k5), float(m.k6), float(m.p_s), float(m.p_0)
    dp_reg = float(m.dp_reg)
    reg2 = dp_reg * dp_reg
    lim_m = float(m.spool_limit)
    # the coefficient expressions of lie_derivatives and remainder, evaluated the same way
    a1 = A6 * k5 / (M * l1)
    a2 = A7 * k6 / (M * l3)
    c1 = A6 / (M * l1)
    c3 = A7 / (M * l3)
    neg_damping = -(kf / M)
    Kb0, Kb1, Kb2 = (float(k) for k in g.K_b)
    F0, F1, F2 = (float(k) for k in g.F)
    dot_Kc, dot_Kd = dot_with(g.K_c), dot_with(g.K_d)
    servo = servo_with(g.A_d, g.B_d, g.K_c, params.anti_windup)
    ell, n_d, n_h, _ = state_widths(params)
    d = int(g.delay_samples)
    first = n_h - d  # u_hist[first:] are in flight
    # where z_c, w_buf, u_hist and spool start in a state row
    at_w, at_h = ell, ell + n_d
    at_s = at_h + n_h
    Ts = float(g.Ts)
    half_Ts = 0.5 * Ts
    lim = float(params.u_limit_m)
    predict, load_comp = params.predict, params.load_compensation
    sp = g.spool
    has_spool = sp is not None
    if sp is not None:
        Ka0, Ka1 = float(g.K_a[0]), float(g.K_a[1])
        P00, P01, P10, P11 = (float(sp.Phi[i, j]) for i in (0, 1) for j in (0, 1))
        G0, G1 = float(sp.Gam[0]), float(sp.Gam[1])
        mk0, mk1, mk2 = (float(k) for k in sp.mean)
        lk0, lk1, lk2 = (float(k) for k in sp.mean_lead)
        lead_s, s_lim = float(sp.lead_s), float(sp.limit)
    else:
        Ka0 = Ka1 = P00 = P01 = P10 = P11 = G0 = G1 = mk0 = mk1 = mk2 = 0.0
        lk0 = lk1 = lk2 = lead_s = s_lim = 0.0

    def root(dp: float) -> float:
        """`linearization.orifice_root`."""
        if not dp > 0.0:
            return 0.0
        if reg2:
            return dp / sqrt(sqrt(dp * dp + reg2))
        return sqrt(dp)

    def rates(yd: float, p1: float, p2: float, xv: float, FL: float) -> tuple[float, float, float]:
        """`linearization.rates` at one leg (eq. 6, Sec. 4): ``ydot'``, ``p1'``, ``p2'``."""
        if xv >= 0.0:
            q5 = k5 * xv * root(ps - p1)
            q6 = k6 * xv * root(p2 - p0)
        else:
            q5 = k5 * xv * root(p1 - p0)
            q6 = k6 * xv * root(ps - p2)
        li = Ci * (p1 - p2)
        return (
            (A6 * p1 - A7 * p2 - kf * yd - FL) / M,
            (q5 - A6 * yd - li - Ce * (p1 - p0)) / l1,
            (A7 * yd + li - Ce * (p2 - p0) - q6) / l3,
        )

    def heun(
        yd: float, p1: float, p2: float, xv: float, FL: float, h: float
    ) -> tuple[float, float, float]:
        """`prediction.heun` at one leg: two evaluations of `rates`."""
        d0, d1, d2 = rates(yd, p1, p2, xv, FL)
        y1, q1, q2 = yd + h * d0, p1 + h * d1, p2 + h * d2
        e0, e1, e2 = rates(y1, q1, q2, xv, FL)
        hh = 0.5 * h
        return (d0 + e0) * hh + yd, (d1 + e1) * hh + p1, (d2 + e2) * hh + p2

    def clip(x: float, c: float) -> float:
        return -c if x < -c else (c if x > c else x)

    def kernel(
        state: Rows,
        y: Values,
        ydot: Values,
        p1: Values,
        p2: Values,
        y_ref: Values,
        F_L_hat: Values,
        dF_L_hat: Values,
    ) -> KernelOut:
        state_rows: Rows = []
        out_rows: Rows = []
        for yi, yd, pa, pb, yr, F, dF, s_row in zip(
            y, ydot, p1, p2, y_ref, F_L_hat, dF_L_hat, state, strict=True
        ):
            zc, wb, uh, s0 = s_row[:at_w], s_row[at_w:at_h], s_row[at_h:at_s], s_row[at_s:]
            if not load_comp:
                F = dF = 0.0
            z3 = (A6 * pa - A7 * pb - kf * yd) / M
            zeta3 = z3 - F / M
            e = yr - yi
            v = -(yi * Kb0 + yd * Kb1 + zeta3 * Kb2 + dot_Kc(zc) + dot_Kd(wb))
            s_next: Sequence[float] = NO_SPOOL
            if predict:
                dF_M = dF / M
                if has_spool:
                    sx, sv = s0
                    if sx >= 0.0:
                        gs = a1 * root(ps - pa) + a2 * root(pb - p0)
                    else:
                        gs = a1 * root(pa - p0) + a2 * root(ps - pb)
                    li = Ci * (pa - pb)
                    r_m = -(c1 * (li + Ce * (pa - p0)) + c3 * (li - Ce * (pb - p0))) - dF_M
                    v = v - ((gs * sx + r_m) * Ka0 + gs * sv * Ka1)
                w_cmd = v + (yi * F0 + yd * F1 + zeta3 * F2)
                u_guess = 2.0 * uh[-1] - uh[-2]
                X0, X1, X2 = yd, pa, pb
                if has_spool:
                    for j in range(first, n_h):
                        uc = clip(uh[j], s_lim)
                        xv = clip(sx * mk0 + sv * mk1 + uc * mk2, s_lim)
                        X0, X1, X2 = heun(X0, X1, X2, xv, F, Ts)
                        sx, sv = (
                            clip(sx * P00 + sv * P10 + uc * G0, s_lim),
                            sx * P01 + sv * P11 + uc * G1,
                        )
                        if j == first:
                            s_next = [sx, sv]
                    uc = clip(u_guess, s_lim)
                    xv = clip(sx * lk0 + sv * lk1 + uc * lk2, s_lim)
                    X0, X1, X2 = heun(X0, X1, X2, xv, F, lead_s)
                else:
                    for j in range(first, n_h):
                        X0, X1, X2 = heun(X0, X1, X2, clip(uh[j], lim_m), F, Ts)
                    X0, X1, X2 = heun(X0, X1, X2, clip(u_guess, lim_m), F, half_Ts)
                li = Ci * (X1 - X2)
                r = -(c1 * (li + Ce * (X1 - p0)) + c3 * (li - Ce * (X2 - p0))) - dF_M
                rr = w_cmd - r
                if rr >= 0.0:
                    gain = a1 * root(ps - X1) + a2 * root(X2 - p0)
                else:
                    gain = a1 * root(X1 - p0) + a2 * root(ps - X2)
                if gain < G_MIN:
                    gain = G_MIN
                u_unsat = rr / gain
                u = clip(u_unsat, lim)
                w = r + gain * u
            else:
                li = Ci * (pa - pb)
                xi5 = c1 * (A6 * yd + li + Ce * (pa - p0))
                xi6 = c3 * (A7 * yd + li - Ce * (pb - p0))
                offset = neg_damping * z3 - xi5 - xi6 + (kf * F / (M * M) - dF / M)
                rr = v - offset
                if rr >= 0.0:
                    gain = a1 * root(ps - pa) + a2 * root(pb - p0)
                else:
                    gain = a1 * root(pa - p0) + a2 * root(ps - pb)
                if gain < G_MIN:
                    gain = G_MIN
                u_unsat = rr / gain
                u = clip(u_unsat, lim)
                w = offset + gain * u + (yi * F0 + yd * F1 + zeta3 * F2)
            if has_spool and not (predict and d):  # the spool after the command acting now
                sx, sv = s0
                uc = clip(uh[first] if d else u, s_lim)
                s_next = [clip(sx * P00 + sv * P10 + uc * G0, s_lim), sx * P01 + sv * P11 + uc * G1]
            row = servo(zc, e, u != u_unsat, u_unsat)
            if n_d:  # the delay line keeps the held input the sent command applies
                row += wb[1:]
                row.append(w)
            row += uh[1:]
            row.append(u)
            row += s_next
            state_rows.append(row)
            out_rows.append(
                [u, u_unsat, 1.0 if rr > 0.0 else (-1.0 if rr < 0.0 else 0.0), e, v, yi, yd, z3]
            )
        return state_rows, out_rows

    return kernel
