"""replay: each recorded bus to its own channel, one direction, one schedule across buses."""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import can
import pytest

from hil.cli.main import main
from hil.errors import LogFileError
from hil.logs.reader import open_log
from hil.logs.replay import Direction, open_buses, parse_bus_args, replay_buses
from hil.logs.writer import LogWriter

from .conftest import Sample

#: (bus, t_ns, id, tx) of the test log, in log order: the buses interleave.
FRAMES = [
    ("valves", 1_000_000, 0x100, True),
    ("sensors", 1_500_000, 0x200, False),
    ("valves", 2_000_000, 0x180, False),
    ("sensors", 2_500_000, 0x201, False),
    ("valves", 3_000_000, 0x101, True),
    ("sensors", 4_000_000, 0x202, True),
]


@pytest.fixture
def log_path(tmp_path: Path) -> Path:
    path = tmp_path / "two.mcap"
    with LogWriter(path) as w:
        for bus, t_ns, ident, tx in FRAMES:
            w.log_frame(bus, t_ns, ident, bytes([ident & 0xFF]), rx=not tx)
        w.log_frame("valves", 3_500_000, 0, b"", error=True)
    return path


class _FakeTime:
    def __init__(self) -> None:
        self.now = 50.0

    def clock(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        self.now += dt


class _Bus(can.BusABC):
    """Records what it is sent and when (on the fake clock)."""

    def __init__(self, name: str, clock: _FakeTime) -> None:
        self._clock = clock
        self.sent: list[tuple[float, int]] = []
        super().__init__(channel=name)
        self.channel_info = name

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append((self._clock.now, msg.arbitration_id))
        self._clock.now += 0.0001  # sending takes 0.1 ms

    def _recv_internal(self, timeout: float | None) -> tuple[None, bool]:
        return None, False


def _frames(path: Path) -> list[tuple[str, can.Message]]:
    with open_log(path) as log:
        return list(log.frames())


@pytest.mark.parametrize("speed", [1.0, 4.0])
def test_one_schedule_across_buses_and_per_bus_counts(log_path: Path, speed: float) -> None:
    t = _FakeTime()
    a, b = _Bus("A", t), _Bus("B", t)
    report = replay_buses(
        _frames(log_path),
        {"valves": a, "sensors": b},
        speed=speed,
        clock=t.clock,
        sleep=t.sleep,
    )
    assert [i for _t, i in a.sent] == [0x100, 0x180, 0x101]
    assert [i for _t, i in b.sent] == [0x200, 0x201, 0x202]
    # frame i at start + (t_i - t_0) / speed, in log order across both destinations
    sent = sorted(a.sent + b.sent)
    assert [i for _t, i in sent] == [ident for _b, _t, ident, _x in FRAMES]
    for (at, _i), (_b, t_ns, _id, _x) in zip(sent, FRAMES, strict=True):
        assert at - 50.0 == pytest.approx((t_ns - FRAMES[0][1]) / 1e9 / speed, abs=0.00011)
    assert report.sent == 6 and report.skipped == 1
    assert report.buses["valves"].sent == 3 and report.buses["valves"].error_frames == 1
    assert report.buses["sensors"].channel == "B"
    a.shutdown()
    b.shutdown()


@pytest.mark.parametrize(
    ("direction", "valves", "sensors", "other", "errors"),
    [
        ("tx", [0x100, 0x101], [0x202], 4, 0),  # the error frame was received: left out
        ("rx", [0x180], [0x200, 0x201], 3, 1),
    ],
)
def test_direction_filter(
    log_path: Path, direction: str, valves: list[int], sensors: list[int], other: int, errors: int
) -> None:
    t = _FakeTime()
    a, b = _Bus("A", t), _Bus("B", t)
    report = replay_buses(
        _frames(log_path),
        {"valves": a, "sensors": b},
        direction=direction,  # type: ignore[arg-type]
        speed=float("inf"),
        clock=t.clock,
        sleep=t.sleep,
    )
    assert [i for _t, i in a.sent] == valves and [i for _t, i in b.sent] == sensors
    assert report.other_direction == other and report.skipped == errors
    assert report.buses["sensors"].other_direction == 3 - len(sensors)
    # the schedule starts at the first frame sent, not at the first frame of the log
    assert min(a.sent + b.sent)[0] == pytest.approx(50.0)
    a.shutdown()
    b.shutdown()


def test_the_schedule_starts_at_the_first_frame_sent(log_path: Path) -> None:
    """Reading and skipping frames before the first one sent makes nothing late."""
    t = _FakeTime()
    a = _Bus("A", t)

    def slow() -> Iterator[tuple[str, can.Message]]:
        for i, pair in enumerate(_frames(log_path)):
            if i < 2:
                t.now += 0.5  # slow reads up to the first frame sent (sensors, the 2nd)
            yield pair

    report = replay_buses(slow(), {"sensors": a}, clock=t.clock, sleep=t.sleep)
    assert report.sent == 3 and report.buses["valves"].unmapped == 4
    assert a.sent[0][0] == pytest.approx(51.0)
    assert report.max_late_s < 0.001  # it was 1 s: the schedule started before the reads
    assert [at - 51.0 for at, _i in a.sent] == pytest.approx([0, 0.001, 0.0025], abs=0.00011)
    a.shutdown()


def test_a_bus_without_destination_is_counted_not_sent(log_path: Path) -> None:
    t = _FakeTime()
    a = _Bus("A", t)
    report = replay_buses(
        _frames(log_path), {"valves": a}, speed=float("inf"), clock=t.clock, sleep=t.sleep
    )
    assert [i for _t, i in a.sent] == [0x100, 0x180, 0x101]
    assert report.buses["sensors"].channel is None
    assert report.buses["sensors"].unmapped == 3 and report.unmapped == 3
    assert report.as_dict()["buses"]["sensors"] == {
        "channel": None,
        "sent": 0,
        "unmapped": 3,
        "other_direction": 0,
        "error_frames": 0,
    }
    a.shutdown()


def test_cli_routes_each_bus_to_its_virtual_channel(
    log_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with (
        can.Bus(interface="virtual", channel="rb_valves") as rx_v,
        can.Bus(interface="virtual", channel="rb_sensors") as rx_s,
    ):
        argv = ["log", "replay", str(log_path), "--interface", "virtual", "--speed", "100"]
        assert main([*argv, "--bus", "valves=rb_valves", "--bus", "sensors=rb_sensors"]) == 0
        out = capsys.readouterr().out
        got_v = [m.arbitration_id for m in iter(lambda: rx_v.recv(0.05), None)]
        got_s = [m.arbitration_id for m in iter(lambda: rx_s.recv(0.05), None)]
        assert got_v == [0x100, 0x180, 0x101] and got_s == [0x200, 0x201, 0x202]
        assert "valves -> rb_valves: sent 3, 1 error frames skipped" in out
        assert "sensors -> rb_sensors: sent 3" in out

        # tx only, sensors not mapped: counted per bus in the report
        code = main([*argv, "--bus", "valves=rb_valves", "--direction", "tx", "--json"])
        figures = json.loads(capsys.readouterr().out)
        assert code == 0 and figures["sent"] == 2
        assert figures["buses"]["valves"]["other_direction"] == 2  # 0x180 and the error frame
        assert figures["buses"]["sensors"] == {
            "channel": None,
            "sent": 0,
            "unmapped": 3,
            "other_direction": 0,
            "error_frames": 0,
        }
        assert [m.arbitration_id for m in iter(lambda: rx_v.recv(0.05), None)] == [0x100, 0x101]
        assert rx_s.recv(0.05) is None

        # one CHANNEL: every frame there, as before
        assert main([*argv, "--bus", "rb_valves", "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["sent"] == 6
        assert len(list(iter(lambda: rx_v.recv(0.05), None))) == 6


def test_one_python_can_bus_per_distinct_channel() -> None:
    with ExitStack() as stack:
        routes = open_buses(
            {"valves": "rb_one", "sensors": "rb_one", "x": "rb_two"}, "virtual", stack
        )
        assert routes["valves"] is routes["sensors"] and routes["x"] is not routes["valves"]


def test_bus_arguments() -> None:
    assert parse_bus_args(["vcan0"]) == "vcan0"
    assert parse_bus_args(["valves=vcan0", "sensors=vcan1"]) == {
        "valves": "vcan0",
        "sensors": "vcan1",
    }
    for bad, says in [
        (["valves=vcan0", "vcan1"], "not both"),
        (["vcan0", "vcan1"], "one CHANNEL only"),
        (["valves="], "expected BUS=CHANNEL"),
        (["=vcan0"], "expected BUS=CHANNEL"),
        (["valves=a", "valves=b"], "bus valves given twice"),
        ([""], "empty channel"),
    ]:
        with pytest.raises(LogFileError, match=says):
            parse_bus_args(bad)
    with pytest.raises(LogFileError, match="direction"):
        replay_buses([], {}, direction="up")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        (["--bus", "valves=a", "--bus", "b"], "not both"),
        (["--bus", "nope=a"], "--bus: no frames of bus nope"),
        (["--bus", "valves=a", "--bus", "valves=b"], "given twice"),
        (["--bus", "valves"], None),  # a plain CHANNEL named like a bus is still a channel
    ],
)
def test_cli_bus_errors_are_one_line(
    log_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], says: str | None
) -> None:
    code = main(
        ["log", "replay", str(log_path), "--interface", "virtual", "--speed", "1000", *extra]
    )
    out, err = capsys.readouterr()
    if says is None:
        assert code == 0 and "sent 6 frames" in out
        return
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0]


def test_blank_parts_are_stripped_or_refused() -> None:
    """`--bus "valves= "` was accepted: only the one-channel form was stripped."""
    assert parse_bus_args([" vcan0 "]) == "vcan0"
    assert parse_bus_args([" valves = vcan0 ", "sensors=vcan1"]) == {
        "valves": "vcan0",
        "sensors": "vcan1",
    }
    for bad, says in [
        (["valves= "], "--bus valves= : expected BUS=CHANNEL"),
        ([" =vcan0"], "expected BUS=CHANNEL"),
        (["valves=a", " valves=b"], "bus valves given twice"),
        ([" "], "empty channel"),
    ]:
        with pytest.raises(LogFileError, match=says):
            parse_bus_args(bad)


def test_why_nothing_was_sent(log_path: Path) -> None:
    t = _FakeTime()
    a = _Bus("A", t)

    def run(
        frames: list[tuple[str, can.Message]],
        direction: Direction = "both",
        error_frames: bool = False,
    ) -> str | None:
        report = replay_buses(
            frames,
            {"sensors": a},
            speed=float("inf"),
            error_frames=error_frames,
            direction=direction,
            clock=t.clock,
            sleep=t.sleep,
        )
        return report.nothing_sent()

    frames = _frames(log_path)
    assert run(frames) is None and run(frames, direction="tx") is None
    no_tx = [p for p in frames if p[1].arbitration_id != 0x202]  # sensors' only tx frame
    assert run(no_tx, direction="tx") == "the log has no tx frames on the mapped buses (sensors)"
    errors_only = [("sensors", m) for bus, m in frames if m.is_error_frame]
    assert run(errors_only) == (
        "the frames on the mapped buses (sensors) are all error frames (1); give "
        "--error-frames to send them"
    )
    assert run(errors_only, error_frames=True) is None
    assert run([]) == "the log has no frames on the mapped buses (sensors)"
    assert replay_buses([], a, speed=float("inf")).nothing_sent() == "the log has no raw frames"
    a.shutdown()


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        (
            ["--bus", "valves=a", "--source", "sensors"],
            "--source sensors: no --bus sensors=CHANNEL to send it to (mapped: valves)",
        ),
        (
            ["--bus", "sensors=b", "--direction", "tx", "--source", "sensors"],
            "nothing to replay: the log has no tx frames on the mapped buses (sensors)",
        ),
        (
            ["--bus", "valves=a", "--bus", "sensors=b", "--source", "sensors", "--direction", "tx"],
            "nothing to replay: the log has no tx frames on the mapped buses (sensors)",
        ),
        (
            ["--bus", "x", "--source", "sensors", "--direction", "tx"],
            "nothing to replay: the log has no tx frames on the replayed buses (sensors)",
        ),
        (["--bus", "valves= "], "--bus valves= : expected BUS=CHANNEL, e.g. valves=vcan0"),
    ],
)
def test_cli_filters_that_leave_nothing_to_send_are_errors(
    sample: Sample, capsys: pytest.CaptureFixture[str], extra: list[str], says: str
) -> None:
    """They sent 0 frames and exited 0 (the sample's sensors frames are all received)."""
    argv = ["log", "replay", str(sample.path), "--interface", "virtual", "--speed", "1000"]
    assert main([*argv, *extra, "--json"]) == 1
    out, err = capsys.readouterr()
    assert out == "" and err.strip().splitlines() == [f"error: {says}"]
