"""Tests of ``hil simulate`` and ``hil design`` (hil/cli/simulate_cmd.py, design_cmd.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hil.cli.main import build_parser, main


def test_simulate_writes_trace_summary_and_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sim"
    rc = main(
        ["simulate", "--scenario", "paper", "--duration", "2", "--rate", "200", "--out", str(out)]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "max |e| (mm)" in text and str(out) in text
    header = (out / "trace.csv").read_text().splitlines()[0]
    assert header.startswith("t [s],y_ref [m],y [m],e [m],u [m]")
    data = np.loadtxt(out / "trace.csv", delimiter=",", skiprows=1)
    assert data.shape == (401, 8)
    np.testing.assert_allclose(data[:, 1], 2 * np.sin(np.pi / 4 * data[:, 0]), atol=1e-8)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["parameters"]["rate_hz"] == 200.0
    assert summary["parameters"]["delay_samples"] == 1
    assert summary["gains"]["method"] == "discrete"
    assert len(summary["gains"]["K_b"]) == 3 and len(summary["gains"]["K_d"]) == 1
    w = summary["windows"][0]
    assert w["max_abs_error_m"] == pytest.approx(np.max(np.abs(data[:, 3])))
    assert summary["max_spool_m"] <= 4e-3
    for png in ("tracking.png", "error.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--scenario", "moon"], "unknown scenario 'moon'"),
        (["--duration", "-1"], "--duration: must be > 0"),
        (["--rate", "0"], "--rate: must be > 0"),
        (["--delay", "-2"], "--delay: must be 0..10 samples"),
    ],
)
def test_simulate_bad_arguments_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    rc = main(["simulate", *argv, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 1
    assert err.startswith("error: ") and needle in err and err.count("\n") == 1


def test_simulate_unwritable_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    rc = main(["simulate", "--duration", "1", "--out", str(blocker / "sub")])
    err = capsys.readouterr().err
    assert rc == 1 and err.startswith("error: --out: cannot write") and err.count("\n") == 1


def test_design_prints_paper_gains(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "--rate", "1000", "--delay", "1"]) == 0
    text = capsys.readouterr().out
    assert "K_T = [13.8003, 12.3432, 5.8895, 4.3163, -5.0999]" in text
    assert "discrete design at 1000 Hz" in text and "naive design" in text


def test_design_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "--rate", "500", "--delay", "0", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(
        rep["continuous"]["K_T"], [13.8003, 12.3432, 5.8895, 4.3163, -5.0999], atol=1e-4
    )
    assert rep["discrete"]["Ts_s"] == pytest.approx(2e-3)
    assert rep["discrete"]["max_abs_pole_z"] < 1
    assert len(rep["continuous"]["poles_rad_s"]) == 5


@pytest.mark.parametrize("argv", [["--rate", "0"], ["--delay", "-1"], ["--rate", "nan"]])
def test_design_bad_arguments(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    assert main(["design", *argv]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1


def test_design_models_the_rig_spool_by_default(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["design", "--json"]) == 0
    rig_rep = json.loads(capsys.readouterr().out)
    assert main(["design", "--json", "--spool", "ideal"]) == 0
    ideal_rep = json.loads(capsys.readouterr().out)
    # the shipped rig has a 100 Hz second-order spool: two actuator gains, one more slow pole
    assert len(rig_rep["discrete"]["K_a"]) == 2
    assert rig_rep["discrete"]["spool_model"][0] == pytest.approx(2 * np.pi * 100)
    assert ideal_rep["discrete"]["K_a"] == [] and ideal_rep["discrete"]["spool_model"] is None
    assert len(rig_rep["discrete"]["poles_z"]) == len(ideal_rep["discrete"]["poles_z"]) + 2


def _help(capsys: pytest.CaptureFixture[str], command: str) -> str:
    """``hil COMMAND --help``, its whitespace (argparse's line wrapping) folded to single spaces."""
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_simulate_help_names_the_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    # the README's table relies on these defaults: the help must show the ones parsing gives
    sim = build_parser().parse_args(["simulate", "--out", "x"])
    des = build_parser().parse_args(["design"])
    text = _help(capsys, "simulate")
    assert f"simulated time, s (default {sim.duration:g})" in text
    assert f"controller rate, Hz (default {sim.rate:g})" in text
    assert f"controller samples (default {sim.delay})" in text
    assert f"continuous gains sampled (default {sim.design})" in text
    assert f"(default {sim.valve_model})" in text
    # the two commands' --spool defaults differ, and each help says so
    assert sim.spool != des.spool
    assert f"(default {sim.spool}; `hil design --spool` defaults to {des.spool})" in text
    text = _help(capsys, "design")
    assert f"(default {des.spool}; `hil simulate --spool` defaults to {sim.spool})" in text
