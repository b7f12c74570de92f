"""export --asc/--blf: python-can's own readers get every bus back on its own channel."""

from __future__ import annotations

import json
from collections import Counter
from datetime import datetime
from pathlib import Path

import can
import pytest

from hil.cli.main import main
from hil.errors import LogFileError
from hil.logs.export import (
    VectorFormat,
    bus_order,
    channel_map,
    export_vector,
    parse_channel_args,
)
from hil.logs.reader import open_log
from hil.logs.writer import LogWriter

from .conftest import Sample

#: Resolution of the formats' times [s]: ASC prints microseconds, BLF counts nanoseconds.
RESOLUTION_S = {"asc": 0.6e-6, "blf": 2e-9}


def _read(fmt: str, path: Path) -> list[can.Message]:
    reader = can.ASCReader(str(path)) if fmt == "asc" else can.BLFReader(str(path))
    return list(reader)


def _channel(msg: can.Message) -> int:
    """The file's channel number of a frame python-can read back (its readers give N - 1)."""
    assert isinstance(msg.channel, int)
    return msg.channel + 1


def _mixed_log(path: Path, with_table: bool) -> Path:
    """Two buses, every kind of frame: tx/rx, extended, FD with BRS, remote, error."""
    with LogWriter(path) as w:
        if with_table:
            table = {"buses": {"valves": {"channel": "vcan0"}, "sensors": {"channel": "vcan1"}}}
            w.add_metadata("config", {"node_config": json.dumps(table)})
        w.log_frame("sensors", 1_000_001_000, 0x200, bytes([1, 2, 3]))
        w.log_frame("valves", 1_000_002_000, 0x100, bytes([9]), rx=False)
        w.log_frame("valves", 1_000_003_000, 0x1ABCDEF, bytes(range(8)), extended=True)
        w.log_frame("sensors", 1_000_004_000, 0x201, bytes(range(12)), fd=True, brs=True)
        w.log_frame("sensors", 1_000_005_000, 0x202, b"", remote=True, dlc=3, rx=False)
        w.log_frame("valves", 1_000_006_000, 0x0, b"", error=True)
        w.log_frame("sensors", 1_000_007_123, 0x203, bytes([7, 7]), rx=False)
    return path


@pytest.mark.parametrize("fmt", ["asc", "blf"])
def test_round_trip_keeps_buses_apart(sample: Sample, tmp_path: Path, fmt: VectorFormat) -> None:
    out = tmp_path / f"sample.{fmt}"
    with open_log(sample.path) as log:
        channels = channel_map(bus_order(log))
        result = export_vector(log, out, fmt, channels=channels)
        recorded = list(log.frames())
    # no bus table in the sample: sorted names
    assert channels == {"sensors": 1, "valves": 2}
    back = _read(fmt, out)
    assert len(back) == len(recorded) == result.total
    per_channel = Counter(_channel(m) for m in back)
    per_bus = Counter(b for b, _ in recorded)
    assert len(per_channel) == 2  # both buses on one channel fails here
    assert per_channel == {channels[b]: n for b, n in per_bus.items()}
    assert result.frames == dict(per_bus)
    # the same frames, in the same order, each on its bus's channel
    for (bus, rec), got in zip(recorded, back, strict=True):
        assert _channel(got) == channels[bus]
        assert got.arbitration_id == rec.arbitration_id
        assert bytes(got.data) == bytes(rec.data)
        assert got.is_rx == rec.is_rx
        assert got.timestamp == pytest.approx(rec.timestamp, abs=RESOLUTION_S[fmt])
    assert Counter(m.is_rx for m in back) == Counter(m.is_rx for _, m in recorded)
    assert any(not m.is_rx for m in back) and any(m.is_rx for m in back)


@pytest.mark.parametrize("fmt", ["asc", "blf"])
def test_every_kind_of_frame_and_the_bus_table_order(tmp_path: Path, fmt: VectorFormat) -> None:
    path = _mixed_log(tmp_path / "mixed.mcap", with_table=True)
    out = tmp_path / f"mixed.{fmt}"
    with open_log(path) as log:
        channels = channel_map(bus_order(log))
        assert channels == {"valves": 1, "sensors": 2}  # the run's bus table, not sorted
        export_vector(log, out, fmt, channels=channels)
        recorded = list(log.frames())
    back = _read(fmt, out)
    assert len(back) == len(recorded) == 7
    for (bus, rec), got in zip(recorded, back, strict=True):
        assert _channel(got) == channels[bus]
        assert got.is_error_frame == rec.is_error_frame
        assert got.timestamp == pytest.approx(rec.timestamp, abs=RESOLUTION_S[fmt])
        if rec.is_error_frame:
            continue  # python-can's writers keep neither direction nor (ASC) the id
        assert got.arbitration_id == rec.arbitration_id
        assert got.is_extended_id == rec.is_extended_id
        assert got.is_rx == rec.is_rx
        assert got.is_fd == rec.is_fd and got.bitrate_switch == rec.bitrate_switch
        assert got.is_remote_frame == rec.is_remote_frame
        assert got.dlc == rec.dlc
        if not rec.is_remote_frame:
            assert bytes(got.data) == bytes(rec.data)


#: A run's wall-clock anchor: 2026-12-15T08:01:33.783456789Z (a sub-ms part the header drops).
OPENED_UNIX_NS = 1_797_321_693_783_456_789


def _anchored_log(path: Path, opened: str) -> Path:
    with LogWriter(path) as w:
        w.add_metadata("run", {"node": "controller", "opened_unix_ns": opened})
        w.log_frame("valves", 2_000_001_000, 0x100, bytes([9]), rx=False)
        w.log_frame("sensors", 3_500_000_123, 0x200, bytes([1, 2]))
    return path


@pytest.mark.parametrize("fmt", ["asc", "blf"])
def test_header_dates_t0_at_the_run_start(tmp_path: Path, fmt: VectorFormat) -> None:
    path = _anchored_log(tmp_path / "run.mcap", str(OPENED_UNIX_NS))
    out = tmp_path / f"run.{fmt}"
    with open_log(path) as log:
        result = export_vector(log, out, fmt, channels=channel_map(bus_order(log)))
        recorded = [m for _, m in log.frames()]
    start_s = 1_797_321_693.783  # to the ms
    assert result.start_unix_ms == 1_797_321_693_783
    assert result.as_dict()["start_utc"] == "2026-12-15T08:01:33.783Z"
    if fmt == "asc":
        head = out.read_text().splitlines()[:4]
        # python-can writes (and reads) the local time; the text is TZ-free
        local = datetime.fromtimestamp(start_s).strftime("%a %b %d %H:%M:%S.783 %Y")
        assert head[0] == f"date {local}", head
        assert head[3] == f"Begin Triggerblock {local}", head
        # times in the file stay the log's, to the us
        assert " 2.000001 2 " in out.read_text() and " 3.500000 1 " in out.read_text()
        back = list(can.ASCReader(str(out), relative_timestamp=False))
    else:
        reader = can.BLFReader(str(out))
        assert reader.start_timestamp == pytest.approx(start_s, abs=1e-6)
        assert reader.stop_timestamp == pytest.approx(start_s + 3.500000123, abs=1e-3)
        back = list(reader)
    assert len(back) == 2
    for rec, got in zip(recorded, back, strict=True):
        assert got.timestamp == pytest.approx(start_s + rec.timestamp, abs=1e-6)


@pytest.mark.parametrize("opened", ["", "12", "x1797321693783456789", "9" * 40, "\u0661" * 19])
def test_no_or_implausible_anchor_keeps_times_from_zero(tmp_path: Path, opened: str) -> None:
    path = _anchored_log(tmp_path / "run.mcap", opened)
    with open_log(path) as log:
        assert log.opened_unix_ns() is None
        result = export_vector(
            log, tmp_path / "run.blf", "blf", channels={"valves": 1, "sensors": 2}
        )
    assert result.start_unix_ms is None and result.as_dict()["start_utc"] is None
    back = list(can.BLFReader(str(tmp_path / "run.blf")))
    assert [m.timestamp for m in back] == pytest.approx([2.000001, 3.500000123], abs=2e-9)


def test_channel_numbers_given_bus_filter_and_one_line_errors(tmp_path: Path) -> None:
    assert parse_channel_args(["sensors=1"]) == {"sensors": 1}
    assert parse_channel_args(["sensors=007", "valves=255"]) == {"sensors": 7, "valves": 255}
    # given numbers are kept, the others are numbered around them
    assert channel_map(["valves", "sensors"], {"valves": 2}) == {"valves": 2, "sensors": 1}
    assert channel_map(["a", "b", "c"], {"c": 1}) == {"a": 2, "b": 3, "c": 1}
    for bad, says in [
        ("valves", "expected BUS=N"),
        ("=3", "expected BUS=N"),
        ("valves=0", "1..255"),
        ("valves=256", "1..255"),
        ("valves=x", "1..255"),
        # int() takes these: a space, a sign, an underscore, another script's digit
        ("valves= 2", "1..255"),
        ("valves=2 ", "1..255"),
        ("valves=+2", "1..255"),
        ("valves=1_0", "1..255"),
        ("valves=\u0663", "1..255"),  # ARABIC-INDIC DIGIT THREE
        ("valves=\uff12", "1..255"),  # FULLWIDTH DIGIT TWO
        ("valves=" + "1" * 5000, "1..255"),  # int() refuses over 4300 digits: a traceback
    ]:
        with pytest.raises(LogFileError, match=says) as err:
            parse_channel_args([bad])
        assert len(str(err.value)) < 200
    with pytest.raises(LogFileError, match="channel 4 is already bus a's"):
        parse_channel_args(["a=4", "b=4"])
    with pytest.raises(LogFileError, match="bus a given twice"):
        parse_channel_args(["a=4", "a=5"])
    with pytest.raises(LogFileError, match="no bus x in the log"):
        channel_map(["a"], {"x": 1})

    path = _mixed_log(tmp_path / "mixed.mcap", with_table=False)
    out = tmp_path / "valves.blf"
    with open_log(path) as log:
        channels = channel_map(bus_order(log), {"valves": 7})
        result = export_vector(log, out, "blf", channels=channels, buses=["valves"])
    assert result.channels == {"valves": 7} and result.total == 3
    assert {_channel(m) for m in _read("blf", out)} == {7}


@pytest.mark.parametrize("fmt", ["asc", "blf"])
def test_cli_prints_the_mapping(
    sample: Sample, tmp_path: Path, capsys: pytest.CaptureFixture[str], fmt: str
) -> None:
    out = tmp_path / f"x.{fmt}"
    assert main(["log", "export", str(sample.path), f"--{fmt}", str(out)]) == 0
    text = capsys.readouterr().out
    assert "sensors -> channel 1" in text and "valves -> channel 2" in text
    argv = ["log", "export", str(sample.path), f"--{fmt}", str(out), "--json"]
    assert main([*argv, "--channel", "valves=1", "--bus", "valves"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["channels"] == {"valves": 1} and figures["format"] == fmt
    assert figures["frames"]["valves"] == figures["total"] == len(_read(fmt, out)) > 0


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        (["--asc", "{tmp}/x.asc", "--channel", "nope=1"], "--channel: no frames of bus nope"),
        (["--asc", "{tmp}/x.asc", "--channel", "valves"], "--channel valves: expected BUS=N"),
        (["--blf", "{tmp}/x.blf", "--channel", "valves=1", "--channel", "sensors=1"], "already"),
        (["--blf", "{tmp}/x.blf", "--channel", "valves=300"], "1..255"),
        (["--blf", "{tmp}/x.blf", "--bus", "nope"], "--bus: no frames of bus nope"),
        (["--asc", "{tmp}/x.asc", "--channel", "valves=\u0663"], "N must be an integer 1..255"),
        (
            ["--blf", "{tmp}/x.blf", "--bus", "valves", "--channel", "sensors=3"],
            "--channel sensors=3: bus sensors is not exported (--bus valves)",
        ),
        (["--candump", "{tmp}/x.log", "--channel", "valves=1"], "--channel: only for --asc"),
        (["--asc", "{log}"], "--asc: "),
        (["--blf", "{log}"], "--blf: "),
    ],
)
def test_cli_errors_are_one_line(
    sample: Sample,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    extra: list[str],
    says: str,
) -> None:
    import shutil

    log = tmp_path / "run.mcap"
    shutil.copy(sample.path, log)
    before = log.read_bytes()
    args = [a.format(tmp=tmp_path, log=log) for a in extra]
    assert main(["log", "export", str(log), *args]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and says in err[0]
    assert log.read_bytes() == before
    assert not (tmp_path / "x.asc").exists() and not (tmp_path / "x.blf").exists()
