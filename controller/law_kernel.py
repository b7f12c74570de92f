"""`controller.law.step` per leg in Python floats, for the controller's 2 ms cycle.

`law.reference_step` is the readable statement of the law: array functions over the legs
(`linearization.coordinates`, `lie_derivatives`, `remainder`, `solve_input`,
`prediction.predict_mid_interval`, `law.servo_update`; eqs. (7)-(12), Steps 8-9). At four legs
its one to two hundred numpy calls cost 150-250 us of per-call overhead and almost no
arithmetic, so `LawKernel` does the same arithmetic on Python floats, one leg at a time, with
the model coefficients and gains as plain-float attributes fixed at design time.

Both run the same floating-point operations in the same order: elementwise ``+ - * /``,
``sqrt``, comparisons, and every sum of products left to right (the array side has no matrix
products, whose BLAS kernels fuse multiply-adds depending on the machine). ``step`` and
``reference_step`` therefore agree bit for bit (tests/controller/test_law_kernel.py), and the
law's output does not depend on the CPU numpy's BLAS was dispatched for.

The module imports the standard library only and is written for mypyc (issue #7): native
classes with typed ``float``/``int``/``bool``/``list[float]`` attributes, methods calling
methods, no closures; compiled, a call runs as C double arithmetic in the operations' written
order (no reassociation, ``math.sqrt`` as is). Built from plain numbers by
`controller.law_coefficients` (which reads the `law.ControllerParams`); uncompiled it is the
same code in Python.

The kernel takes and returns nested lists: the state as one row per leg,
``[*z_c, *w_buf, *u_hist, *spool]`` (`LawKernel.widths`), in the layout it returns, so a caller
that keeps the state as lists (the controller node, through `law.step_rows`) passes it from
tick to tick without conversions; `law.step` converts its arrays at the boundary.
"""

from __future__ import annotations

from math import sqrt
from typing import Final, TypeAlias

Rows: TypeAlias = list[list[float]]
Values: TypeAlias = list[float]
"""One float per leg."""
KernelOut: TypeAlias = tuple[Rows, Rows]
"""``(state, out)``, a row per leg: ``state = [*z_c, *w_buf, *u_hist, *spool]`` of the new
state (the layout of the kernel's ``state`` argument) and ``out = [u, u_unsat, branch, e, v,
y, ydot, z3]`` (`OUT_COLUMNS`): the saturated command and the internals of `law.Internals`."""

OUT_COLUMNS: Final = ("u", "u_unsat", "branch", "e", "v", "y", "ydot", "z3")
"""The columns of the kernel's ``out`` rows."""

COUPLED_REF_COLUMNS: Final = ("y", "yd", "ydd", "yddd", "F", "dF", "M_inv", "M_leg", "n")
"""A leg's row of `LawKernel.coupled`'s reference, in this order: ``y_ref`` and its three
derivatives (m, m/s, m/s^2, m/s^3), the inverse-dynamics force and its rate (N, N/s), the
leg's rows of ``M_inv`` (1/kg) and ``M_leg`` (kg), one value per leg each, and its component
of ``n``: ``6 + 2 N + 1`` floats."""


def _clip(x: float, c: float) -> float:
    """``x`` clipped to ``[-c, c]`` (NaN passes, as ``np.clip``)."""
    return -c if x < -c else (c if x > c else x)


def _sign(x: float) -> int:
    """``np.sign`` as an int: -1, 0 or +1 (0 for NaN)."""
    return (1 if x > 0.0 else 0) - (1 if x < 0.0 else 0)


def _dot(x: list[float], at: int, w: list[float]) -> float:
    """``sum_j x[at + j] w[j]``, summed left to right (0.0 for no terms): `law.ordered_dot`
    for one row."""
    n = len(w)
    if n == 0:
        return 0.0
    if n == 1:
        return x[at] * w[0]
    if n == 2:
        return x[at] * w[0] + x[at + 1] * w[1]
    acc = x[at] * w[0]
    for j in range(1, n):
        acc = acc + x[at + j] * w[j]
    return acc


def _root(dp: float, reg2: float) -> float:
    """`linearization.orifice_root` of one drop ``dp`` (Pa), with ``reg2 = dp_reg^2`` (Pa^2):
    ``sqrt(dp)``, ``dp / (dp^2 + dp_reg^2)^(1/4)`` for ``dp_reg > 0``, 0 for ``dp <= 0``."""
    if not dp > 0.0:
        return 0.0
    if reg2 != 0.0:
        return dp / sqrt(sqrt(dp * dp + reg2))
    return sqrt(dp)


def _gain(
    opening: bool, p1: float, p2: float, a1: float, a2: float, ps: float, p0: float, reg2: float
) -> float:
    """``L_g L_f^2 h`` at one leg (`linearization` module docstring, eq. (6)'s ``g1``, ``g2``)
    for an opening ``>= 0`` (``opening``: supply to chamber 1, chamber 2 to tank) or ``< 0``
    (the edges swap), with ``a1 = A6 k5 / (M l1)``, ``a2 = A7 k6 / (M l3)``; not floored."""
    if opening:
        return a1 * _root(ps - p1, reg2) + a2 * _root(p2 - p0, reg2)
    return a1 * _root(p1 - p0, reg2) + a2 * _root(ps - p2, reg2)


def _check_len(name: str, values: list[float], n: int) -> None:
    if len(values) != n:
        raise ValueError(f"LawKernel: {name} needs {n} values, got {len(values)}")


class LegModel:
    """The controller's model of one leg (paper Sec. 4) on plain floats.

    The coefficients of `linearization.LinearizationModel` (same names, SI units), those
    derived from them as `linearization.lie_derivatives` and `remainder` evaluate them
    (``a1 = A6 k5 / (M_a lambda1)``, ``a2``, ``c1 = A6 / (M_a lambda1)``, ``c3``,
    ``neg_damping = -k_f / M_a``), and the model's functions at one leg that the law calls
    repeatedly: the orifice root, the rates of eq. (6) (Sec. 4) and the predictor's Heun step.

    Parameters
    ----------
    A6, A7 : float
        Areas, m^2.
    M_a, k_f : float
        Moving mass (kg), viscous friction (N s/m).
    Ci, Ce : float
        Internal and external leakage, m^3/(s Pa).
    lambda1, lambda3 : float
        Constant compliances, m^3/Pa.
    k5, k6 : float
        Orifice coefficients, m^2/s per (m sqrt(Pa)).
    p_s, p_0 : float
        Supply and tank pressure, Pa.
    dp_reg : float
        Laminar-region pressure of the orifice law, Pa (0: the exact square root).
    g_min : float
        Floor of the gain before dividing (`linearization.G_MIN`), m/s^3 per m.
    """

    def __init__(
        self,
        A6: float,
        A7: float,
        M_a: float,
        k_f: float,
        Ci: float,
        Ce: float,
        lambda1: float,
        lambda3: float,
        k5: float,
        k6: float,
        p_s: float,
        p_0: float,
        dp_reg: float,
        g_min: float,
    ) -> None:
        self.A6 = A6
        self.A7 = A7
        self.M_a = M_a
        self.k_f = k_f
        self.Ci = Ci
        self.Ce = Ce
        self.lambda1 = lambda1
        self.lambda3 = lambda3
        self.k5 = k5
        self.k6 = k6
        self.p_s = p_s
        self.p_0 = p_0
        self.reg2 = dp_reg * dp_reg
        self.g_min = g_min
        # the coefficient expressions of lie_derivatives and remainder, evaluated the same way
        self.a1 = A6 * k5 / (M_a * lambda1)
        self.a2 = A7 * k6 / (M_a * lambda3)
        self.c1 = A6 / (M_a * lambda1)
        self.c3 = A7 / (M_a * lambda3)
        self.neg_damping = -(k_f / M_a)
        # the coefficients of `rates` and of `LawKernel.leg`, each set in one tuple unpacked
        # once per call (uncompiled: one attribute load instead of one per coefficient)
        self.flow = (A6, A7, M_a, k_f, Ci, Ce, lambda1, lambda3, k5, k6, p_s, p_0, self.reg2)
        self.law = (
            A6,
            A7,
            M_a,
            k_f,
            Ci,
            Ce,
            self.c1,
            self.c3,
            self.a1,
            self.a2,
            p_s,
            p_0,
            self.reg2,
        )

    def root(self, dp: float) -> float:
        """`linearization.orifice_root` of one drop ``dp`` (Pa), sqrt(Pa)."""
        return _root(dp, self.reg2)

    def rates(
        self, yd: float, p1: float, p2: float, xv: float, FL: float
    ) -> tuple[float, float, float]:
        """`linearization.rates` at one leg (eq. 6, Sec. 4): ``ydot'``, ``p1'``, ``p2'``.

        ``xv`` is the valve opening (m), ``FL`` the load (N).
        """
        A6, A7, M, kf, Ci, Ce, l1, l3, k5, k6, ps, p0, reg2 = self.flow
        if xv >= 0.0:
            q5 = k5 * xv * _root(ps - p1, reg2)
            q6 = k6 * xv * _root(p2 - p0, reg2)
        else:
            q5 = k5 * xv * _root(p1 - p0, reg2)
            q6 = k6 * xv * _root(ps - p2, reg2)
        li = Ci * (p1 - p2)
        return (
            (A6 * p1 - A7 * p2 - kf * yd - FL) / M,
            (q5 - A6 * yd - li - Ce * (p1 - p0)) / l1,
            (A7 * yd + li - Ce * (p2 - p0) - q6) / l3,
        )

    def heun(
        self, yd: float, p1: float, p2: float, xv: float, FL: float, h: float
    ) -> tuple[float, float, float]:
        """`prediction.heun` at one leg: ``[ydot, p1, p2]`` after ``h`` s, two `rates`."""
        d0, d1, d2 = self.rates(yd, p1, p2, xv, FL)
        e0, e1, e2 = self.rates(yd + h * d0, p1 + h * d1, p2 + h * d2, xv, FL)
        hh = 0.5 * h
        return (d0 + e0) * hh + yd, (d1 + e1) * hh + p1, (d2 + e2) * hh + p2


class SpoolMaps:
    """The spool model of `prediction.SpoolEstimator` on plain floats.

    Parameters
    ----------
    Phi : list of list of float, 2 x 2
        The state map over ``Ts``, stored transposed as the estimator stores it
        (``s+ = s @ Phi + Gam u``).
    Gam : list of float, 2
    mean, mean_lead : list of float, 3
        Mean position over ``Ts`` and over ``lead_s``, on ``[xv, xv', u]``.
    lead_s : float
        The last prediction step, s.
    limit : float
        Spool position limit, m.
    """

    def __init__(
        self,
        Phi: list[list[float]],
        Gam: list[float],
        mean: list[float],
        mean_lead: list[float],
        lead_s: float,
        limit: float,
    ) -> None:
        if len(Phi) != 2:
            raise ValueError(f"SpoolMaps: Phi needs 2 rows, got {len(Phi)}")
        _check_len("Phi[0]", Phi[0], 2)
        _check_len("Phi[1]", Phi[1], 2)
        _check_len("Gam", Gam, 2)
        _check_len("mean", mean, 3)
        _check_len("mean_lead", mean_lead, 3)
        self.Phi = [list(r) for r in Phi]
        self.Gam = list(Gam)
        self.mean = list(mean)
        self.mean_lead = list(mean_lead)
        self.lead_s = lead_s
        self.limit = limit


class LawKernel:
    """One tick of the law for N legs on Python floats (`law.step_rows`, eqs. (7)-(12)).

    Parameters
    ----------
    model : LegModel
    K_b, F : list of float, 3
        Gains on ``zeta`` and the retained linear part, ``w = v + F zeta``.
    K_c : list of float, l
        Gains on the internal model state.
    K_d : list of float, d_K
        Gains on the held inputs in flight (empty without delay states).
    A_d : list of list of float, l x l
    B_d : list of float, l
        The internal model discretised exactly (Step 9).
    Ts : float
        Sampling period, s.
    delay_samples : int
        Transport delay in samples (>= 0).
    u_limit : float
        Spool command saturation, m.
    spool_limit : float
        The model's spool limit (m): the valve opening of a prediction without spool model.
    anti_windup, load_compensation, predict : bool
        As in `law.ControllerParams`.
    spool : SpoolMaps or None
        The spool model of the design (None: no spool states).
    K_a : list of float, 2 (or empty without ``spool``)
        Gains on the actuator states.

    Attributes
    ----------
    widths : tuple of 4 int
        Widths of ``z_c``, ``w_buf``, ``u_hist`` and ``spool`` in a state row:
        ``(l, d_K, max(d, 2), 2 or 0)`` (`law.initial_state`'s shapes).

    Raises
    ------
    ValueError
        Lengths that do not fit together, a negative delay.
    """

    def __init__(
        self,
        model: LegModel,
        K_b: list[float],
        K_c: list[float],
        K_d: list[float],
        F: list[float],
        A_d: list[list[float]],
        B_d: list[float],
        Ts: float,
        delay_samples: int,
        u_limit: float,
        spool_limit: float,
        anti_windup: bool,
        load_compensation: bool,
        predict: bool,
        spool: SpoolMaps | None,
        K_a: list[float],
    ) -> None:
        ell = len(B_d)
        _check_len("K_b", K_b, 3)
        _check_len("F", F, 3)
        _check_len("K_c", K_c, ell)
        if len(A_d) != ell:
            raise ValueError(f"LawKernel: A_d needs {ell} rows, got {len(A_d)}")
        for row in A_d:
            _check_len("a row of A_d", row, ell)
        if delay_samples < 0:
            raise ValueError(f"LawKernel: delay_samples must be >= 0, got {delay_samples}")
        self.model = model
        self.K_b = (K_b[0], K_b[1], K_b[2])
        self.F = (F[0], F[1], F[2])
        self.K_c = list(K_c)
        self.K_d = list(K_d)
        self.A_d = [list(r) for r in A_d]
        self.B_d = list(B_d)
        self.ell = ell
        if ell == 2:  # the paper's internal model, written out in `servo`
            (a00, a01), (a10, a11) = A_d[0], A_d[1]
            self.servo2 = (a00, a01, a10, a11, B_d[0], B_d[1], K_c[0], K_c[1])
        else:
            self.servo2 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.Ts = Ts
        self.half_Ts = 0.5 * Ts
        self.u_limit = u_limit
        self.spool_limit = spool_limit
        self.anti_windup = anti_windup
        self.load_compensation = load_compensation
        self.predict = predict
        self.has_spool = spool is not None
        n_h = max(delay_samples, 2)
        self.widths = (ell, len(K_d), n_h, 0 if spool is None else 2)
        # where w_buf, u_hist and spool start in a state row; u_hist[first:] are in flight
        at_h = ell + len(K_d)
        self.layout = (ell, at_h, at_h + n_h, n_h - delay_samples, delay_samples)
        if spool is not None:
            _check_len("K_a", K_a, 2)
            self.K_a = (K_a[0], K_a[1])
            (P00, P01), (P10, P11) = spool.Phi[0], spool.Phi[1]
            self.Phi = (P00, P01, P10, P11)
            self.Gam = (spool.Gam[0], spool.Gam[1])
            self.mean = (spool.mean[0], spool.mean[1], spool.mean[2])
            self.mean_lead = (spool.mean_lead[0], spool.mean_lead[1], spool.mean_lead[2])
            self.lead_s, self.s_lim = spool.lead_s, spool.limit
        else:
            self.K_a = (0.0, 0.0)
            self.Phi = (0.0, 0.0, 0.0, 0.0)
            self.Gam = (0.0, 0.0)
            self.mean = self.mean_lead = (0.0, 0.0, 0.0)
            self.lead_s = self.s_lim = 0.0

    def step(
        self,
        state: Rows,
        y: Values,
        ydot: Values,
        p1: Values,
        p2: Values,
        y_ref: Values,
        F_L_hat: Values,
        dF_L_hat: Values,
    ) -> KernelOut:
        """One tick for N legs: ``(new_state, out)`` (`KernelOut`).

        ``state`` is a row ``[*z_c, *w_buf, *u_hist, *spool]`` per leg (`widths`, not
        checked), ``y, ydot, p1, p2, y_ref, F_L_hat, dF_L_hat`` one float per leg (m, m/s,
        Pa, Pa, m, N, N/s). A pure function of its arguments: it reads no clock and mutates
        nothing (the new rows are new lists).

        Raises
        ------
        ValueError
            The inputs do not all have one value per state row.
        """
        n = len(state)
        if not (
            len(y) == n
            and len(ydot) == n
            and len(p1) == n
            and len(p2) == n
            and len(y_ref) == n
            and len(F_L_hat) == n
            and len(dF_L_hat) == n
        ):
            raise ValueError(
                f"LawKernel.step: expected {n} values per input (one per state row), got "
                f"{[len(v) for v in (y, ydot, p1, p2, y_ref, F_L_hat, dF_L_hat)]}"
            )
        state_rows: Rows = []
        out_rows: Rows = []
        for i in range(n):
            row, out = self.leg(
                state[i], y[i], ydot[i], p1[i], p2[i], y_ref[i], F_L_hat[i], dF_L_hat[i]
            )
            state_rows.append(row)
            out_rows.append(out)
        return state_rows, out_rows

    def leg(
        self,
        s_row: list[float],
        yi: float,
        yd: float,
        pa: float,
        pb: float,
        yr: float,
        F: float,
        dF: float,
    ) -> tuple[list[float], list[float]]:
        """One leg of `step`: its new state row and its ``out`` row (`OUT_COLUMNS`)."""
        m = self.model
        A6, A7, M, kf, Ci, Ce, c1, c3, a1, a2, ps, p0, reg2 = m.law
        at_w, at_h, at_s, first, d = self.layout
        has_spool, predict = self.has_spool, self.predict
        Kb0, Kb1, Kb2 = self.K_b
        F0, F1, F2 = self.F
        if not self.load_compensation:
            F = dF = 0.0
        z3 = (A6 * pa - A7 * pb - kf * yd) / M  # L_f^2 h of eq. (8), without the load
        zeta3 = z3 - F / M
        e = yr - yi
        v = -(
            yi * Kb0
            + yd * Kb1
            + zeta3 * Kb2
            + _dot(s_row, 0, self.K_c)
            + _dot(s_row, at_w, self.K_d)
        )
        sx = sv = 0.0
        if has_spool:
            sx, sv = s_row[at_s], s_row[at_s + 1]
        sx_next, sv_next = sx, sv  # the spool states of the new row
        if predict:
            dF_M = dF / M
            if has_spool:  # the actuator states of the design, seen through the gain
                Ka0, Ka1 = self.K_a
                # L_g L_f^2 h of the spool's sign (lie_derivatives)
                gs = _gain(sx >= 0.0, pa, pb, a1, a2, ps, p0, reg2)
                li = Ci * (pa - pb)  # linearization.remainder
                r_m = -(c1 * (li + Ce * (pa - p0)) + c3 * (li - Ce * (pb - p0))) - dF_M
                v = v - ((gs * sx + r_m) * Ka0 + gs * sv * Ka1)
            w_cmd = v + (yi * F0 + yd * F1 + zeta3 * F2)
            # the state when the new command acts (prediction.predict_mid_interval), guessing
            # the new command by extrapolating the last two
            u_guess = 2.0 * s_row[at_s - 1] - s_row[at_s - 2]
            X0, X1, X2 = yd, pa, pb
            if has_spool:  # the valve opening: the mean spool position over each step
                s_lim, Ts = self.s_lim, self.Ts
                P00, P01, P10, P11 = self.Phi
                G0, G1 = self.Gam
                mk0, mk1, mk2 = self.mean
                for j in range(at_h + first, at_s):  # the commands in flight
                    uc = _clip(s_row[j], s_lim)
                    xv = _clip(sx * mk0 + sv * mk1 + uc * mk2, s_lim)
                    X0, X1, X2 = m.heun(X0, X1, X2, xv, F, Ts)
                    sx, sv = (
                        _clip(sx * P00 + sv * P10 + uc * G0, s_lim),
                        sx * P01 + sv * P11 + uc * G1,
                    )
                    if j == at_h + first:
                        sx_next, sv_next = sx, sv
                lk0, lk1, lk2 = self.mean_lead
                uc = _clip(u_guess, s_lim)
                xv = _clip(sx * lk0 + sv * lk1 + uc * lk2, s_lim)
                X0, X1, X2 = m.heun(X0, X1, X2, xv, F, self.lead_s)
            else:
                lim_m, Ts = self.spool_limit, self.Ts
                for j in range(at_h + first, at_s):
                    X0, X1, X2 = m.heun(X0, X1, X2, _clip(s_row[j], lim_m), F, Ts)
                X0, X1, X2 = m.heun(X0, X1, X2, _clip(u_guess, lim_m), F, self.half_Ts)
            li = Ci * (X1 - X2)
            r = -(c1 * (li + Ce * (X1 - p0)) + c3 * (li - Ce * (X2 - p0))) - dF_M
            rr = w_cmd - r
            gain = _gain(rr >= 0.0, X1, X2, a1, a2, ps, p0, reg2)  # linearization.invert_gain
            if gain < m.g_min:
                gain = m.g_min
            u_unsat = rr / gain
            u = _clip(u_unsat, self.u_limit)
            w = r + gain * u  # the held input the saturated command applies
        else:  # eq. (12) at the measured state (linearization.solve_input)
            li = Ci * (pa - pb)
            xi5 = c1 * (A6 * yd + li + Ce * (pa - p0))
            xi6 = c3 * (A7 * yd + li - Ce * (pb - p0))
            offset = m.neg_damping * z3 - xi5 - xi6 + (kf * F / (M * M) - dF / M)
            rr = v - offset
            gain = _gain(rr >= 0.0, pa, pb, a1, a2, ps, p0, reg2)
            if gain < m.g_min:
                gain = m.g_min
            u_unsat = rr / gain
            u = _clip(u_unsat, self.u_limit)
            w = offset + gain * u + (yi * F0 + yd * F1 + zeta3 * F2)
        if has_spool and not (predict and d):  # the spool after the command acting now
            P00, P01, P10, P11 = self.Phi
            G0, G1 = self.Gam
            s_lim = self.s_lim
            sx, sv = s_row[at_s], s_row[at_s + 1]
            uc = _clip(s_row[at_h + first] if d else u, s_lim)
            sx_next = _clip(sx * P00 + sv * P10 + uc * G0, s_lim)
            sv_next = sx * P01 + sv * P11 + uc * G1
        row = self.servo(s_row, e, u != u_unsat, u_unsat)
        if at_h > at_w:  # the delay line keeps the held input the sent command applies
            row += s_row[at_w + 1 : at_h]
            row.append(w)
        row += s_row[at_h + 1 : at_s]
        row.append(u)
        if has_spool:
            row.append(sx_next)
            row.append(sv_next)
        branch = 1.0 if rr > 0.0 else (-1.0 if rr < 0.0 else 0.0)
        return row, [u, u_unsat, branch, e, v, yi, yd, z3]

    def coupled(
        self,
        state: Rows,
        y: Values,
        ydot: Values,
        p1: Values,
        p2: Values,
        ref: Rows,
        preload: float,
        internal_rate: float,
        lead: float,
        position_gain: float,
    ) -> KernelOut:
        """One tick of the coupled law for the legs of a platform: `redundancy.step` in floats.

        ``state`` and the returned rows as in `step` (only ``z_c`` and ``u_hist`` change); the
        ``out`` rows are `OUT_COLUMNS` with the model's acceleration ``a_hat`` for ``z3``.
        ``ref`` holds a row per leg, `COUPLED_REF_COLUMNS`: the reference motion
        (`redundancy.LegMotion` at this tick) with the leg's rows of ``M_inv`` and ``M_leg``.
        ``preload`` (N), ``internal_rate`` (1/s), ``lead`` (s) and ``position_gain`` (1/s) as
        for `redundancy.step`. Sums of products run left to right over the legs; numpy's
        matrix products may sum in another order, so the two agree to rounding
        (tests/controller/test_law_kernel.py).

        Raises
        ------
        ValueError
            The inputs do not all have one value per state row, or ``ref`` rows of another
            width.
        """
        n = len(state)
        width = 6 + 2 * n + 1
        if not (
            len(y) == n
            and len(ydot) == n
            and len(p1) == n
            and len(p2) == n
            and len(ref) == n
            and all(len(r) == width for r in ref)
        ):
            raise ValueError(
                f"LawKernel.coupled: expected {n} values per input and {n} reference rows of "
                f"{width}, got {[len(v) for v in (y, ydot, p1, p2)]} and "
                f"{[len(r) for r in ref]}"
            )
        m = self.model
        A6, A7, M, kf, Ci, Ce, c1, c3, a1, a2, ps, p0, reg2 = m.law
        Kb0, Kb1, Kb2 = self.K_b
        at_h, at_s = self.layout[1], self.layout[2]
        i_inv, i_leg, i_n = 6, 6 + n, 6 + 2 * n
        F: list[float] = []
        dev: list[float] = []  # F - F_ref
        for i in range(n):
            Fi = A6 * p1[i] - A7 * p2[i] - kf * ydot[i]
            F.append(Fi)
            dev.append(Fi - ref[i][4])
        a_hat: list[float] = []
        v_all: list[float] = []
        dv: list[float] = []  # v - yddd_ref: the servo's correction of the jerk
        for i in range(n):
            r = ref[i]
            acc = r[2] + _dot(dev, 0, r[i_inv:i_leg])
            a_hat.append(acc)
            v = r[3] - (
                (y[i] - r[0]) * Kb0
                + (ydot[i] - r[1]) * Kb1
                + (acc - r[2]) * Kb2
                + _dot(state[i], 0, self.K_c)
            )
            v_all.append(v)
            dv.append(v - r[3])
        dF: list[float] = []
        nF = 0.0
        for i in range(n):
            r = ref[i]
            dF.append(r[5] + _dot(dv, 0, r[i_leg:i_n]))
            nF = nF + r[i_n] * F[i]
        ndF = 0.0
        for i in range(n):
            ndF = ndF + ref[i][i_n] * dF[i]
        along = internal_rate * (preload - nF) - ndF  # the internal-force loop, along n
        state_rows: Rows = []
        out_rows: Rows = []
        for i in range(n):
            r, s_row = ref[i], state[i]
            pa, pb = p1[i], p2[i]
            e = r[0] - y[i]
            ydot_p = r[1] + lead * r[2] + position_gain * e
            z3_p = (A6 * pa - A7 * pb - kf * ydot_p) / M
            jerk = (dF[i] + r[i_n] * along + kf * (a_hat[i] - z3_p)) / M
            # eq. (12) without load at ydot_p (linearization.solve_input)
            li = Ci * (pa - pb)
            xi5 = c1 * (A6 * ydot_p + li + Ce * (pa - p0))
            xi6 = c3 * (A7 * ydot_p + li - Ce * (pb - p0))
            rr = jerk - (m.neg_damping * z3_p - xi5 - xi6)
            gain = _gain(rr >= 0.0, pa, pb, a1, a2, ps, p0, reg2)
            if gain < m.g_min:
                gain = m.g_min
            u_unsat = rr / gain
            u = _clip(u_unsat, self.u_limit)
            row = self.servo(s_row, e, u != u_unsat, u_unsat)
            row += s_row[self.ell : at_h]  # w_buf, unchanged
            row += s_row[at_h + 1 : at_s]  # u_hist, shifted
            row.append(u)
            row += s_row[at_s:]  # the spool states, unchanged
            state_rows.append(row)
            branch = 1.0 if rr > 0.0 else (-1.0 if rr < 0.0 else 0.0)
            out_rows.append([u, u_unsat, branch, e, v_all[i], y[i], ydot[i], a_hat[i]])
        return state_rows, out_rows

    def servo(self, s_row: list[float], e: float, saturated: bool, u_unsat: float) -> list[float]:
        """``z_c+ = A_d z_c + B_d e`` (Step 9) of one leg, ``z_c`` the first ``l`` of
        ``s_row``: `law.servo_update`.

        The error is not integrated on a saturated leg when ``-K_c B_d e`` has the sign of
        ``u_unsat`` (conditional integration, with ``anti_windup``). Written out for the
        paper's internal model (``l = 2``), a loop otherwise.
        """
        hold = self.anti_windup and saturated
        if self.ell == 2:
            a00, a01, a10, a11, b0, b1, kc0, kc1 = self.servo2
            i0, i1 = e * b0, e * b1
            if hold and _sign(-(i0 * kc0 + i1 * kc1)) == _sign(u_unsat):
                i0 = i1 = 0.0
            z0, z1 = s_row[0], s_row[1]
            return [z0 * a00 + z1 * a01 + i0, z0 * a10 + z1 * a11 + i1]
        inject = [e * b for b in self.B_d]
        if hold and _sign(-_dot(inject, 0, self.K_c)) == _sign(u_unsat):
            inject = [0.0] * self.ell
        A = self.A_d
        return [_dot(s_row, 0, A[i]) + inject[i] for i in range(self.ell)]
