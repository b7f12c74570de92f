"""``hil log dbc``: the DBC files a log carries, listed and extracted byte for byte."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import cantools
import pytest

from hil.can.database import shipped_files
from hil.cli.main import main
from hil.errors import LogFileError
from hil.logs.dbcs import attached_dbcs, extract_dbcs
from hil.logs.writer import LogWriter

from .conftest import SENSORS_DBC, VALVES_DBC, Sample


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    assert main(["run", "--duration", "0.1", "--bus", "virtual", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("node", ["controller", "emulator"])
def test_a_runs_dbcs_come_back_as_the_shipped_files(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], node: str
) -> None:
    out = tmp_path / "dbc"
    code, text, _ = _run(capsys, "log", "dbc", str(run_dir / f"{node}.mcap"), "--out", str(out))
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["sensors.dbc", "valves.dbc"]
    for bus in ("valves", "sensors"):
        (shipped,) = shipped_files(bus)
        assert shipped.name == f"rig_{bus}.dbc"
        got = out / f"{bus}.dbc"
        assert got.read_bytes() == shipped.read_bytes()
        assert f"wrote {got} ({got.stat().st_size} bytes, sha256 " in text
        assert hashlib.sha256(got.read_bytes()).hexdigest() in text
        db = cantools.database.load_file(str(got), database_format="dbc", strict=True)
        ref = cantools.database.load_file(str(shipped), database_format="dbc", strict=True)
        assert isinstance(db, cantools.database.can.Database)
        assert isinstance(ref, cantools.database.can.Database)
        assert [m.name for m in db.messages] == [m.name for m in ref.messages]
        assert len(db.messages) > 0


def test_list_without_out(sample: Sample, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "log", "dbc", str(sample.path), "--json")
    assert code == 0
    rows = json.loads(out)["dbcs"]
    expected = [("valves", VALVES_DBC), ("sensors", SENSORS_DBC)]
    assert [(r["bus"], r["name"], r["file"]) for r in rows] == [
        (bus, f"dbc/{bus}/{path.name}", f"{bus}.dbc") for bus, path in expected
    ]
    for r, (_bus, path) in zip(rows, expected, strict=True):
        assert r["size"] == path.stat().st_size
        assert r["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    code, out, _ = _run(capsys, "log", "dbc", str(sample.path))
    lines = out.strip().splitlines()
    assert code == 0 and lines[0].split() == ["bus", "name", "bytes", "sha256"]
    assert lines[1].split() == [
        "valves",
        "dbc/valves/valves.dbc",
        str(VALVES_DBC.stat().st_size),
        hashlib.sha256(VALVES_DBC.read_bytes()).hexdigest(),
    ]


def test_existing_files_are_kept_unless_force(
    sample: Sample, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "dbc"
    out.mkdir()
    (out / "sensors.dbc").write_text("mine")
    argv = ["log", "dbc", str(sample.path), "--out", str(out)]
    code, _, err = _run(capsys, *argv)
    assert code == 1 and err.count("\n") == 1
    assert "sensors.dbc exists; give --force" in err
    assert (out / "sensors.dbc").read_text() == "mine"
    assert not (out / "valves.dbc").exists()  # nothing written when one target exists
    code, _, _ = _run(capsys, *argv, "--force")
    assert code == 0
    assert (out / "sensors.dbc").read_bytes() == SENSORS_DBC.read_bytes()
    assert (out / "valves.dbc").read_bytes() == VALVES_DBC.read_bytes()


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        ([], "no DBC attached to the log"),
        (["--out", "{tmp}/d"], "no DBC attached to the log"),
        (["--force"], "--force: only with --out"),
        (["--out", ""], "--out: empty path"),
    ],
)
def test_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], says: str
) -> None:
    path = tmp_path / "nodbc.mcap"
    with LogWriter(path) as w:
        w.log_frame("valves", 1, 0x100, bytes(4))
        w.add_attachment("rig.toml", b"[fluid]\n", "text/x-toml")
    args = [a.format(tmp=tmp_path) for a in extra]
    code, _, err = _run(capsys, "log", "dbc", str(path), *args)
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0]
    assert not (tmp_path / "d").exists()


def test_file_names_of_several_and_of_bus_less_dbcs(tmp_path: Path) -> None:
    v, s = VALVES_DBC.read_bytes(), SENSORS_DBC.read_bytes()
    dbcs = attached_dbcs(
        [
            ("dbc/valves/a.dbc", "application/x-dbc", v),
            ("dbc/valves/b.dbc", "application/x-dbc", s),
            ("dbc/common.dbc", "application/x-dbc", s),
            ("rig.toml", "application/toml", b"x"),
        ]
    )
    assert [(d.bus, d.file) for d in dbcs] == [
        ("valves", "valves-a.dbc"),
        ("valves", "valves-b.dbc"),
        (None, "common.dbc"),
    ]
    paths = extract_dbcs(dbcs, tmp_path / "new" / "dir")
    assert [p.read_bytes() for p in paths] == [v, s, s]
    with pytest.raises(LogFileError, match=r"would both be extracted as sensors\.dbc"):
        attached_dbcs([("dbc/sensors.dbc", "application/x-dbc", s), ("dbc/sensors/x.dbc", "", s)])
    with pytest.raises(LogFileError, match="no DBC attached"):
        extract_dbcs([], tmp_path)


def test_log_help_lists_the_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["log", "--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert "dbc" in out.split("log commands:")[1] and "list the DBC files a log carries" in out
