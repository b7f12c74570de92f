"""Tests of hil.config: shipped rig values, overrides, plausible ranges and one-line errors
naming the key."""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.config import RigParams, default_rig_data, describe, load_rig
from hil.errors import ConfigError
from hil.units import load_dataclass, merge, plausible_range, plausible_si


def test_shipped_rig_has_paper_values() -> None:
    rig = load_rig()
    assert pytest.approx(6.362e-3) == rig.cylinder.A6
    assert rig.fluid.bulk_modulus == pytest.approx(750e6)
    assert rig.fluid.supply_pressure == pytest.approx(21e6)
    assert rig.valve.spool_limit == pytest.approx(4e-3)
    assert rig.m0 == pytest.approx(3.244 / 6.362)
    assert rig.n0 == pytest.approx(0.5)


def test_assumptions_are_marked() -> None:
    sources = {key: src for key, _, _, _, src, _ in describe(load_rig())}
    for key in ("cylinder.M_a", "fluid.supply_pressure", "valve.spool_limit"):
        assert sources[key].startswith("assumption")
    assert sources["cylinder.A6"].startswith("paper")


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "my_rig.toml"
    p.write_text(text)
    return p


def test_override_with_other_unit(tmp_path: Path) -> None:
    rig = load_rig(_write(tmp_path, '[fluid]\nsupply_pressure = "160 bar"\n'))
    assert rig.fluid.supply_pressure == pytest.approx(16e6)
    assert pytest.approx(6.362e-3) == rig.cylinder.A6  # untouched keys keep shipped values


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('[fluid]\nsupply_pressure = "0 Pa"\n', "supply_pressure"),
        ('[fluid]\nsupply_pressure = "-3 MPa"\n', "supply_pressure"),
        ('[cylinder]\nV01 = "-1e-3 m^3"\n', "V01"),
        ('[cylinder]\nV01 = "3 m"\n', "V01"),
        ("[cylinder]\nfoo = 1\n", "foo"),
        ("bogus = 3\n", "bogus"),
        ('[valve]\nspool_model = "third"\n', "spool_model"),
        ('[cylinder]\nA6 = "lots"\n', "A6"),
        ("[cylinder\n", "TOML"),
        (
            "[fluid]\nsupply_pressure = 1" + "0" * 400 + "\n",
            "supply_pressure: value must be finite",
        ),
    ],
)
def test_bad_files_name_the_key(tmp_path: Path, text: str, needle: str) -> None:
    with pytest.raises(ConfigError) as exc:
        load_rig(_write(tmp_path, text))
    message = str(exc.value)
    assert needle in message
    assert "\n" not in message


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_rig(tmp_path / "nope.toml")


# -- plausible ranges ----------------------------------------------------------------------


def _quantity_fields() -> list[tuple[str, dataclasses.Field[Any]]]:
    """``(section.name, field)`` of every quantity of `RigParams`, from the classes themselves."""
    out: list[tuple[str, dataclasses.Field[Any]]] = []
    for section, cls in typing.get_type_hints(RigParams).items():
        if dataclasses.is_dataclass(cls):
            out.extend(
                (f"{section}.{f.name}", f) for f in dataclasses.fields(cls) if "unit" in f.metadata
            )
    return out


FIELDS = _quantity_fields()
RANGES = {
    key: plausible_si(plausible_range(f), f.metadata["unit"])
    for key, f in FIELDS
    if plausible_range(f)
}


def test_every_quantity_of_the_rig_declares_a_plausible_range() -> None:
    """A new quantity cannot forget its range: each has one, it reads in the field's unit,
    low < high, and the shipped value lies inside it."""
    assert len(FIELDS) >= 30  # the walk found the sections' fields
    shipped = {key: value for key, _, value, *_ in describe(load_rig())}
    for key, f in FIELDS:
        assert plausible_range(f) is not None, f"{key}: no plausible range"
        lo, hi = RANGES[key]
        assert lo < hi, key
        assert lo <= shipped[key] <= hi, key


def _companions(key: str, value: float) -> dict[str, dict[str, float]]:
    """Other values a cross-field rule needs for ``key = value``: area ratio A7/A6 = 1."""
    if key in ("cylinder.A6", "cylinder.A7"):
        return {"cylinder": {"A6": value, "A7": value}}
    return {}


@pytest.mark.parametrize("key", sorted(RANGES))
def test_range_accepts_just_inside_and_rejects_just_outside(key: str) -> None:
    lo, hi = RANGES[key]
    section, name = key.split(".")
    f = dict(FIELDS)[key]
    unit, text = f.metadata["unit"], f.metadata["plausible"]
    for inside in (lo * (1 + 1e-6) if lo else 0.0, hi * (1 - 1e-6)):
        data = merge(default_rig_data(), merge({section: {name: inside}}, _companions(key, inside)))
        rig = load_dataclass(RigParams, data, "my_rig.toml")
        assert getattr(getattr(rig, section), name) == pytest.approx(inside)
    # beyond a bound the field's own check already rejects (C_d <= 1, >= 0) that check speaks
    outside = [v for v in (hi * 1.01, lo * 0.99) if v != 0 and f.metadata["check"](v)]
    assert outside, key
    for value in outside:
        raw = f"{value!r} {unit}".strip()
        with pytest.raises(ConfigError) as exc:
            load_dataclass(
                RigParams, merge(default_rig_data(), {section: {name: raw}}), "my_rig.toml"
            )
        message = str(exc.value)
        expected = (
            f"my_rig.toml.{key} = {raw} is outside the plausible range {text[0]} .. {text[1]}"
        )
        assert message.startswith(expected), message
        assert "\n" not in message


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            '[fluid]\nsupply_pressure = "210 Pa"\n',
            "my_rig.toml.fluid.supply_pressure = 210 Pa is outside the plausible range "
            "10 bar .. 1000 bar (units: did you mean bar?)",
        ),
        (
            '[cylinder]\nM_a = "1000 g"\n',
            "my_rig.toml.cylinder.M_a = 1000 g is outside the plausible range 10 kg .. 100 t "
            "(units: did you mean kg?)",
        ),
        (
            '[valve]\nspool_limit = "4 m"\n',
            "my_rig.toml.valve.spool_limit = 4 m is outside the plausible range 0.05 mm .. 50 mm "
            "(units: did you mean mm?)",
        ),
        (
            '[fluid]\nbulk_modulus = "1.4 MPa"\n',
            "my_rig.toml.fluid.bulk_modulus = 1.4 MPa is outside the plausible range "
            "10 MPa .. 10 GPa (units: did you mean GPa?)",
        ),
        (
            "[geometry]\nh = 4700\n",
            "my_rig.toml.geometry.h = 4700 m is outside the plausible range 10 cm .. 50 m "
            "(units: a bare number is in m; did you mean mm?)",
        ),
        (
            "[valve]\ndischarge_coefficient = 0.01\n",
            "my_rig.toml.valve.discharge_coefficient = 0.01 is outside the plausible range "
            "0.1 .. 1",
        ),
    ],
)
def test_unit_slips_are_one_line_errors_with_a_hint(
    tmp_path: Path, text: str, expected: str
) -> None:
    with pytest.raises(ConfigError) as exc:
        load_rig(_write(tmp_path, text))
    assert str(exc.value) == expected


def test_the_written_value_is_checked_in_any_unit(tmp_path: Path) -> None:
    """The range is on the SI value: "2100 mm" is as good as "2.1 m", "1.2 t" as "1200 kg"."""
    rig = load_rig(_write(tmp_path, '[geometry]\nl1 = "2400 mm"\n[cylinder]\nM_a = "1.2 t"\n'))
    assert (rig.geometry.l1, rig.cylinder.M_a) == (pytest.approx(2.4), pytest.approx(1200.0))


@st.composite
def _field_and_log_factor(draw: st.DrawFn) -> tuple[str, float]:
    key = draw(st.sampled_from(sorted(RANGES)))
    return key, draw(st.floats(min_value=0.0, max_value=1.0))


@settings(max_examples=60, deadline=None)
@given(_field_and_log_factor())
def test_any_value_inside_a_range_loads(case: tuple[str, float]) -> None:
    """Log-uniform over each range (linear from 0 for ranges that start at 0)."""
    key, f = case
    lo, hi = RANGES[key]
    value = lo + f * (hi - lo) if lo == 0 else math.exp(math.log(lo) + f * math.log(hi / lo))
    value = min(max(value, lo), hi)
    section, name = key.split(".")
    data = merge(default_rig_data(), merge(_companions(key, value), {section: {name: value}}))
    rig = load_dataclass(RigParams, data, "rig")
    assert getattr(getattr(rig, section), name) == pytest.approx(value)
