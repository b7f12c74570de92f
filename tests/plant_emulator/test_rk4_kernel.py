"""Tests of plant_emulator.rk4_kernel: the fast kernels equal the readable reference."""

from __future__ import annotations

import numpy as np
import pytest

from hil.config import SpoolModel, VolumeModel
from plant_emulator.hydraulics import (
    P1,
    P2,
    XV,
    XV_DOT,
    YDOT,
    CylinderCoefficients,
    Y,
    coefficients,
    derivatives,
)
from plant_emulator.integrator import pressure_bounds, rk4_step, stable_step
from plant_emulator.rk4_kernel import ScalarRk4
from tests.plant_emulator.rigs import MODELS, variant

RNG = np.random.default_rng(23)


def _coefficients(volume_model: VolumeModel, spool_model: SpoolModel) -> CylinderCoefficients:
    """A rig where every term weighs in: tank pressure above 0, hoses, leakage."""
    rig = variant(
        volume_model=volume_model,
        spool_model=spool_model,
        fluid={"tank_pressure": 2e5},
        hoses={"l9": 0.5, "l10": 0.8},
    )
    return coefficients(rig)


def _states(c: CylinderCoefficients, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random states beyond every bound (stroke, spool, pressures), commands and loads."""
    x = np.empty((n, 6))
    x[:, Y] = RNG.uniform(-2.5, 2.5, n)  # the stroke is 4.4 m: both ends exceeded
    x[:, YDOT] = RNG.uniform(-2, 2, n)
    x[:, P1 : P2 + 1] = RNG.uniform(-1e6, 25e6, (n, 2))
    x[:, XV] = RNG.uniform(-1.3, 1.3, n) * c.spool_limit
    x[:, XV_DOT] = RNG.uniform(-2, 2, n)
    x[:4, XV] = [0.0, -0.0, 1e-12, -1e-12]  # the edge switch at xv = 0
    u = RNG.uniform(-1.5, 1.5, n) * c.spool_limit
    u[4:6] = [0.0, -1e-12]
    F = RNG.uniform(-8000, 8000, n)
    return x, u, F


def _assert_close_by_column(got: np.ndarray, ref: np.ndarray) -> None:
    """rtol 1e-12, and an absolute 1e-12 of each column's scale where terms cancel."""
    scale = np.abs(ref).max(axis=0)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * scale.max())
    assert np.all(np.abs(got - ref) <= 1e-12 * (np.abs(ref) + scale))


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_scalar_rates_match_reference_derivatives(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    c = _coefficients(volume_model, spool_model)
    x, u, F = _states(c, 64)
    kernel = ScalarRk4(c, *pressure_bounds(c))
    lim = c.spool_limit
    rows = zip(x.tolist(), u.tolist(), F.tolist(), strict=True)
    got = np.array([kernel.rates(min(max(ui, -lim), lim), Fi)(*row) for row, ui, Fi in rows])
    _assert_close_by_column(got, derivatives(c, x, u, F))


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_scalar_step_is_rk4_step_with_its_clamps(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    """One substep from states that overshoot every clamp: same state, same clamp count."""
    c = _coefficients(volume_model, spool_model)
    p_lo, p_hi = pressure_bounds(c)
    n = 64
    x, u, F = _states(c, n)
    # near the bounds, pushed across them by the flows within one step
    x[:, P1 : P2 + 1] = RNG.choice([p_lo + 1e3, p_hi - 1e3, 0.5 * (p_lo + p_hi)], (n, 2))
    x[:, XV] = np.clip(x[:, XV], -c.spool_limit, c.spool_limit)
    x[:, XV_DOT] = RNG.choice([-50.0, 0.0, 50.0], n)  # m/s: through an end stop in one step
    h = stable_step(c)
    ref, n_ref = rk4_step(c, x, u, F, h)
    got = x.copy()
    n_got = ScalarRk4(c, p_lo, p_hi).advance(got, u.tolist(), F.tolist(), [h])
    _assert_close_by_column(got, ref)
    assert n_got == n_ref
    hit = (ref[:, P1 : P2 + 1] == p_lo).sum(), (ref[:, P1 : P2 + 1] == p_hi).sum()
    assert min(hit) > 0  # both pressure clamps were exercised
    if spool_model == "second_order":
        assert (np.abs(ref[:, XV]) == c.spool_limit).sum() > 0
        assert n_ref > sum(hit)  # the spool clamps counted too


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_scalar_substeps_are_successive_rk4_steps(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    c = _coefficients(volume_model, spool_model)
    x, u, F = _states(c, 16)
    x[:, P1 : P2 + 1] = RNG.uniform(1e6, 19e6, (16, 2))
    h = stable_step(c)
    steps = [h, h, 0.3 * h]
    ref, n_ref = x, 0
    for dt in steps:
        ref, n = rk4_step(c, ref, u, F, dt)
        n_ref += n
    got = x.copy()
    n_got = ScalarRk4(c, *pressure_bounds(c)).advance(got, u.tolist(), F.tolist(), steps)
    _assert_close_by_column(got, ref)
    assert n_got == n_ref


def test_scalar_advance_without_steps_leaves_the_state() -> None:
    c = _coefficients("constant", "ideal")
    x, u, F = _states(c, 8)
    before = x.copy()
    assert ScalarRk4(c, *pressure_bounds(c)).advance(x, u.tolist(), F.tolist(), []) == 0
    np.testing.assert_array_equal(x, before)


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_advance_rows_is_advance_on_the_rows(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    """Bit for bit the array form; the rows are replaced, the old row lists left alone."""
    c = _coefficients(volume_model, spool_model)
    x, u, F = _states(c, 32)
    h = stable_step(c)
    steps = [h, h, 0.3 * h]
    kernel = ScalarRk4(c, *pressure_bounds(c))
    want = x.copy()
    n_want = kernel.advance(want, u.tolist(), F.tolist(), steps)
    rows = x.tolist()
    old = [list(r) for r in rows]
    held = list(rows)
    n_got = kernel.advance_rows(rows, u.tolist(), F.tolist(), steps)
    assert n_got == n_want > 0
    np.testing.assert_array_equal(np.array(rows), want)
    assert held == old  # the row lists given in are not written to
    assert kernel.advance_rows(rows, u.tolist(), F.tolist(), []) == 0
    np.testing.assert_array_equal(np.array(rows), want)
