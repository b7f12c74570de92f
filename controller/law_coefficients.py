"""The `law.ControllerParams` as the plain numbers of `controller.law_kernel`.

`law_kernel` imports the standard library only, so that mypyc can compile it (issue #7): this
module reads the parameters' dataclasses and arrays (`linearization.LinearizationModel`,
`law.Gains`, `prediction.SpoolEstimator`) and builds the kernel's `LegModel`, `SpoolMaps` and
`LawKernel` from Python floats, ints, bools and lists, each value converted with ``float()``
(exactly: the kernel sees the arrays' doubles).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from controller.law_kernel import LawKernel, LegModel, SpoolMaps
from controller.linearization import G_MIN, LinearizationModel
from controller.prediction import SpoolEstimator

if TYPE_CHECKING:
    from controller.law import ControllerParams


def _floats(a: NDArray[np.float64]) -> list[float]:
    """A 1-D array as a list of Python floats."""
    return [float(x) for x in a]


def leg_model(m: LinearizationModel) -> LegModel:
    """The kernel's `LegModel` of ``m`` (with the gain floor `linearization.G_MIN`)."""
    return LegModel(
        A6=float(m.A6),
        A7=float(m.A7),
        M_a=float(m.M_a),
        k_f=float(m.k_f),
        Ci=float(m.Ci),
        Ce=float(m.Ce),
        lambda1=float(m.lambda1),
        lambda3=float(m.lambda3),
        k5=float(m.k5),
        k6=float(m.k6),
        p_s=float(m.p_s),
        p_0=float(m.p_0),
        dp_reg=float(m.dp_reg),
        g_min=float(G_MIN),
    )


def spool_maps(sp: SpoolEstimator) -> SpoolMaps:
    """The kernel's `SpoolMaps` of ``sp`` (``Phi`` stored transposed, as ``sp`` stores it)."""
    return SpoolMaps(
        Phi=[_floats(row) for row in sp.Phi],
        Gam=_floats(sp.Gam),
        mean=_floats(sp.mean),
        mean_lead=_floats(sp.mean_lead),
        lead_s=float(sp.lead_s),
        limit=float(sp.limit),
    )


def compile_law(params: ControllerParams) -> LawKernel:
    """The per-leg kernel of `law.step` for ``params`` (`law_kernel.LawKernel`).

    Parameters
    ----------
    params : ControllerParams

    Returns
    -------
    LawKernel
        Its ``step`` is a pure function of its arguments: it reads no clock and mutates
        nothing.
    """
    g = params.gains
    return LawKernel(
        model=leg_model(params.model),
        K_b=_floats(g.K_b),
        K_c=_floats(g.K_c),
        K_d=_floats(g.K_d),
        F=_floats(g.F),
        A_d=[_floats(row) for row in g.A_d],
        B_d=_floats(g.B_d),
        Ts=float(g.Ts),
        delay_samples=int(g.delay_samples),
        u_limit=float(params.u_limit_m),
        spool_limit=float(params.model.spool_limit),
        anti_windup=bool(params.anti_windup),
        load_compensation=bool(params.load_compensation),
        predict=bool(params.predict),
        spool=None if g.spool is None else spool_maps(g.spool),
        K_a=_floats(g.K_a) if g.spool is not None else [],
    )


def state_widths(params: ControllerParams) -> tuple[int, int, int, int]:
    """Widths of ``z_c``, ``w_buf``, ``u_hist`` and ``spool`` in a state row of the kernel.

    ``(l, d_K, max(d, 2), 2 or 0)``: the internal model's order, the delay states of the
    gains, the command history and the spool estimate (`law.initial_state`'s shapes; the
    kernel's `LawKernel.widths`).
    """
    g = params.gains
    n_s = 0 if g.spool is None else 2
    return int(g.A_d.shape[0]), int(g.K_d.shape[0]), max(int(g.delay_samples), 2), n_s
