"""Tests of plant_emulator.rk4_kernel and rk4_adapter: the fast kernel equals the reference."""

from __future__ import annotations

import ast
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from hil.config import SpoolModel, VolumeModel
from plant_emulator import rk4_kernel
from plant_emulator.hydraulics import (
    P1,
    P2,
    XV,
    XV_DOT,
    YDOT,
    CylinderCoefficients,
    Y,
    coefficients,
    compliances,
    derivatives,
)
from plant_emulator.integrator import pressure_bounds, rk4_step, stable_step
from plant_emulator.rk4_adapter import scalar_rk4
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


def _kernel(c: CylinderCoefficients) -> ScalarRk4:
    return scalar_rk4(c, *pressure_bounds(c))


def _advance(
    kernel: ScalarRk4, x: np.ndarray, u: np.ndarray, F: np.ndarray, steps: tuple[float, ...]
) -> int:
    """`ScalarRk4.advance_rows` on ``x.tolist()``, written back to ``x``."""
    rows = x.tolist()
    n = kernel.advance_rows(rows, u.tolist(), F.tolist(), steps)
    x[:] = rows
    return n


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_scalar_rates_match_reference_derivatives(
    volume_model: VolumeModel, spool_model: SpoolModel
) -> None:
    c = _coefficients(volume_model, spool_model)
    x, u, F = _states(c, 64)
    kernel = _kernel(c)
    rows = zip(x.tolist(), u.tolist(), F.tolist(), strict=True)
    got = np.array([kernel.rates(kernel.saturate(ui), Fi, *row) for row, ui, Fi in rows])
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
    n_got = _advance(scalar_rk4(c, p_lo, p_hi), got, u, F, (h,))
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
    steps = (h, h, 0.3 * h)
    ref, n_ref = x, 0
    for dt in steps:
        ref, n = rk4_step(c, ref, u, F, dt)
        n_ref += n
    got = x.copy()
    n_got = _advance(_kernel(c), got, u, F, steps)
    _assert_close_by_column(got, ref)
    assert n_got == n_ref


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_advance_rows_replaces_the_rows(volume_model: VolumeModel, spool_model: SpoolModel) -> None:
    """Each row replaced by a new list, the old row lists left alone; no steps: no change."""
    c = _coefficients(volume_model, spool_model)
    x, u, F = _states(c, 32)
    h = stable_step(c)
    kernel = _kernel(c)
    rows = x.tolist()
    old = [list(r) for r in rows]
    held = list(rows)
    assert kernel.advance_rows(rows, u.tolist(), F.tolist(), ()) == 0
    assert rows == old
    n = kernel.advance_rows(rows, u.tolist(), F.tolist(), (h, h, 0.3 * h))
    assert n > 0
    assert held == old  # the row lists given in are not written to
    assert all(new is not was for new, was in zip(rows, held, strict=True))
    assert rows != old


def test_advance_rows_is_one_leg_at_a_time() -> None:
    """The legs are independent: a leg integrated alone ends where it does among the others."""
    c = _coefficients("stroke", "second_order")
    x, u, F = _states(c, 8)
    steps = (stable_step(c), 0.5 * stable_step(c))
    kernel = _kernel(c)
    rows = x.tolist()
    n_all = kernel.advance_rows(rows, u.tolist(), F.tolist(), steps)
    n_each = 0
    for i, row in enumerate(x.tolist()):
        alone = [row]
        n_each += kernel.advance_rows(alone, [float(u[i])], [float(F[i])], steps)
        assert alone[0] == rows[i]
    assert n_each == n_all


def test_saturate_and_clamp() -> None:
    c = _coefficients("constant", "second_order")
    kernel = _kernel(c)
    lim = c.spool_limit
    p_lo, p_hi = pressure_bounds(c)
    assert [kernel.saturate(u) for u in (-2 * lim, -lim, 0.3 * lim, 2 * lim)] == [
        -lim,
        -lim,
        0.3 * lim,
        lim,
    ]
    assert np.isnan(kernel.saturate(float("nan")))
    mid = 0.5 * (p_lo + p_hi)
    assert kernel.clamp(mid, mid, 0.5 * lim, 1.0) == (mid, mid, 0.5 * lim, 1.0, 0)
    assert kernel.clamp(p_lo - 1.0, p_hi + 1.0, 2 * lim, 1.0) == (p_lo, p_hi, lim, 0.0, 3)
    assert kernel.clamp(p_hi + 1.0, p_lo - 1.0, -2 * lim, 1.0) == (p_hi, p_lo, -lim, 1.0, 3)
    assert kernel.clamp(mid, mid, -2 * lim, -1.0) == (mid, mid, -lim, 0.0, 1)
    assert kernel.clamp(mid, mid, 2 * lim, -1.0) == (mid, mid, lim, -1.0, 1)


@pytest.mark.parametrize(("volume_model", "spool_model"), MODELS)
def test_adapter_reads_the_coefficients(volume_model: VolumeModel, spool_model: SpoolModel) -> None:
    """The kernel's constants are the coefficients' (and the compliances at mid-stroke)."""
    c = _coefficients(volume_model, spool_model)
    p_lo, p_hi = pressure_bounds(c)
    kernel = scalar_rk4(c, p_lo, p_hi)
    for name in ("A6", "A7", "k_f", "M_a", "Ci", "Ce", "p_0", "p_s", "k5", "k6", "spool_limit"):
        assert getattr(kernel, name) == getattr(c, name), name
    assert (kernel.p_lo, kernel.p_hi) == (p_lo, p_hi)
    assert kernel.ideal_spool == (spool_model == "ideal")
    assert kernel.stroke_volumes == (volume_model == "stroke")
    xi1, xi2 = compliances(c, np.zeros(1))
    np.testing.assert_allclose([kernel.xi1, kernel.xi2], [xi1[0], xi2[0]], rtol=1e-15)
    assert kernel.dp_reg2 == c.dp_reg * c.dp_reg
    assert kernel.w2 == c.omega_v * c.omega_v
    with pytest.raises(AttributeError):  # its attributes only, pure as compiled
        setattr(kernel, "p_s_pa", c.p_s)  # noqa: B010


def test_kernel_imports_the_standard_library_only() -> None:
    """mypyc type-checks every module the kernel imports (`hil.native`): stdlib only."""
    tree = ast.parse(Path(rk4_kernel.__file__).with_name("rk4_kernel.py").read_text())
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert names
    assert [m for m in names if m.split(".")[0] not in sys.stdlib_module_names] == []


def test_math_pow_is_the_power_operator_on_the_orifice_bases() -> None:
    """The kernel's ``math.pow(dp**2 + dp_reg**2, -0.25)`` is ``** -0.25`` bit for bit."""
    c = _coefficients("constant", "second_order")
    r2 = c.dp_reg * c.dp_reg
    dp = np.concatenate([RNG.uniform(-3e7, 3e7, 5000), np.geomspace(1e-3, 3e7, 2000), [0.0]])
    bases = [d * d + r2 for d in dp.tolist()]
    assert [math.pow(b, -0.25) for b in bases] == [b**-0.25 for b in bases]
