"""``hil log ...`` end to end: --json figures, exit codes, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hil.cli.main import main
from hil.logs.schemas import CONTROLLER_STATE_SCHEMA, CONTROLLER_STATE_TOPIC
from hil.logs.writer import LogWriter

from .conftest import SENSORS_DBC, VALVES_DBC, Sample


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_info_json(sample: Sample, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(capsys, "log", "info", str(sample.path), "--json", "--after", "1")
    assert code == 0 and err == ""
    d = json.loads(out)
    assert d["duration_s"] == pytest.approx(2.0) and d["tracking"][0]["samples"] == 1001


def test_info_progress_goes_to_stderr(sample: Sample, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(capsys, "log", "info", str(sample.path), "--progress")
    assert code == 0 and "tracking error" in out and "info:" in err and "100.0%" in err


def test_decode_to_file_and_compare(
    sample: Sample, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_file = tmp_path / "d.jsonl"
    code, out, _ = _run(capsys, "log", "decode", str(sample.path), "--out", str(out_file), "--json")
    assert code == 0
    assert json.loads(out)["messages"]["LEG_SENSORS"] == len(sample.sensors)
    lines = out_file.read_text().splitlines()
    assert json.loads(lines[0])["message"] in {"VALVE_CMD", "LEG_SENSORS", "VALVE_STATUS"}
    code, out, _ = _run(capsys, "log", "decode", str(sample.path), "--compare")
    assert code == 0 and "OK" in out
    code, out, _ = _run(
        capsys, "log", "decode", str(sample.path), "--dbc", f"sensors={SENSORS_DBC}"
    )
    names = {json.loads(x)["message"] for x in out.splitlines()}
    assert code == 0 and {"LEG_SENSORS", "VALVE_CMD"} <= names  # valves keep their DBC


def test_export_plot_recover(
    sample: Sample, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, _ = _run(
        capsys, "log", "export", str(sample.path), "--csv", str(tmp_path / "c"), "--json"
    )
    assert code == 0 and json.loads(out)["files"]["controller_state.csv"] == sample.n_state
    dump = tmp_path / "d.log"
    code, out, _ = _run(capsys, "log", "export", str(sample.path), "--candump", str(dump))
    assert code == 0 and dump.read_text().startswith("(5.000000) valves 100#")
    cut = tmp_path / "cut.mcap"
    data = sample.path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    code, out, _ = _run(capsys, "log", "recover", str(cut), str(tmp_path / "r.mcap"), "--json")
    rep = json.loads(out)
    assert code == 0 and rep["complete"] is False and rep["messages"] > 0
    code, out, _ = _run(capsys, "log", "info", str(tmp_path / "r.mcap"))
    assert code == 0


def test_plot_one_leg(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "one.mcap"
    with LogWriter(path) as w:
        cid = w.register_json_topic(CONTROLLER_STATE_TOPIC, CONTROLLER_STATE_SCHEMA)
        for k in range(20):
            w.log(cid, k * 1_000_000, {"t": k / 1e3, "y_ref": [0.0], "y": [0.1], "u": [0.0]})
    code, out, _ = _run(capsys, "log", "plot", str(path), "--out", str(tmp_path / "p"), "--json")
    names = sorted(Path(f).name for f in json.loads(out)["files"])
    assert code == 0
    assert names == ["error_leg1.png", "loop_timing.png", "spool.png", "tracking_leg1.png"]


def test_replay_on_virtual(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "r.mcap"
    with LogWriter(path) as w:
        for i in range(10):
            w.log_frame("valves", i * 100_000, 0x10 + i, bytes([i]))
    code, out, _ = _run(
        capsys,
        "log",
        "replay",
        str(path),
        "--bus",
        "x",
        "--interface",
        "virtual",
        "--speed",
        "10",
        "--json",
    )
    assert code == 0 and json.loads(out)["sent"] == 10


@pytest.mark.parametrize("cmd", ["info", "decode", "plot", "recover", "export"])
def test_bad_files_are_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], cmd: str
) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\x01" * 30)
    extra = {
        "plot": ["--out", str(tmp_path)],
        "recover": [str(tmp_path / "o.mcap")],
        "export": ["--csv", str(tmp_path)],
    }.get(cmd, [])
    code, _out, err = _run(capsys, "log", cmd, str(bad), *extra)
    assert code == 1
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err


def test_compare_mismatch_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "m.mcap"
    with LogWriter(path) as w:
        w.add_dbc(SENSORS_DBC, "sensors")
        w.log_frame("sensors", 5, 0x200, bytes(6))
        w.log_decoded("LEG_SENSORS", 5, {"Position": 1.0, "P1": 0.0, "P2": 0.0})
    code, out, _ = _run(capsys, "log", "decode", str(path), "--compare")
    assert code == 1 and "MISMATCH" in out


@pytest.mark.parametrize(
    "argv",
    [
        ["export", "--candump", "{log}", "{log}"],
        ["export", "--candump", "{link}", "{log}"],
        ["decode", "--out", "{log}", "{log}"],
        ["export", "--csv", "", "{log}"],
    ],
)
def test_an_output_that_is_the_input_log_is_refused_before_it_is_touched(
    sample: Sample, tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    import shutil

    log = tmp_path / "run.mcap"
    shutil.copy(sample.path, log)
    (tmp_path / "link.mcap").symlink_to(log)
    before = log.read_bytes()
    args = [a.format(log=log, link=tmp_path / "link.mcap") for a in argv]
    assert main(["log", *args]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --")
    assert log.read_bytes() == before


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["info", "--after", "nan"], "--after: must be a finite time >= 0 s"),
        (["info", "--after", "-1"], "--after: must be a finite time >= 0 s"),
        (["replay", "--speed", "1e-300", "--interface", "virtual", "--bus", "x"], "--speed"),
    ],
)
def test_bad_numbers_are_one_line_errors(
    sample: Sample, capsys: pytest.CaptureFixture[str], argv: list[str], says: str
) -> None:
    with pytest.raises(SystemExit) as done:
        main(["log", *argv, str(sample.path)])
    assert done.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0]


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["replay", "--interface", "virtual", "--bus", "x", "--source", "nope"], "--source: no"),
        (["export", "--candump", "{tmp}/x.log", "--bus", "nope"], "--bus: no frames of bus nope"),
    ],
)
def test_a_bus_the_log_does_not_have_is_an_error(
    sample: Sample, tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], says: str
) -> None:
    """It said 'sent 0 frames' / 'wrote 0 frames' and exit 0."""
    args = [a.format(tmp=tmp_path) for a in argv]
    assert main(["log", *args, str(sample.path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0]


def test_check_controller_of_an_emulator_log_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It printed a FAIL with 12590 'mismatches'."""
    assert main(["run", "--duration", "0.1", "--bus", "virtual", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    assert main(["log", "check-controller", str(tmp_path / "emulator.mcap")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a log of the emulator node" in err[0]


def test_dbc_for_one_bus_keeps_the_other_buses_attached_dbc(
    sample: Sample, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--dbc valves=X replaced every attached DBC: the sensors' frames were silently not
    decoded (half the lines) and 'decode errors: 0' still printed."""

    def decoded(*extra: str) -> list[str]:
        out = tmp_path / "d.jsonl"
        assert main(["log", "decode", str(sample.path), "--out", str(out), *extra]) == 0
        capsys.readouterr()
        return out.read_text().splitlines()

    default = decoded()
    assert decoded("--dbc", f"valves={VALVES_DBC}") == default
    only_valves = decoded("--dbc", str(VALVES_DBC))  # no BUS=: this DBC for every bus
    assert len(only_valves) < len(default)
    assert main(["log", "decode", str(sample.path), "--dbc", f"nosuch={VALVES_DBC}"]) == 1
    assert "the log has no bus 'nosuch'" in capsys.readouterr().err
    csv = ["log", "export", "--csv", str(tmp_path / "c"), "--dbc", f"valves={VALVES_DBC}"]
    assert main([*csv, str(sample.path)]) == 1
    assert "--dbc: this log has decoded topics, which export --csv writes" in (
        capsys.readouterr().err
    )


def test_export_csv_decodes_raw_frames_with_dbc(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A log of raw frames only (python-can's MCAP writer, no DBC attached): `--dbc` was
    refused with --csv too, though the help lists it; it decodes the frames."""
    from hil.can.database import load_bus
    from hil.can.packer import Packer
    from hil.logs.writer import LogWriter

    packer = Packer(load_bus("valves"))
    path = tmp_path / "raw.mcap"
    with LogWriter(path) as w:
        for k in range(5):
            msg = packer.pack("VALVE_CMD_1", {"SpoolSetpoint": k, "Enable": 1, "Mode": 1}, 0)
            w.log_frame("valves", k * 2_000_000, msg.arbitration_id, bytes(msg.data), rx=False)
    out = tmp_path / "csv"
    assert main(["log", "export", str(path), "--csv", str(out)]) == 1
    assert "no JSON topic" in capsys.readouterr().err
    shipped = Path(__file__).parents[3] / "dbc" / "rig_valves.dbc"
    assert main(["log", "export", str(path), "--csv", str(out), "--dbc", f"valves={shipped}"]) == 0
    capsys.readouterr()
    rows = (out / "decoded_VALVE_CMD_1.csv").read_text().splitlines()
    assert len(rows) == 6 and rows[0].startswith("t_ns,")


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["export", "--csv", "{tmp}/csv", "--bus", "valves"], "--bus: export --csv writes every"),
        (["decode", "--compare", "--out", "{tmp}/x.jsonl"], "--out: --compare writes no JSON"),
    ],
)
def test_options_the_command_would_ignore_are_refused(
    sample: Sample, tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], says: str
) -> None:
    """Both exited 0: --csv exported every topic whatever --bus said; --compare never wrote
    the --out file."""
    args = [a.format(tmp=tmp_path) for a in argv]
    assert main(["log", *args, str(sample.path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0]
    assert not (tmp_path / "csv").exists() and not (tmp_path / "x.jsonl").exists()
