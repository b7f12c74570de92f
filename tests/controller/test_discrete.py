"""Tests of controller.discrete: exact discretisation, the sampled servo LQR and its limits."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from controller.design import PAPER_Q, PAPER_R, internal_model, paper_design, triple_integrator
from controller.discrete import (
    c2d_zoh,
    delayed_system,
    discrete_servo_lqr,
    dlqr,
    internal_model_zoh,
    naive_discrete,
    sampled_cost,
    sampled_loop_poles,
)
from hil.errors import DesignError

W = np.pi / 4
PLANT = triple_integrator()
F_PAPER = np.array([[0.0, 2785.0, 0.85]])  # ~ omega_h^2 and k_f/M_a of the paper's leg


@pytest.mark.parametrize("Ts", [1e-3, 2e-3, 0.1])
def test_internal_model_poles_on_unit_circle(Ts: float) -> None:
    A_d, B_d = internal_model_zoh(*internal_model([W], 1), Ts)
    z = np.linalg.eigvals(A_d)
    np.testing.assert_allclose(np.abs(z), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.sort(np.angle(z)), [-W * Ts, W * Ts], atol=1e-12)
    # exact ZOH of a constant error e over Ts: closed form for the oscillator
    np.testing.assert_allclose(
        B_d[:, 0], [(1 - np.cos(W * Ts)) / W**2, np.sin(W * Ts) / W], rtol=1e-10
    )


def test_c2d_zoh_of_triple_integrator_closed_form() -> None:
    T = 0.01
    Phi, Gam = c2d_zoh(PLANT[0], PLANT[1], T)
    np.testing.assert_allclose(Phi, np.array([[1, T, T * T / 2], [0, 1, T], [0, 0, 1]]), atol=1e-15)
    np.testing.assert_allclose(Gam[:, 0], [T**3 / 6, T**2 / 2, T], rtol=1e-12)


def test_sampled_cost_closed_form_integrator() -> None:
    # x' = u held: integral_0^T q (x + u s)^2 + r u^2 ds
    q, r, T = 3.0, 2.0, 0.5
    W_ = np.diag([q, r])
    Qd, Rd, Nd = sampled_cost([[0.0]], [[1.0]], W_, T)
    assert Qd[0, 0] == pytest.approx(q * T)
    assert Nd[0, 0] == pytest.approx(q * T**2 / 2)
    assert Rd[0, 0] == pytest.approx(q * T**3 / 3 + r * T)


def test_dlqr_closed_form_scalar() -> None:
    # x+ = a x + u, cost q x^2 + r u^2: S = q + a^2 S r / (r + S)
    a, q, r = 1.2, 1.0, 0.5
    K, S, E = dlqr([[a]], [[1.0]], [[q]], [[r]])
    s = S[0, 0]
    assert s == pytest.approx(q + a * a * s * r / (r + s))
    assert K[0, 0] == pytest.approx(a * s / (r + s))
    assert abs(E[0]) < 1


def test_delayed_system_structure() -> None:
    Phi = np.array([[1.0, 0.1], [0.0, 1.0]])
    Gam = np.array([[0.0], [0.1]])
    A, B = delayed_system(Phi, Gam, 2)
    assert A.shape == (4, 4) and B.shape == (4, 1)
    np.testing.assert_allclose(A[:2, :2], Phi)
    np.testing.assert_allclose(A[:2, 2:3], Gam)  # the oldest command is applied
    assert A[2, 3] == 1.0  # the buffer shifts towards the oldest slot
    np.testing.assert_allclose(B[:, 0], [0, 0, 0, 1])
    A0, B0 = delayed_system(Phi, Gam, 0)
    np.testing.assert_allclose(A0, Phi)
    np.testing.assert_allclose(B0, Gam)


@pytest.mark.parametrize("delay", [0, 1])
def test_gains_tend_to_paper_gains_as_Ts_goes_to_zero(delay: int) -> None:
    K_T = paper_design().K_T[0]
    err = []
    for Ts in (1e-3, 1e-4, 1e-5):
        d = discrete_servo_lqr(*PLANT, [W], PAPER_Q, PAPER_R, Ts, delay)
        err.append(np.max(np.abs(d.K_T[0] - K_T)))
        if delay:
            # the weight on the command in flight vanishes like Ts
            assert abs(d.K_d[0, 0]) < 10 * Ts
    assert err[0] > err[1] > err[2]
    assert err[2] < 1e-3


def test_gains_with_retained_stiffness_tend_to_paper_gains() -> None:
    d = discrete_servo_lqr(*PLANT, [W], PAPER_Q, PAPER_R, 1e-6, 0, F_PAPER)
    np.testing.assert_allclose(d.K_T[0], paper_design().K_T[0], atol=3e-3)


def test_discrete_design_keeps_continuous_poles_at_1kHz_with_delay() -> None:
    d = discrete_servo_lqr(*PLANT, [W], PAPER_Q, PAPER_R, 1e-3, 1, F_PAPER)
    slow = np.sort_complex(d.poles_s[np.isfinite(d.poles_s.real) & (d.poles_s.real > -50)])
    np.testing.assert_allclose(slow, np.sort_complex(paper_design().poles), atol=0.15)
    assert np.max(np.abs(d.poles_z)) < 1
    # the poles reported are those of the law on the design model
    E = sampled_loop_poles(*PLANT, *internal_model([W], 1), d.K_b, d.K_c, d.K_d, d.F, 1e-3, 1)
    np.testing.assert_allclose(np.sort_complex(E), np.sort_complex(d.poles_z), atol=1e-9)


def test_naive_design_is_slower_with_delay() -> None:
    cont = paper_design()
    naive = naive_discrete(cont, *PLANT, 1e-3, 1, F_PAPER)
    disc = discrete_servo_lqr(*PLANT, [W], PAPER_Q, PAPER_R, 1e-3, 1, F_PAPER)
    np.testing.assert_allclose(naive.K_T, cont.K_T)
    # the sampled loop of the continuous gains decays more slowly than the designed one
    assert np.max(np.abs(naive.poles_z)) > np.max(np.abs(disc.poles_z))
    slowest = np.max(naive.poles_s.real[np.isfinite(naive.poles_s.real)])
    assert slowest > -0.3  # continuous design: -0.609


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"Ts": 0.0}, "Ts: sampling period must be > 0"),
        ({"Ts": -1e-3}, "Ts: sampling period must be > 0"),
        ({"delay_samples": -1}, "delay_samples: expected an integer 0..10"),
        ({"delay_samples": 1.5}, "delay_samples: expected an integer 0..10"),
        ({"delay_samples": 11}, "delay_samples: expected an integer 0..10"),
        ({"F": np.zeros((1, 2))}, r"F: expected shape \(1, 3\)"),
        ({"Ts": 4.0}, "pathological sampling"),  # (pi/4) Ts = pi: +/- j w alias
    ],
)
def test_bad_sampled_design_inputs(kwargs: dict, needle: str) -> None:
    args: dict[str, Any] = {"Ts": 1e-3, "delay_samples": 0, "F": None}
    args.update(kwargs)
    with pytest.raises(DesignError, match=needle):
        discrete_servo_lqr(*PLANT, [W], PAPER_Q, PAPER_R, **args)
