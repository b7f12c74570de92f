"""``hil rig`` (hil/cli/rig_cmd.py): the parameters in force with their plausible ranges."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil.cli.main import main


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_table_shows_each_range(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "rig")
    assert code == 0
    rows = {line.split()[0]: line for line in out.splitlines()}
    assert "10 bar .. 1000 bar" in rows["fluid.supply_pressure"]
    assert "10 kg .. 100 t" in rows["cylinder.M_a"]
    assert all(" .. " in line for line in rows.values())


def test_json_carries_the_range(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "rig", "--json")
    rows = {r["key"]: r for r in json.loads(out)}
    assert code == 0
    assert rows["valve.spool_limit"]["plausible"] == ["0.05 mm", "50 mm"]
    assert rows["valve.spool_limit"]["value"] == pytest.approx(4e-3)


def test_value_outside_its_range_is_one_error_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p = tmp_path / "slip.toml"
    p.write_text('[fluid]\nsupply_pressure = "210 Pa"\n')
    code, out, err = _run(capsys, "rig", "--rig", str(p))
    assert (code, out) == (1, "")
    assert err == (
        "error: slip.toml.fluid.supply_pressure = 210 Pa is outside the plausible range "
        "10 bar .. 1000 bar (units: did you mean bar?)\n"
    )
