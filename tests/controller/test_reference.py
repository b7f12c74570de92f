"""Tests of controller.reference: the paper's reference and load model as functions of time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.reference import PAPER_LOAD, PAPER_REFERENCE, Sinusoid
from hil.errors import ConfigError


def test_paper_signals() -> None:
    t = np.array([0.0, 2.0, 4.0, 6.0])
    np.testing.assert_allclose(PAPER_REFERENCE.value(t), [0, 2, 0, -2], atol=1e-12)
    np.testing.assert_allclose(PAPER_LOAD.value(t), [0, 6000, 0, -6000], atol=1e-9)
    assert PAPER_LOAD.derivative(0.0) == pytest.approx(6000 * math.pi / 4)


def test_derivatives_match_finite_differences() -> None:
    s = Sinusoid(amplitude=1.5, omega_rad_s=2.0, phase_rad=0.3, offset=0.1)
    t, h = 0.7, 1e-5
    for k in range(1, 4):
        fd = (s.derivative(t + h, k - 1) - s.derivative(t - h, k - 1)) / (2 * h)
        assert s.derivative(t, k) == pytest.approx(fd, rel=1e-6)
    d = s.derivatives(np.array([t, t]), 3)
    assert d.shape == (2, 4)
    assert d[0, 0] == pytest.approx(1.5 * math.sin(1.7) + 0.1)


def test_bad_sinusoid() -> None:
    with pytest.raises(ConfigError, match="omega_rad_s"):
        Sinusoid(1.0, -1.0)
    with pytest.raises(ConfigError, match="amplitude"):
        Sinusoid(float("nan"), 1.0)
    with pytest.raises(ConfigError, match="order"):
        PAPER_REFERENCE.derivative(0.0, -1)


SIGNALS = [
    PAPER_REFERENCE,
    PAPER_LOAD,
    Sinusoid(amplitude=0.5, omega_rad_s=2 * math.pi * 0.1, phase_rad=0.4, offset=0.1),
    Sinusoid(amplitude=-3.0, omega_rad_s=7.3, phase_rad=-1.2, offset=-2.5),
    Sinusoid(amplitude=1.0, omega_rad_s=0.0, offset=0.25),
]


@pytest.mark.parametrize("s", SIGNALS)
def test_scalar_evaluation_is_the_array_one_bit_for_bit(s: Sinusoid) -> None:
    # the controller's cycle times (2 ms ticks since RUNNING) and arbitrary times
    rng = np.random.default_rng(0)
    t = np.concatenate([np.arange(0, 20_000) * 0.002, rng.uniform(-100.0, 1e4, 20_000)])
    ts = t.tolist()
    assert [s.value_at(x) for x in ts] == s.value(t).tolist()
    assert [float(s.value(x)) for x in ts[::50]] == [s.value_at(x) for x in ts[::50]]
    for order in range(4):
        assert [s.derivative_at(x, order) for x in ts] == s.derivative(t, order).tolist()
    assert type(s.value_at(1.0)) is float and type(s.derivative_at(1.0)) is float
    with pytest.raises(ConfigError, match="order"):
        s.derivative_at(0.0, -1)


@pytest.mark.parametrize("s", SIGNALS)
def test_rate_at_is_the_first_derivative_bit_for_bit(s: Sinusoid) -> None:
    rng = np.random.default_rng(1)
    t = np.concatenate([np.arange(0, 20_000) * 0.002, rng.uniform(-100.0, 1e4, 20_000)])
    ts = t.tolist()
    rates = [s.rate_at(x) for x in ts]
    assert rates == [s.derivative_at(x) for x in ts] == s.derivative(t, 1).tolist()
    assert type(s.rate_at(1.0)) is float
