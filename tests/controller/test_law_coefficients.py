"""Tests of controller.law_coefficients: `ControllerParams` as the kernel's plain numbers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controller.law import controller_params, initial_rows
from controller.law_coefficients import compile_law, leg_model, spool_maps, state_widths
from controller.law_kernel import LawKernel, LegModel, SpoolMaps
from controller.linearization import G_MIN, LinearizationModel, orifice_root, rates
from controller.prediction import heun
from hil.config import load_rig

RIG = load_rig()


def _model(dp_reg_pa: float = 0.0) -> LinearizationModel:
    return LinearizationModel.from_rig(RIG, dp_reg_pa)


def test_leg_model_takes_the_coefficients_as_python_floats() -> None:
    m = dataclasses.replace(_model(), p_0=0.3e6)
    k = leg_model(m)
    for name in ("A6", "A7", "M_a", "k_f", "Ci", "Ce", "lambda1", "lambda3", "k5", "k6"):
        assert type(getattr(k, name)) is float and getattr(k, name) == getattr(m, name), name
    assert (k.p_s, k.p_0, k.g_min) == (m.p_s, 0.3e6, G_MIN)
    # the derived coefficients, as lie_derivatives and remainder evaluate them
    assert k.a1 == m.A6 * m.k5 / (m.M_a * m.lambda1)
    assert k.c3 == m.A7 / (m.M_a * m.lambda3)
    assert k.neg_damping == -m.damping


@pytest.mark.parametrize("dp_reg", [0.0, 1e5])
def test_leg_model_root_rates_and_heun_are_the_array_functions(dp_reg: float) -> None:
    m = _model(dp_reg)
    k = leg_model(m)
    rng = np.random.default_rng(int(dp_reg))
    n = 200
    dp = rng.uniform(-2e6, m.p_s, n)
    dp[:5] = 0.0
    got = np.array([k.root(x) for x in dp.tolist()])
    np.testing.assert_array_equal(got, orifice_root(dp, dp_reg))
    X = np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-1e6, m.p_s + 1e6, (n, 2))])
    xv = rng.uniform(-4e-3, 4e-3, n)
    xv[:3] = 0.0
    F = rng.uniform(-6000, 6000, n)
    rows = list(zip(X.tolist(), xv.tolist(), F.tolist(), strict=True))
    got = np.array([k.rates(x[0], x[1], x[2], u, f) for x, u, f in rows])
    np.testing.assert_array_equal(got, rates(m, X, xv, F))
    got = np.array([k.heun(x[0], x[1], x[2], u, f, 2e-3) for x, u, f in rows])
    np.testing.assert_array_equal(got, heun(m, X, xv, F, 2e-3))


def test_spool_maps_and_the_kernel_layout() -> None:
    params = controller_params(RIG, 500.0, 3, "discrete", spool_model="second_order")
    sp = params.gains.spool
    assert sp is not None
    maps = spool_maps(sp)
    assert maps.Phi == sp.Phi.tolist() and maps.Gam == sp.Gam.tolist()
    assert maps.mean_lead == sp.mean_lead.tolist()
    assert (maps.lead_s, maps.limit) == (sp.lead_s, sp.limit)
    kernel = compile_law(params)
    assert kernel.widths == state_widths(params) == params.state_widths == (2, 3, 3, 2)
    assert kernel.Phi == tuple(sp.Phi.ravel().tolist())
    assert [len(r) for r in initial_rows(4, params)] == [sum(kernel.widths)] * 4


@pytest.mark.parametrize(
    ("rate", "d", "method", "spool", "widths"),
    [
        (500.0, 1, "discrete", "second_order", (2, 1, 2, 2)),
        (1000.0, 0, "discrete", "ideal", (2, 0, 2, 0)),
        (500.0, 1, "naive", None, (2, 1, 2, 0)),
    ],
)
def test_state_widths(
    rate: float, d: int, method: str, spool: str | None, widths: tuple[int, ...]
) -> None:
    params = controller_params(RIG, rate, d, method, spool_model=spool)  # type: ignore[arg-type]
    assert state_widths(params) == widths == compile_law(params).widths


def _kernel_args() -> dict[str, object]:
    return {
        "model": leg_model(_model()),
        "K_b": [1.0, 2.0, 3.0],
        "K_c": [1.0, -1.0],
        "K_d": [],
        "F": [0.0, 1.0, 2.0],
        "A_d": [[1.0, 0.0], [0.0, 1.0]],
        "B_d": [0.0, 1.0],
        "Ts": 2e-3,
        "delay_samples": 0,
        "u_limit": 4e-3,
        "spool_limit": 4e-3,
        "anti_windup": True,
        "load_compensation": True,
        "predict": True,
        "spool": None,
        "K_a": [],
    }


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"K_b": [1.0, 2.0]}, "K_b needs 3 values, got 2"),
        ({"K_c": [1.0]}, "K_c needs 2 values, got 1"),
        ({"A_d": [[1.0, 0.0]]}, "A_d needs 2 rows, got 1"),
        ({"A_d": [[1.0, 0.0], [0.0]]}, "a row of A_d needs 2 values, got 1"),
        ({"delay_samples": -1}, "delay_samples must be >= 0, got -1"),
        (
            {"spool": SpoolMaps([[1.0, 0.0], [0.0, 1.0]], [0.0, 1.0], [1.0] * 3, [1.0] * 3, 0, 1)},
            "K_a needs 2 values, got 0",
        ),
    ],
)
def test_kernel_rejects_parts_that_do_not_fit(change: dict[str, object], message: str) -> None:
    args = _kernel_args() | change
    with pytest.raises(ValueError, match=message):
        LawKernel(**args)  # type: ignore[arg-type]


def test_spool_maps_reject_bad_shapes() -> None:
    with pytest.raises(ValueError, match="Gam needs 2 values, got 3"):
        SpoolMaps([[1.0, 0.0], [0.0, 1.0]], [0.0, 1.0, 2.0], [1.0] * 3, [1.0] * 3, 0.0, 1.0)
    with pytest.raises(ValueError, match="Phi needs 2 rows, got 1"):
        SpoolMaps([[1.0, 0.0]], [0.0, 1.0], [1.0] * 3, [1.0] * 3, 0.0, 1.0)


def test_step_rejects_inputs_of_other_lengths() -> None:
    kernel = LawKernel(**_kernel_args())  # type: ignore[arg-type]
    rows = [[0.0] * sum(kernel.widths) for _ in range(2)]
    one = [0.0, 0.0]
    new, out = kernel.step(rows, one, one, [7e6] * 2, [14e6] * 2, one, one, one)
    assert len(new) == len(out) == 2
    with pytest.raises(ValueError, match="expected 2 values per input"):
        kernel.step(rows, one, one, [7e6] * 3, [14e6] * 2, one, one, one)


def test_a_model_built_by_hand_is_the_adapters() -> None:
    m = _model()
    by_hand = LegModel(
        m.A6, m.A7, m.M_a, m.k_f, m.Ci, m.Ce, m.lambda1, m.lambda3, m.k5, m.k6, m.p_s, m.p_0,
        0.0, G_MIN,
    )  # fmt: skip
    adapted = leg_model(m)
    assert by_hand.law == adapted.law and by_hand.flow == adapted.flow
