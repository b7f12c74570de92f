"""Tests of the safety supervisor: every fault exactly at and beyond its limit, the limiters."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.safety import SafetyVerdict, check
from controller.states import Fault
from hil.config import load_rig
from hil.errors import ConfigError
from hil.nodeconfig import Limits, load_node_config
from hil.simulation import simulate_paper

LIM = Limits()
N = 4
LO = LIM.stroke_min + LIM.stroke_margin
HI = LIM.stroke_max - LIM.stroke_margin


def nominal() -> dict[str, np.ndarray]:
    return {
        "y": np.array([0.5, -0.5, 1.0, 0.0]),
        "ydot": np.array([1.0, -1.0, 0.2, 0.0]),
        "p1": np.full(N, 7e6),
        "p2": np.full(N, 14e6),
        "u": np.array([50.0, -50.0, 20.0, 0.0]),
        "u_prev": np.array([49.0, -49.5, 20.0, 0.0]),
    }


def run(v: dict[str, np.ndarray], overruns: int = 0, limits: Limits = LIM) -> SafetyVerdict:
    return check(
        limits, (v["y"], v["ydot"], v["p1"], v["p2"]), v["u"], v["u_prev"], overruns, 1_250_000_000
    )


def with_value(key: str, leg: int, value: float) -> dict[str, np.ndarray]:
    v = nominal()
    v[key][leg] = value
    return v


def test_nominal_values_pass_unchanged() -> None:
    v = nominal()
    verdict = run(v)
    assert verdict.fault is Fault.NONE
    assert verdict.detail == ""
    np.testing.assert_array_equal(verdict.u_safe, v["u"])


# (array, value exactly at the limit, value just beyond it, expected code)
LIMIT_CASES = [
    ("y", HI, HI + 1e-9, Fault.STROKE_LIMIT),
    ("y", LO, LO - 1e-9, Fault.STROKE_LIMIT),
    ("ydot", LIM.velocity_max, LIM.velocity_max + 1e-9, Fault.STROKE_LIMIT),
    ("ydot", -LIM.velocity_max, -LIM.velocity_max - 1e-9, Fault.STROKE_LIMIT),
    ("p1", LIM.pressure_max, LIM.pressure_max + 1.0, Fault.PRESSURE_LIMIT),
    ("p2", LIM.pressure_max, LIM.pressure_max + 1.0, Fault.PRESSURE_LIMIT),
    ("p1", LIM.pressure_min, LIM.pressure_min - 1.0, Fault.PRESSURE_LIMIT),
    ("p2", LIM.pressure_min, LIM.pressure_min - 1.0, Fault.PRESSURE_LIMIT),
]


@pytest.mark.parametrize(("key", "at", "beyond", "code"), LIMIT_CASES)
def test_limit_passes_at_the_boundary_and_faults_just_beyond(
    key: str, at: float, beyond: float, code: Fault
) -> None:
    ok = run(with_value(key, 2, at))
    assert ok.fault is Fault.NONE, ok.detail
    bad = run(with_value(key, 2, beyond))
    assert bad.fault is code
    assert bad.detail.startswith("leg 3: ")
    assert "\n" not in bad.detail
    np.testing.assert_array_equal(bad.u_safe, np.zeros(N))


def test_stroke_detail_names_value_and_soft_limits() -> None:
    bad = run(with_value("y", 0, 2.3))
    assert bad.detail == (
        f"leg 1: stroke 2.3000 m outside the soft limits [{LO:g}, {HI:g}] m at t = 1.250 s"
    )


def test_a_pressure_below_tank_names_a_failed_transducer() -> None:
    """A broken wire reads the DBC's floor, -1 bar: the law drove the leg full stroke the
    wrong way, and only the stroke limit stopped it, 2 m later."""
    bad = run(with_value("p1", 0, -1e5))
    assert bad.fault is Fault.PRESSURE_LIMIT
    assert (
        bad.detail == "leg 1: p1 -0.100 MPa below -0.05 MPa (a failed transducer?) at t = 1.250 s"
    )


def test_velocity_and_stroke_are_told_apart_by_the_detail() -> None:
    assert "velocity" in run(with_value("ydot", 1, 3.0)).detail
    assert "stroke" in run(with_value("y", 1, 3.0)).detail


def test_overruns_up_to_the_budget_pass_one_more_faults() -> None:
    assert run(nominal(), overruns=LIM.overrun_budget).fault is Fault.NONE
    bad = run(nominal(), overruns=LIM.overrun_budget + 1)
    assert bad.fault is Fault.CYCLE_OVERRUN
    assert f"budget {LIM.overrun_budget}" in bad.detail
    np.testing.assert_array_equal(bad.u_safe, np.zeros(N))


@pytest.mark.parametrize("key", ["y", "ydot", "p1", "p2", "u", "u_prev"])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_anywhere_is_internal(key: str, value: float) -> None:
    bad = run(with_value(key, 3, value))
    assert bad.fault is Fault.INTERNAL
    assert bad.detail.startswith("leg 4: non-finite")
    np.testing.assert_array_equal(bad.u_safe, np.zeros(N))


def test_first_fault_wins_lowest_leg_first() -> None:
    v = nominal()
    v["y"][3] = 5.0
    v["y"][1] = -5.0
    v["p1"][0] = 1e9
    bad = run(v)
    assert (bad.fault, bad.detail[:6]) == (Fault.STROKE_LIMIT, "leg 2:")
    v["ydot"][0] = np.nan
    assert run(v).fault is Fault.INTERNAL


def test_saturation_clips_without_a_fault() -> None:
    v = nominal()
    v["u"] = np.array([150.0, -150.0, 100.0, -100.0])
    v["u_prev"] = np.array([100.0, -100.0, 100.0, -100.0])
    verdict = run(v)
    assert verdict.fault is Fault.NONE
    np.testing.assert_array_equal(verdict.u_safe, [100.0, -100.0, 100.0, -100.0])
    half = dataclasses.replace(LIM, spool_max=40.0)
    v["u_prev"] = np.array([40.0, -40.0, 35.0, 0.0])
    np.testing.assert_array_equal(run(v, limits=half).u_safe, [40.0, -40.0, 40.0, -10.0])


def test_rate_limit_bounds_the_change_per_cycle() -> None:
    step = LIM.spool_step_max
    v = nominal()
    v["u_prev"] = np.zeros(N)
    v["u"] = np.array([step, -step, step + 5.0, -(step + 5.0)])
    verdict = run(v)
    assert verdict.fault is Fault.NONE
    np.testing.assert_array_equal(verdict.u_safe, [step, -step, step, -step])


def test_shape_mismatch_is_rejected() -> None:
    v = nominal()
    v["p2"] = np.zeros(3)
    with pytest.raises(ValueError, match="shape"):
        run(v)


def test_limits_section_reads_units(tmp_path: Path) -> None:
    p = tmp_path / "node.toml"
    p.write_text(
        '[limits]\nstroke_min = "-1500 mm"\nstroke_max = "1.5 m"\nstroke_margin = "2 cm"\n'
        'velocity_max = "0.5 m/s"\npressure_max = "210 bar"\nspool_max = "50 %"\n'
        'spool_step_max = "2 percent"\noverrun_budget = 3\noverrun_window = "2 min"\n'
    )
    lim = load_node_config(p).limits
    assert (lim.stroke_min, lim.stroke_max) == (-1.5, 1.5)
    assert lim.stroke_margin == pytest.approx(0.02)
    assert lim.pressure_max == pytest.approx(21e6)
    assert (lim.spool_max, lim.spool_step_max, lim.overrun_budget) == (50.0, 2.0, 3)
    assert lim.overrun_window == 120.0


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ('stroke_min = "1 m"\nstroke_max = "1.05 m"', "limits.stroke_margin: soft limits"),
        ('spool_max = "120 %"', "limits.spool_max: must be <= 100 %"),
        ('velocity_max = "2 bar"', "limits.velocity_max: expected a value in m/s"),
        ("overrun_budget = -1", "limits.overrun_budget: must be >= 0"),
        ('overrun_window = "-1 s"', "limits.overrun_window"),
        ('overrun_window = "3 m"', "limits.overrun_window: expected a value in s"),
        ('overrun_window = "2e6 s"', "limits.overrun_window: must be 0 .since start. or 1 us"),
        ('overrun_window = "1e-300 s"', "limits.overrun_window: must be 0 .since start. or 1 us"),
        ('overrun_window = "100 ms"', "limits.overrun_window: 0.1 s holds 50 cycles at 500 Hz"),
    ],
)
def test_bad_limits_are_one_line_errors(tmp_path: Path, body: str, message: str) -> None:
    p = tmp_path / "node.toml"
    p.write_text(f"[limits]\n{body}\n")
    with pytest.raises(ConfigError, match=message) as err:
        load_node_config(p)
    assert "\n" not in str(err.value)


@pytest.mark.slow
def test_paper_scenario_passes_the_default_limits_with_margin() -> None:
    """Every cycle of the offline paper run at 500 Hz through `check`: no fault, no limiting."""
    rig = load_rig()
    r = simulate_paper(rig, duration_s=14.0, rate_hz=500.0, delay_samples=1)
    ydot = np.gradient(r.y, r.t)
    u_pct = r.u / rig.valve.spool_limit * 100.0
    prev = 0.0
    for k in range(r.t.size):
        s = slice(k, k + 1)
        verdict = check(LIM, (r.y[s], ydot[s], r.p1[s], r.p2[s]), u_pct[s], np.full(1, prev), 0, 0)
        assert verdict.fault is Fault.NONE, verdict.detail
        assert verdict.u_safe[0] == u_pct[k]  # neither limiter acts
        prev = u_pct[k]
    # ... with margin: at most 95 % of each limit's travel is used
    assert np.max(np.abs(r.y)) < HI - 0.05 * (HI - LO) / 2
    assert np.max(np.abs(ydot)) < 0.95 * LIM.velocity_max
    assert max(r.p1.max(), r.p2.max()) < 0.95 * LIM.pressure_max


def _as_lists(v: dict[str, np.ndarray]) -> dict[str, list[float]]:
    return {k: a.tolist() for k, a in v.items()}


def _verdict_cases() -> list[tuple[dict[str, np.ndarray], int]]:
    cases = [(nominal(), 0), (nominal(), LIM.overrun_budget + 1)]
    cases += [(with_value(key, 2, beyond), 0) for key, _, beyond, _ in LIMIT_CASES]
    cases += [(with_value(k, 1, np.nan), 0) for k in ("y", "ydot", "p1", "p2", "u", "u_prev")]
    sat = nominal()
    sat["u"] = np.array([150.0, -150.0, 30.0, -100.0])
    cases.append((sat, 0))
    return cases


@pytest.mark.parametrize(("v", "overruns"), _verdict_cases())
def test_lists_of_floats_get_the_verdict_of_arrays(v: dict[str, np.ndarray], overruns: int) -> None:
    # the controller node passes its measurements and commands as lists
    ref = run(v, overruns)
    got = run(_as_lists(v), overruns)  # type: ignore[arg-type]
    assert (got.fault, got.detail) == (ref.fault, ref.detail)
    assert got.u_safe == ref.u_safe and all(type(x) is float for x in got.u_safe)
    lists = _as_lists(v)
    tup = check(
        LIM,
        (tuple(lists["y"]), lists["ydot"], lists["p1"], lists["p2"]),
        tuple(lists["u"]),
        lists["u_prev"],
        overruns,
        1_250_000_000,
    )
    assert tup == ref


def test_integer_setpoints_come_back_as_floats() -> None:
    v = _as_lists(nominal())
    verdict = check(
        LIM, (v["y"], v["ydot"], v["p1"], v["p2"]), [50, -50, 20, 0], [49, -49, 20, 0], 0, 0
    )
    assert verdict.u_safe == (50.0, -50.0, 20.0, 0.0)
    assert all(type(x) is float for x in verdict.u_safe)


def test_a_list_of_another_length_is_rejected() -> None:
    v = _as_lists(nominal())
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        check(LIM, (v["y"], v["ydot"], v["p1"][:3], v["p2"]), v["u"], v["u_prev"], 0, 0)
    with pytest.raises(ValueError, match="shape"):
        check(LIM, (v["y"], v["ydot"], v["p1"], v["p2"]), np.zeros((4, 1)), v["u_prev"], 0, 0)


def _reference_check(
    lim: Limits, meas: tuple[list[float], ...], u: list[float], prev: list[float], overruns: int
) -> tuple[Fault, str, tuple[float, ...]]:
    """The checks one by one in the documented order, the limiters with min/max."""
    names = ("y", "ydot", "p1", "p2")
    for name, arr in zip(names, meas, strict=True):
        for i, v in enumerate(arr):
            if not math.isfinite(v):
                return Fault.INTERNAL, f"leg {i + 1}: non-finite measurement {name}", ()
    for name, arr in (("spool command", u), ("previous spool command", prev)):
        for i, v in enumerate(arr):
            if not math.isfinite(v):
                return Fault.INTERNAL, f"leg {i + 1}: non-finite {name}", ()
    if overruns > lim.overrun_budget:
        return Fault.CYCLE_OVERRUN, "", ()
    y, ydot, p1, p2 = meas
    for i, v in enumerate(y):
        if v < LO or v > HI:
            return Fault.STROKE_LIMIT, f"leg {i + 1}: stroke", ()
    for i, v in enumerate(ydot):
        if abs(v) > lim.velocity_max:
            return Fault.STROKE_LIMIT, f"leg {i + 1}: velocity", ()
    for name, arr in (("p1", p1), ("p2", p2)):
        for i, v in enumerate(arr):
            if v > lim.pressure_max or v < lim.pressure_min:
                return Fault.PRESSURE_LIMIT, f"leg {i + 1}: {name}", ()
    step, s_max = lim.spool_step_max, lim.spool_max
    out = tuple(
        min(max(min(max(ui, pi - step), pi + step), -s_max), s_max)
        for ui, pi in zip(u, prev, strict=True)
    )
    return Fault.NONE, "", out


def _near(*points: float) -> st.SearchStrategy[float]:
    """Values at, next to and between the limits, the special floats."""
    exact = st.sampled_from([*points, *(math.nextafter(p, -math.inf) for p in points)])
    beyond = st.sampled_from([math.nextafter(p, math.inf) for p in points])
    special = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308])
    lo, hi = min(points), max(points)
    return st.one_of(exact, beyond, special, st.floats(lo - 1.0, hi + 1.0))


# per input: values well inside its limits, and the limits a value may be put at or beyond
INPUTS = {
    "y": ((LO / 2, HI / 2), (LO, HI)),
    "ydot": ((-LIM.velocity_max / 2, LIM.velocity_max / 2), (-LIM.velocity_max, LIM.velocity_max)),
    "p1": ((0.0, LIM.pressure_max / 2), (LIM.pressure_min, LIM.pressure_max)),
    "p2": ((0.0, LIM.pressure_max / 2), (LIM.pressure_min, LIM.pressure_max)),
    "u": ((-LIM.spool_max, LIM.spool_max), (-LIM.spool_max, LIM.spool_max)),
    "u_prev": ((-LIM.spool_max, LIM.spool_max), (-LIM.spool_max, LIM.spool_max)),
}


@st.composite
def _cycles(draw: st.DrawFn) -> tuple[dict[str, list[float]], int]:
    """Nominal inputs of three legs with up to three values put at, next to or past a limit."""
    v = {
        k: draw(st.lists(st.floats(*inner), min_size=3, max_size=3))
        for k, (inner, _) in INPUTS.items()
    }
    for _ in range(draw(st.integers(0, 3))):
        key = draw(st.sampled_from(sorted(INPUTS)))
        v[key][draw(st.integers(0, 2))] = draw(_near(*INPUTS[key][1]))
    overruns = draw(st.sampled_from([0, LIM.overrun_budget, LIM.overrun_budget + 1]))
    return v, overruns


@settings(max_examples=400, deadline=None)
@given(cycle=_cycles())
def test_the_quick_all_is_well_path_agrees_with_the_checks_one_by_one(
    cycle: tuple[dict[str, list[float]], int],
) -> None:
    v, overruns = cycle
    meas = (v["y"], v["ydot"], v["p1"], v["p2"])
    got = check(LIM, meas, v["u"], v["u_prev"], overruns, 2_000_000)
    code, detail, u_safe = _reference_check(LIM, meas, v["u"], v["u_prev"], overruns)
    assert got.fault is code
    assert got.detail.startswith(detail) and (got.detail == "") == (code is Fault.NONE)
    if code is Fault.NONE:
        assert got.u_safe == u_safe
        # the same limiter, down to the sign of a zero
        assert [math.copysign(1.0, x) for x in got.u_safe] == [
            math.copysign(1.0, x) for x in u_safe
        ]
    else:
        assert got.u_safe == (0.0,) * 3


def test_the_limiters_keep_the_sign_of_a_zero_as_min_max_do() -> None:
    step = LIM.spool_step_max
    v = _as_lists(nominal())
    meas = (v["y"], v["ydot"], v["p1"], v["p2"])
    u, prev = [-0.0, 0.0, -0.0, 0.0], [step, -step, step, 0.0]
    want = tuple(
        min(max(min(max(a, b - step), b + step), -100.0), 100.0)
        for a, b in zip(u, prev, strict=True)
    )
    got = check(LIM, meas, u, prev, 0, 0).u_safe
    assert [math.copysign(1.0, x) for x in got] == [math.copysign(1.0, x) for x in want]
