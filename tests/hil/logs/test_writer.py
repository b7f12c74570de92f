"""LogWriter: round trip of every item kind, non-blocking drops, periodic flush, signals."""

from __future__ import annotations

import io
import json
import math
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path

import can
import pytest

from hil.errors import DbcError, LogFileError
from hil.logs import frames
from hil.logs.reader import LogFile
from hil.logs.recover import recover
from hil.logs.schemas import (
    CONTROLLER_STATE_SCHEMA,
    CONTROLLER_STATE_TOPIC,
    EVENTS_TOPIC,
    WRITER_STATS_METADATA,
    EventKind,
    LogLevel,
)
from hil.logs.writer import LogWriter, install_signal_handlers

from .conftest import FILES, VALVES_DBC


def _all(path: Path) -> list[tuple[str, int, dict]]:
    with LogFile(path) as log:
        return list(log.messages())


def test_round_trip_of_every_kind(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    with LogWriter(path) as w:
        cid = w.register_json_topic("/node/x", {"title": "x", "type": "object"})
        w.log_frame("valves", 10, 0x1ABCDE, b"\x01\x02", extended=True, rx=False, channel="vc0")
        w.log_frame("valves", 20, 0x7, b"", remote=True, dlc=4)
        w.log_frame("s", 30, 0x8, bytes(range(12)), fd=True, brs=True, esi=True, dlc=9)
        w.log(cid, 40, {"a": [1, 2], "b": "s"})
        w.log_event(50, "boom", level=LogLevel.ERROR, name="ctl", kind=EventKind.FAULT)
        w.add_metadata("gains", {"K": "1 2 3"})
        w.add_attachment("rig.toml", b"x = 1", "text/x-toml")
    rows = _all(path)
    assert [(t, ts) for t, ts, _ in rows] == [
        ("/can/valves/frames", 10),
        ("/can/valves/frames", 20),
        ("/can/s/frames", 30),
        ("/node/x", 40),
        (EVENTS_TOPIC, 50),
    ]
    f0, f1, f2 = rows[0][2], rows[1][2], rows[2][2]
    assert f0 == {
        "bus": "valves",
        "channel": "vc0",
        "t_ns": 10,
        "id": 0x1ABCDE,
        "extended": True,
        "fd": False,
        "brs": False,
        "esi": False,
        "error": False,
        "remote": False,
        "dir": "tx",
        "dlc": 2,
        "data": [1, 2],
    }
    assert f1["remote"] and f1["dlc"] == 4 and f1["data"] == [] and f1["dir"] == "rx"
    assert f2["fd"] and f2["brs"] and f2["esi"] and f2["dlc"] == 9 and f2["data"] == list(range(12))
    assert rows[3][2] == {"t_ns": 40, "a": [1, 2], "b": "s"}
    ev = rows[4][2]
    assert ev["timestamp"] == {"sec": 0, "nsec": 50}
    assert (ev["level"], ev["name"], ev["message"], ev["kind"]) == (4, "ctl", "boom", "fault")
    with LogFile(path) as log:
        meta = log.metadata()
        assert meta["gains"] == {"K": "1 2 3"}
        assert meta[WRITER_STATS_METADATA]["dropped"] == "0"
        assert meta[WRITER_STATS_METADATA]["written"] == "5"
        assert ("rig.toml", "text/x-toml", b"x = 1") in log.attachments()
        schemas = {t.topic: t.schema for t in log.topics()}
        assert schemas["/can/valves/frames"] == "hil.CanFrame"
        assert schemas[EVENTS_TOPIC] == "foxglove.Log"


def test_log_time_equals_t_ns_and_nan_becomes_null(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    with LogWriter(path) as w:
        cid = w.register_json_topic(CONTROLLER_STATE_TOPIC, CONTROLLER_STATE_SCHEMA)
        w.log(cid, 123456789, {"y": [1.5, math.nan, math.inf]})
    with LogFile(path) as log:
        ((_ch, m),) = list(log.raw_messages())
        assert m.log_time == m.publish_time == 123456789
        assert json.loads(m.data) == {"t_ns": 123456789, "y": [1.5, None, None]}


class _SlowFile(io.BytesIO):
    """A file whose writes take ``delay_s`` (the writer thread's I/O is slow)."""

    def __init__(self, delay_s: float) -> None:
        super().__init__()
        self.delay_s = delay_s

    def write(self, data: bytes) -> int:  # type: ignore[override]
        time.sleep(self.delay_s)
        return super().write(data)

    def close(self) -> None:  # keep the bytes readable after the writer is done
        pass


def test_full_queue_drops_without_blocking_and_reports(tmp_path: Path) -> None:
    slow = _SlowFile(0.005)
    w = LogWriter(slow, max_queue=20, chunk_size=1)  # every message ends a chunk: slow I/O
    t0 = time.perf_counter()
    for i in range(2000):
        w.log_frame("valves", i, 0x10, b"\x00")
    caller_s = time.perf_counter() - t0
    assert caller_s < 0.2  # 2000 calls while each write of the thread takes 5 ms
    assert w.dropped >= 2000 - 20 - 50
    w.close()
    path = tmp_path / "slow.mcap"
    path.write_bytes(slow.getvalue())
    rows = _all(path)
    frames = [r for t, _, r in rows if t == "/can/valves/frames"]
    drops = [r for t, _, r in rows if t == EVENTS_TOPIC and r["kind"] == "drop"]
    assert len(frames) == 2000 - w.dropped
    assert sum(int(r["message"].split()[1]) for r in drops) == w.dropped
    assert all(r["level"] == LogLevel.WARNING for r in drops)


def test_chunks_reach_the_file_while_writing(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    w = LogWriter(path, flush_period_s=0.05)
    try:
        for i in range(100):
            w.log_frame("valves", i * 1000, 0x10, bytes([i]))
        time.sleep(0.3)
        report = recover(path, tmp_path / "copy.mcap")  # the writer is still open
        assert not report.complete
        assert report.messages == 100
    finally:
        w.close()


def test_bad_item_is_counted_and_the_log_survives(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    with LogWriter(path) as w:
        cid = w.register_json_topic("/x", {"type": "object"})
        w.log(cid, -5, {"a": 1})  # negative time
        w.log(cid, 1, {"a": object()})  # not JSON
        w.log(cid, 2, {"a": 2})
    assert w.errors == 2
    rows = _all(path)
    assert [r for t, _, r in rows if t == "/x"] == [{"t_ns": 2, "a": 2}]
    (fault,) = [r for t, _, r in rows if t == EVENTS_TOPIC]  # one report per topic
    assert fault["kind"] == "fault" and fault["level"] == LogLevel.ERROR
    assert "(/x)" in fault["message"] and "t_ns" in fault["message"]


def test_setup_errors_are_one_line_hil_errors(tmp_path: Path) -> None:
    with LogWriter(tmp_path / "a.mcap") as w:
        w.register_json_topic("/x", {})
        with pytest.raises(LogFileError, match="already registered"):
            w.register_json_topic("/x", {})
        with pytest.raises(LogFileError, match="must start with"):
            w.register_json_topic("x", {})
        with pytest.raises(LogFileError, match="must be str"):
            w.add_metadata("m", {"k": 1})  # type: ignore[dict-item]
        with pytest.raises(LogFileError, match="cannot attach"):
            w.add_attachment("a", tmp_path / "missing.toml")
        with pytest.raises(LogFileError, match="add_dbc first"):
            w.log_decoded("NOPE", 0, {})
        bad = tmp_path / "bad.dbc"
        bad.write_text('BO_ 1 X: 8 Y\n SG_ A : 0|80@1+ (1,0) [0|1] "" Y\n')
        with pytest.raises(DbcError, match=r"bad\.dbc"):
            w.add_dbc(bad, "valves")
    with pytest.raises(LogFileError, match="cannot create"):
        LogWriter(tmp_path / "no" / "such" / "dir.mcap")


def test_background_decoding_of_a_bus(tmp_path: Path) -> None:
    path = tmp_path / "d.mcap"
    with LogWriter(path) as w:
        w.add_dbc(VALVES_DBC, "valves", decode=True)
        w.log_frame("valves", 7, 0x100, bytes([5, 0, 0xE8, 0x03]))  # Spool 1000 * 0.001 mm
        w.log_frame("other", 8, 0x100, bytes([5, 0, 0xE8, 0x03]))  # other bus: not decoded
    rows = _all(path)
    decoded = [(t, r) for t, _, r in rows if t.startswith("/decoded/")]
    assert decoded == [
        ("/decoded/VALVE_CMD", {"t_ns": 7, "bus": "valves", "Counter": 5, "Spool": 1.0})
    ]
    with LogFile(path) as log:
        (name, media, data), *_ = log.attachments()
        assert (name, media) == ("dbc/valves/valves.dbc", "application/x-dbc")
        assert data == (FILES / "valves.dbc").read_bytes()


def test_payload_of_another_length_takes_the_cantools_path(tmp_path: Path) -> None:
    path = tmp_path / "len.mcap"
    with LogWriter(path) as w:
        w.add_dbc(VALVES_DBC, "valves", decode=True)
        w.log_frame("valves", 1, 0x100, bytes([5, 0, 0xE8]))  # 3 of 4 bytes: does not decode
        w.log_frame("valves", 2, 0x100, bytes([6, 0, 0xE8, 0x03, 0xAA]))  # excess is cut
        w.log_frame("valves", 3, 0x100, bytes([7, 0, 0x18, 0xFC]))  # -1000 * 0.001 mm
    assert w.errors == 1
    rows = _all(path)
    assert len([t for t, _, _ in rows if t == "/can/valves/frames"]) == 3  # frames all kept
    assert [(ts, r) for t, ts, r in rows if t.startswith("/decoded/")] == [
        (2, {"t_ns": 2, "bus": "valves", "Counter": 6, "Spool": 1.0}),
        (3, {"t_ns": 3, "bus": "valves", "Counter": 7, "Spool": -1.0}),
    ]
    (fault,) = [r for t, _, r in rows if t == EVENTS_TOPIC]
    assert fault["kind"] == "fault" and "does not decode as VALVE_CMD" in fault["message"]


def test_message_on_two_buses_shares_its_topic(tmp_path: Path) -> None:
    both = tmp_path / "copy.dbc"
    both.write_text(VALVES_DBC.read_text())  # the same messages on a second bus
    other = tmp_path / "other.dbc"
    other.write_text(VALVES_DBC.read_text().replace("SG_ Fault :", "SG_ Fault2 :"))
    path = tmp_path / "two.mcap"
    with LogWriter(path) as w:
        w.add_dbc(VALVES_DBC, "valves", decode=True)
        w.add_dbc(both, "sensors", decode=True)
        with pytest.raises(DbcError, match=r"VALVE_STATUS .* differs"):
            w.add_dbc(other, "third")
        w.log_frame("valves", 1, 0x180, bytes([1, 0]))
        w.log_frame("sensors", 1, 0x180, bytes([2, 0]))
        w.log_decoded("VALVE_STATUS", 2, {"State": 3, "Fault": 0}, bus="sensors")
    rows = [r for t, _, r in _all(path) if t == "/decoded/VALVE_STATUS"]
    assert [(r["bus"], r["State"]) for r in rows] == [("valves", 1), ("sensors", 2), ("sensors", 3)]


def test_listener_and_notifier_on_a_virtual_bus(tmp_path: Path) -> None:
    path = tmp_path / "n.mcap"
    with (
        can.Bus(interface="virtual", channel="wtest") as rx_bus,
        can.Bus(interface="virtual", channel="wtest") as tx_bus,
        LogWriter(path, channel_names={"wtest": "valves"}) as w,
    ):
        notifier = can.Notifier(rx_bus, [w, w.can_listener("sensors")], timeout=0.02)
        for i in range(20):
            tx_bus.send(can.Message(arbitration_id=0x200 + i, data=[i], is_extended_id=False))
        deadline = time.monotonic() + 2.0
        while sum(w.written.values()) < 40 and time.monotonic() < deadline:
            time.sleep(0.01)
        notifier.stop()
    with LogFile(path) as log:
        frames = list(log.frames())
    got = {bus: [m.arbitration_id for b, m in frames if b == bus] for bus in ("valves", "sensors")}
    assert got["valves"] == got["sensors"] == [0x200 + i for i in range(20)]


def test_recorder_protocol(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with LogWriter(path) as w:
        msg = can.Message(arbitration_id=0x42, data=[1], is_extended_id=False, timestamp=99.0)
        w.frame("valves", msg, 1000, True)
        w.record(CONTROLLER_STATE_TOPIC, 2000, {"t": 0.0})
        w.record("/misc", 3000, {"k": 1})
        w.event(4000, "WARNING", "check_failure", "stale")
        w.event(5000, "info", "controller", "hello")
    with LogFile(path) as log:
        schemas = {t.topic: t.schema for t in log.topics()}
        rows = list(log.messages())
    assert schemas[CONTROLLER_STATE_TOPIC] == "hil.ControllerState"
    assert schemas["/misc"] == "misc"
    assert rows[0][1] == 1000 and rows[0][2]["dir"] == "tx"
    ev = [r for t, _, r in rows if t == EVENTS_TOPIC]
    assert [(e["level"], e["kind"]) for e in ev] == [(3, "check_failure"), (2, "info")]


def test_recorder_frame_hook_queues_what_log_can_message_does() -> None:
    w = LogWriter.__new__(LogWriter)  # the queue alone, no thread taking items from it
    w._queue, w._max_queue, w._closed, w._failed, w.dropped = deque(), 1000, False, None, 0
    for bits in range(1 << 7):
        on = [bool(bits >> k & 1) for k in range(7)]
        msg = can.Message(
            arbitration_id=0x123,
            data=b"\x01\x02",
            is_extended_id=on[0],
            is_fd=on[1],
            bitrate_switch=on[2],
            error_state_indicator=on[3],
            is_error_frame=on[4],
            is_remote_frame=on[5],
            channel="vc" if bits % 2 else None,
            check=False,
        )
        w.frame("valves", msg, bits, tx=on[6])
        w.log_can_message("valves", msg, rx=not on[6], t_ns=bits)
        assert w._queue[-1] == w._queue[-2]
        assert w._queue[-1][6] == frames.flags_of(msg, not on[6]) == bits
    msg.is_fd = None  # type: ignore[assignment]  # not a bool: the generic path
    w.frame("valves", msg, 200, tx=False)
    assert w._queue[-1][6] == frames.flags_of(msg, True)


def test_sigterm_and_sigint_close_the_file(tmp_path: Path) -> None:
    for sig, exc in ((signal.SIGTERM, SystemExit), (signal.SIGINT, KeyboardInterrupt)):
        path = tmp_path / f"{sig}.mcap"
        before = signal.getsignal(sig)
        w = LogWriter(path)
        restore = install_signal_handlers(w)
        try:
            w.log_frame("valves", 1, 0x10, b"\x01")
            with pytest.raises(exc) as info:
                signal.raise_signal(sig)
            if isinstance(info.value, SystemExit):
                assert info.value.code == 128 + signal.SIGTERM
            assert signal.getsignal(sig) == before  # handlers restored
            assert [t for t, _, _ in _all(path)] == ["/can/valves/frames"]  # finished file
        finally:
            restore()
            w.close()


def test_signal_handlers_need_the_main_thread(tmp_path: Path) -> None:
    errors: list[BaseException] = []
    with LogWriter(tmp_path / "a.mcap") as w:

        def run() -> None:
            try:
                install_signal_handlers(w)
            except BaseException as err:
                errors.append(err)

        t = threading.Thread(target=run)
        t.start()
        t.join()
    assert errors and "main thread" in str(errors[0])


def test_normal_exit_without_close_finishes_the_file(tmp_path: Path) -> None:
    path = tmp_path / "noclose.mcap"
    subprocess.run(
        [sys.executable, str(FILES / "writer_child.py"), "noclose", str(path)],
        check=True,
        timeout=30,
    )
    with LogFile(path) as log:
        assert log.count() == 300
        assert WRITER_STATS_METADATA in log.metadata()
