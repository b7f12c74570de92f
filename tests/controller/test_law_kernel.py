"""Tests of controller.law_kernel: `law.step` equals `law.reference_step` bit for bit."""

from __future__ import annotations

import copy
import dataclasses
import math
import pickle

import numpy as np
import pytest

from controller.law import (
    ControllerParams,
    ControllerState,
    controller_params,
    initial_rows,
    initial_state,
    ordered_dot,
    reference_step,
    state_from_rows,
    state_rows,
    step,
    step_rows,
)
from controller.law_coefficients import compile_law, state_widths
from controller.law_kernel import OUT_COLUMNS, _dot
from hil.config import load_rig
from hil.errors import DesignError

RIG = load_rig()
TWO = (math.pi / 4, math.pi)  # two internal-model frequencies
Q_TWO = (20.0, 0.0, 10.0, 10.0, 40.0, 10.0, 40.0)


def _design(name: str) -> ControllerParams:
    """The designs and switches the kernel has a branch for."""
    base = {
        "discrete-1-spool": (500.0, 1, "discrete", "second_order"),
        "discrete-0-spool": (1000.0, 0, "discrete", "second_order"),
        "discrete-3-spool": (500.0, 3, "discrete", "second_order"),
        "discrete-2-ideal": (1000.0, 2, "discrete", "ideal"),
        "discrete-0-ideal": (500.0, 0, "discrete", "ideal"),
        "naive-1": (500.0, 1, "naive", None),
        "naive-0": (1000.0, 0, "naive", None),
    }
    if name in base:
        rate, d, method, spool = base[name]
        return controller_params(RIG, rate, d, method, spool_model=spool)  # type: ignore[arg-type]
    p = controller_params(RIG, 500.0, 1, "discrete")
    if name == "two-frequencies":  # l = 4: the general servo update and dot products
        return controller_params(
            RIG, 500.0, 1, "discrete", Q=Q_TWO, omega_rad_s=TWO, spool_model="ideal"
        )
    if name == "matched-valve":  # the regularised orifice law
        return controller_params(RIG, 500.0, 1, "discrete", valve_dp_reg_pa=1e5)
    if name == "tank-pressure":
        return dataclasses.replace(p, model=dataclasses.replace(p.model, p_0=0.3e6))
    if name == "no-anti-windup":
        return dataclasses.replace(p, anti_windup=False)
    if name == "no-load-compensation":
        return dataclasses.replace(p, load_compensation=False)
    if name == "discrete-unpredicted":  # eq. (12) at the measurement, spool still estimated
        return dataclasses.replace(p, predict=False)
    raise AssertionError(name)


DESIGNS = [
    "discrete-1-spool",
    "discrete-0-spool",
    "discrete-3-spool",
    "discrete-2-ideal",
    "discrete-0-ideal",
    "naive-1",
    "naive-0",
    "two-frequencies",
    "matched-valve",
    "tank-pressure",
    "no-anti-windup",
    "no-load-compensation",
    "discrete-unpredicted",
]


def _inputs(rng: np.random.Generator, n: int, p_s: float) -> dict[str, np.ndarray]:
    # pressures also beyond the rails: reversed drops (no flow) and no valve authority
    y = rng.uniform(-1, 1, n)
    return {
        "y": y,
        "ydot": rng.uniform(-1.5, 1.5, n),
        "p1": rng.uniform(-1e6, p_s + 1e6, n),
        "p2": rng.uniform(-1e6, p_s + 1e6, n),
        "y_ref": y + rng.uniform(-0.05, 0.05, n),
        "F_L_hat": rng.uniform(-6000, 6000, n),
        "dF_L_hat": rng.uniform(-5000, 5000, n),
    }


def _random_state(params: ControllerParams, rng: np.random.Generator, n: int) -> ControllerState:
    s = initial_state(n, params)
    lim = params.u_limit_m
    return ControllerState(
        z_c=rng.normal(0, 1.0, s.z_c.shape),  # large enough to saturate some legs
        w_buf=rng.normal(0, 300.0, s.w_buf.shape),
        u_hist=rng.uniform(-1.5 * lim, 1.5 * lim, s.u_hist.shape),
        spool=np.column_stack([rng.uniform(-lim, lim, n), rng.uniform(-0.5, 0.5, n)])[
            :, : s.spool.shape[1]
        ],
        k=3,
    )


def _assert_same(a: np.ndarray, b: np.ndarray, what: str) -> None:
    assert a.shape == b.shape and a.dtype == b.dtype, what
    np.testing.assert_array_equal(a, b, err_msg=what)


@pytest.mark.parametrize("name", DESIGNS)
@pytest.mark.parametrize("n", [1, 4])
def test_step_is_reference_step_bit_for_bit(name: str, n: int) -> None:
    params = _design(name)
    rng = np.random.default_rng(10 * DESIGNS.index(name) + n)
    fast = slow = _random_state(params, rng, n)
    saturated: list[bool] = []
    branches: list[float] = []
    for k in range(40):
        inp = _inputs(rng, n, params.model.p_s)
        if k % 4 == 0:  # on the rails: little or no authority one way
            rails = (params.model.p_s, params.model.p_0)
            inp["p1"][:], inp["p2"][:] = rails if k % 8 else rails[::-1]
        if k % 10 == 5:  # an internal model far out, as after a long saturation
            fast = slow = dataclasses.replace(fast, z_c=300.0 * fast.z_c)
        fast, u_f, i_f = step(params, fast, **inp, t_s=0.002 * k)
        slow, u_s, i_s = reference_step(params, slow, **inp, t_s=0.002 * k)
        _assert_same(u_f, u_s, f"u, tick {k}")
        for f in ("z_c", "w_buf", "u_hist", "spool"):
            _assert_same(getattr(fast, f), getattr(slow, f), f"state.{f}, tick {k}")
        assert fast.k == slow.k
        for f in ("e", "z", "z_c", "v", "u_unsat", "branch", "saturated"):
            _assert_same(getattr(i_f, f), getattr(i_s, f), f"internals.{f}, tick {k}")
        assert i_f.t_s == i_s.t_s
        saturated.extend(i_f.saturated.tolist())
        branches.extend(i_f.branch.tolist())
    # the sequence went through both sign branches, saturated and unsaturated commands
    assert any(saturated) and not all(saturated)
    assert {1.0, -1.0} <= set(branches)


def test_steady_tracking_is_bit_for_bit_too() -> None:
    # small errors, pressures inside the rails: the law's everyday operating point
    params = _design("discrete-1-spool")
    rng = np.random.default_rng(11)
    fast = slow = initial_state(4, params)
    for k in range(200):
        t = 0.002 * k
        y = np.full(4, 0.05 * math.sin(math.pi * t)) + rng.normal(0, 1e-4, 4)
        inp = {
            "y": y,
            "ydot": rng.normal(0, 0.05, 4),
            "p1": 7e6 + rng.normal(0, 1e5, 4),
            "p2": 14e6 + rng.normal(0, 1e5, 4),
            "y_ref": y + rng.normal(0, 1e-3, 4),
            "F_L_hat": np.full(4, 6000 * math.sin(math.pi / 4 * t)),
            "dF_L_hat": np.full(4, 6000 * math.pi / 4 * math.cos(math.pi / 4 * t)),
        }
        fast, u_f, i_f = step(params, fast, **inp, t_s=t)
        slow, u_s, _ = reference_step(params, slow, **inp, t_s=t)
        np.testing.assert_array_equal(u_f, u_s)
        np.testing.assert_array_equal(fast.z_c, slow.z_c)
        np.testing.assert_array_equal(fast.spool, slow.spool)
    assert not i_f.saturated.any() and np.abs(u_f).max() > 0


@pytest.mark.parametrize("k", [0, 1, 2, 3, 4, 6])
def test_dot_is_ordered_dot(k: int) -> None:
    rng = np.random.default_rng(k)
    X = rng.normal(0, 1e3, (50, k))
    w = rng.normal(0, 1.0, k)
    c = w.tolist()
    got = np.array([_dot(row, 0, c) for row in X.tolist()])
    np.testing.assert_array_equal(got, ordered_dot(X, w))
    # from an offset in a longer row, as the kernel reads the delay states
    offset = np.array([_dot([1e9, -1e9, *row, 1e9], 2, c) for row in X.tolist()])
    np.testing.assert_array_equal(offset, got)
    np.testing.assert_allclose(got, X @ w, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("ell", [2, 4])
def test_servo_is_servo_update(ell: int) -> None:
    from controller.law import servo_update

    if ell == 2:
        params = controller_params(RIG, 500.0, 1, "discrete")
    else:
        params = controller_params(
            RIG, 500.0, 1, "discrete", Q=Q_TWO, omega_rad_s=TWO, spool_model="ideal"
        )
    g = params.gains
    rng = np.random.default_rng(ell)
    n = 64
    z_c = rng.normal(0, 1.0, (n, ell))
    e = rng.normal(0, 0.01, n)
    saturated = rng.random(n) < 0.5
    u_unsat = rng.normal(0, 1e-2, n)
    for aw in (True, False):
        p = dataclasses.replace(params, anti_windup=aw)
        servo = compile_law(p).servo
        rows = zip(z_c.tolist(), e.tolist(), saturated.tolist(), u_unsat.tolist(), strict=True)
        got = np.array([servo(*row) for row in rows])
        ref = servo_update(p, z_c, e, saturated, u_unsat)
        np.testing.assert_array_equal(got, ref)
        free = z_c @ g.A_d.T
        held = np.all(np.isclose(ref, free, rtol=1e-14, atol=1e-15), axis=1) & (e != 0)
        # anti-windup holds some saturated legs' integration; without it, none
        assert held.any() == aw and not held[~saturated].any()


def test_params_pickle_and_replace_recompile_the_kernel() -> None:
    params = _design("no-anti-windup")
    back = pickle.loads(pickle.dumps(params))
    assert back.kernel is not params.kernel and not back.anti_windup
    np.testing.assert_array_equal(back.gains.K_b, params.gains.K_b)
    rng = np.random.default_rng(3)
    state = _random_state(params, rng, 4)
    inp = _inputs(rng, 4, params.model.p_s)
    np.testing.assert_array_equal(
        step(back, state, **inp, t_s=0.0)[1], step(params, state, **inp, t_s=0.0)[1]
    )
    # a replaced gain is what the kernel uses
    g = dataclasses.replace(params.gains, K_b=params.gains.K_b * 1.5)
    other = dataclasses.replace(params, gains=g)
    assert not np.array_equal(
        step(other, state, **inp, t_s=0.0)[2].v, step(params, state, **inp, t_s=0.0)[2].v
    )


@pytest.mark.parametrize(
    "name", ["discrete-1-spool", "discrete-3-spool", "naive-1", "two-frequencies"]
)
def test_step_rows_on_lists_is_step(name: str) -> None:
    # the node's path: state and measurements as Python lists from tick to tick
    params = _design(name)
    rng = np.random.default_rng(5 + DESIGNS.index(name))
    state = _random_state(params, rng, 4)
    rows = state_rows(state)
    assert [len(r) for r in rows] == [sum(state_widths(params))] * 4
    for k in range(25):
        inp = _inputs(rng, 4, params.model.p_s)
        lists = {key: v.tolist() for key, v in inp.items()}
        before = copy.deepcopy(rows)
        new_rows, out = step_rows(params, rows, **lists)
        assert rows == before  # the input rows are not modified
        state, u, internals = step(params, state, **inp, t_s=0.002 * k)
        assert new_rows == state_rows(state)
        cols = {c: [row[j] for row in out] for j, c in enumerate(OUT_COLUMNS)}
        assert cols["u"] == u.tolist() and cols["e"] == internals.e.tolist()
        assert cols["v"] == internals.v.tolist() and cols["branch"] == internals.branch.tolist()
        assert [row[5:8] for row in out] == internals.z.tolist()
        rows = new_rows
    back = state_from_rows(params, rows, k=state.k)
    for f in ("z_c", "w_buf", "u_hist", "spool"):
        _assert_same(getattr(back, f), getattr(state, f), f)
    assert back.k == state.k == 28
    assert initial_rows(2, params) == state_rows(initial_state(2, params))


def test_step_rejects_a_state_of_other_widths() -> None:
    params = _design("discrete-1-spool")
    state = initial_state(4, _design("discrete-3-spool"))
    inp = _inputs(np.random.default_rng(0), 4, params.model.p_s)
    with pytest.raises(DesignError, match="state widths"):
        step(params, state, **inp, t_s=0.0)


def test_step_rows_rejects_inputs_of_other_lengths() -> None:
    params = _design("discrete-1-spool")
    rows = initial_rows(4, params)
    inp = {k: v.tolist() for k, v in _inputs(np.random.default_rng(1), 4, params.model.p_s).items()}
    step_rows(params, rows, **inp)
    inp["p2"] = inp["p2"][:3]
    with pytest.raises(DesignError, match=r"step_rows: .*expected 4 values per input"):
        step_rows(params, rows, **inp)
