"""logproc: a LogWriter with a writer process writes the same log; ends cleanly on every path."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hil.errors import LogFileError
from hil.logs.info import format_summary, summarize
from hil.logs.reader import LogFile
from hil.logs.schemas import EVENTS_TOPIC, WRITER_STATS_METADATA
from hil.logs.writer import LogWriter

from .conftest import FILES, VALVES_DBC


def _fill(w: LogWriter) -> None:
    w.add_dbc(VALVES_DBC, "valves", decode=True)
    cid = w.register_json_topic("/x", {"title": "x", "type": "object"})
    w.add_metadata("gains", {"K": "1"})
    w.add_attachment("rig.toml", b"x = 1", "text/x-toml")
    for i in range(300):
        w.log_frame("valves", 10 + i, 0x100, bytes([i % 256, 0, 0xE8, 0x03]), rx=i % 2 == 0)
    w.log(cid, 400, {"a": [1.5, float("nan")]})
    w.log(cid, 401, {"a": object()})  # pickles, is not JSON: the child counts it
    w.log(cid, 402, {"a": lambda: 0})  # does not even pickle: counted the same way
    w.log_event(500, "hello")


def _rows(path: Path) -> list[tuple[str, int, dict]]:
    with LogFile(path) as log:
        return list(log.messages())


def test_same_log_as_the_writer_thread(tmp_path: Path) -> None:
    logs = {}
    for process in (False, True):
        path = tmp_path / f"{process}.mcap"
        with LogWriter(path, process=process) as w:
            _fill(w)
        assert (w.errors, w.dropped) == (2, 0)
        logs[process] = (path, w.written)
    (thread_path, thread_written), (proc_path, proc_written) = logs[False], logs[True]
    assert proc_written == thread_written and proc_written["/decoded/VALVE_CMD"] == 300

    def comparable(path: Path) -> list[tuple[str, int, dict]]:
        # the fault event names the error, which differs: not JSON vs not picklable
        return [(t, ts, r) for t, ts, r in _rows(path) if t != EVENTS_TOPIC or r["kind"] != "fault"]

    assert comparable(proc_path) == comparable(thread_path)
    with LogFile(proc_path) as log:
        meta = log.metadata()
        assert meta["gains"] == {"K": "1"}
        stats = meta[WRITER_STATS_METADATA]
        assert (stats["written"], stats["dropped"], stats["errors"]) == ("603", "0", "2")
        assert ("rig.toml", "text/x-toml", b"x = 1") in log.attachments()
    events = [(r["kind"], r["message"]) for t, _, r in _rows(proc_path) if t == EVENTS_TOPIC]
    assert [k for k, _ in events] == ["fault", "info"]  # one fault per topic, then "hello"
    assert "(/x)" in events[0][1]


def test_needs_a_path() -> None:
    with pytest.raises(LogFileError, match="needs a file path"):
        LogWriter(io.BytesIO(), process=True)


def test_dead_child_is_a_one_line_error_at_close(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    w = LogWriter(tmp_path / "dead.mcap", process=True)
    w.log_frame("valves", 1, 0x10, b"\x01")
    os.kill(w._proc._proc.pid, signal.SIGKILL)  # type: ignore[union-attr]
    deadline = time.monotonic() + 5.0
    while w.dropped == 0 and time.monotonic() < deadline:  # noticed at the next batch
        w.log_frame("valves", 2, 0x10, b"\x02")
        time.sleep(0.01)
    # said at once (the run went on unlogged and silent until its end), one line
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning: log ") and "dead.mcap" in err[0]
    assert "the run goes on without this log" in err[0]
    with pytest.raises(LogFileError, match=r"writing log .*dead\.mcap failed: .*status -9"):
        w.close()
    assert w.dropped > 0  # what came after is counted as dropped, not silently lost


def test_normal_exit_without_close_finishes_the_file(tmp_path: Path) -> None:
    path = tmp_path / "noclose.mcap"
    cmd = [sys.executable, str(FILES / "writer_child.py"), "noclose", str(path), "process"]
    subprocess.run(cmd, check=True, timeout=30)
    with LogFile(path) as log:
        assert log.count() == 300
        assert log.metadata()[WRITER_STATS_METADATA]["dropped"] == "0"


def test_killed_parent_leaves_a_finished_file(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    cmd = [sys.executable, str(FILES / "writer_child.py"), "kill", str(path), "process"]
    parent = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert parent.stdout is not None and parent.stderr is not None
        assert parent.stdout.readline().strip() == "ready"
        for _ in range(4):  # 200 frames logged
            parent.stdout.readline()
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        parent.stdout.close()  # the writer's answer has no reader now
        err = parent.stderr.read()  # until the orphaned writer, which shares it, exits
    finally:
        parent.kill()
    assert "Traceback" not in err, err
    deadline = time.monotonic() + 10.0
    while True:  # the orphaned writer process finishes the file at the end of its input
        try:
            with LogFile(path) as log:
                frames = [int.from_bytes(m.data, "little") for _bus, m in log.frames()]
                stats = log.metadata()[WRITER_STATS_METADATA]
            break
        except LogFileError:
            assert time.monotonic() < deadline, "the writer process did not finish the file"
            time.sleep(0.05)
    assert frames == list(range(len(frames))) and len(frames) >= 100
    assert "unknown" in stats["dropped"] and json.loads(stats["written"]) == len(frames)
    with LogFile(path) as log:  # and `hil log info` reads it, saying it was not closed
        figures = summarize(log)
    assert figures["writer_closed"] is False and figures["dropped"] == 0
    assert "(writer not closed)" in format_summary(figures)


def test_drops_are_counted_and_reported_by_the_child(tmp_path: Path) -> None:
    path = tmp_path / "drops.mcap"
    with LogWriter(path, process=True, max_queue=20) as w:
        for i in range(2000):  # far faster than one batch per 50 ms takes them
            w.log_frame("valves", i, 0x10, b"\x00")
    assert 0 < w.dropped < 2000
    rows = _rows(path)
    frames = [r for t, _, r in rows if t == "/can/valves/frames"]
    drops = [r for t, _, r in rows if t == EVENTS_TOPIC and r["kind"] == "drop"]
    assert len(frames) == 2000 - w.dropped
    assert sum(int(r["message"].split()[1]) for r in drops) == w.dropped


def test_pumped_writer_forwards_only_when_pumped_and_at_close(tmp_path: Path) -> None:
    """``pumped=True``: no thread while open; `pump` sends the queue, `close` the rest."""
    ref, path = tmp_path / "thread.mcap", tmp_path / "pumped.mcap"
    with LogWriter(ref) as w:
        _fill(w)
    w = LogWriter(path, process=True, pumped=True)
    assert w._thread.ident is None  # nothing runs beside the caller
    _fill(w)
    queued = len(w._queue)
    w.pump()
    assert len(w._queue) == 0 and queued > 300
    w.log_event(600, "after the pump")  # stays queued until close
    assert len(w._queue) == 1
    w.close()
    assert (w.errors, w.dropped) == (2, 0)
    rows = [(t, ts, r) for t, ts, r in _rows(path) if t != EVENTS_TOPIC or r["kind"] != "fault"]
    expected = [(t, ts, r) for t, ts, r in _rows(ref) if t != EVENTS_TOPIC or r["kind"] != "fault"]
    assert [x for x in rows if x[1] != 600] == expected  # the same log as the thread's
    assert [x[0] for x in rows if x[1] == 600] == [EVENTS_TOPIC]  # and what close forwarded


def test_pumped_needs_a_process_and_pump_is_a_no_op_otherwise(tmp_path: Path) -> None:
    with pytest.raises(LogFileError, match="pumped=True needs process=True"):
        LogWriter(tmp_path / "x.mcap", pumped=True)
    with LogWriter(tmp_path / "y.mcap") as w:  # thread mode: the thread forwards, pump waits
        w.log_event(1, "x")
        w.pump()
    assert w.dropped == 0


def test_pump_never_blocks_on_a_full_pipe(tmp_path: Path) -> None:
    """A child that stops reading: `pump` keeps its batch for later instead of blocking."""
    path = tmp_path / "stalled.mcap"
    w = LogWriter(path, process=True, pumped=True)
    assert w._proc is not None
    pid = w._proc._proc.pid
    n = 0
    os.kill(pid, signal.SIGSTOP)
    try:
        for _ in range(5000):  # far more than the pipe holds
            for _ in range(200):
                w.log_frame("valves", n, 0x100, bytes([n % 256, 1, 2, 3]))
                n += 1
            t0 = time.monotonic()
            w.pump()
            assert time.monotonic() - t0 < 0.5  # returned at once
            if w._pending:
                break
        assert w._pending  # the pipe filled up: the rest of the batch waits
        w.log_frame("valves", n, 0x100, b"\x00\x01\x02\x03")
        n += 1
        w.pump()  # still no room: nothing taken from the queue
        assert len(w._queue) == 1
    finally:
        os.kill(pid, signal.SIGCONT)
    w.close()
    assert w.dropped == 0
    assert w.written["/can/valves/frames"] == n


def test_blocking_pump_waits_for_a_full_pipe_and_loses_nothing(tmp_path: Path) -> None:
    """``pump(block=True)`` (lockstep): a child that is behind slows the caller, nothing drops."""
    path = tmp_path / "lockstep.mcap"
    w = LogWriter(path, process=True, pumped=True, max_queue=1_000_000)
    assert w._proc is not None
    pid = w._proc._proc.pid
    n = 0
    os.kill(pid, signal.SIGSTOP)
    resumed = threading.Timer(0.5, os.kill, (pid, signal.SIGCONT))
    try:
        for _ in range(200):  # fill the pipe with non-blocking pumps first
            for _ in range(200):
                w.log_frame("valves", n, 0x100, bytes([n % 256, 1, 2, 3]))
                n += 1
            w.pump()
            if w._pending:
                break
        assert w._pending  # the pipe is full, a tail waits
        for _ in range(3000):  # and more queued behind it
            w.log_frame("valves", n, 0x100, bytes([n % 256, 1, 2, 3]))
            n += 1
        resumed.start()
        t0 = time.monotonic()
        w.pump(block=True)
        waited = time.monotonic() - t0
    finally:
        resumed.cancel()
        os.kill(pid, signal.SIGCONT)
    assert waited > 0.3  # it waited for the stopped child
    assert not w._pending and len(w._queue) == 0  # everything is in the pipe
    w.close()
    assert w.dropped == 0
    assert w.written["/can/valves/frames"] == n


@pytest.mark.parametrize("pumped", [False, True])
def test_sync_waits_for_the_child_and_the_log_is_unchanged(tmp_path: Path, pumped: bool) -> None:
    path = tmp_path / "synced.mcap"
    w = LogWriter(path, process=True, pumped=pumped)
    _fill(w)
    assert w.sync(30.0)  # every item before it handled by the child
    assert w.sync(30.0)  # again: a new token, not the old answer
    proc = w._proc
    assert proc is not None
    assert not proc.wait_synced(99, 0.2)  # a token never sent: the earlier answers do not count
    assert not w._wake.is_set()  # the forwarding thread (pumped=False) still waits its period
    w.log_event(600, "after")
    w.close()
    assert w.errors == 2 and w.written["/decoded/VALVE_CMD"] == 300  # the result line is read
    events = [r["message"] for t, _, r in _rows(path) if t == EVENTS_TOPIC]
    assert events[-2:] == ["hello", "after"]


def test_sync_is_false_when_the_child_is_gone_or_late(tmp_path: Path) -> None:
    w = LogWriter(tmp_path / "late.mcap", process=True, pumped=True)
    proc = w._proc
    assert proc is not None
    t0 = time.monotonic()
    assert not proc.wait_synced(12345, 0.2)  # never asked for: the timeout
    assert 0.15 < time.monotonic() - t0 < 5.0
    os.kill(proc._proc.pid, signal.SIGKILL)
    t0 = time.monotonic()
    assert not w.sync(30.0)  # the child ended: at once, not after the timeout
    assert time.monotonic() - t0 < 5.0
    with pytest.raises(LogFileError, match="status -9"):
        w.close()


def test_sync_without_a_writer_process_has_nothing_to_wait_for(tmp_path: Path) -> None:
    with LogWriter(tmp_path / "thread.mcap") as w:
        assert w.sync(0.0)


@pytest.mark.parametrize("pumped", [False, True])
def test_a_child_killed_after_a_sync_is_still_an_error(tmp_path: Path, pumped: bool) -> None:
    """Its last stdout line is then an answer, not a result: no silent success."""
    w = LogWriter(tmp_path / "killed.mcap", process=True, pumped=pumped)
    w.log_event(1, "x")
    assert w.sync(30.0)
    proc = w._proc
    assert proc is not None
    os.kill(proc._proc.pid, signal.SIGKILL)
    proc._proc.wait()
    with pytest.raises(LogFileError, match="status -9"):
        w.close()


def test_sync_with_a_stalled_child_keeps_to_its_timeout_and_loses_nothing(tmp_path: Path) -> None:
    path = tmp_path / "stalled.mcap"
    w = LogWriter(path, process=True, pumped=True)
    proc = w._proc
    assert proc is not None
    assert w.sync(30.0)
    os.kill(proc._proc.pid, signal.SIGSTOP)
    try:
        for i in range(30_000):  # more than the pipe takes while nobody reads it
            w.log_event(10 + i, "x" * 100)
        t0 = time.monotonic()
        assert not w.sync(0.5)
        assert time.monotonic() - t0 < 5.0
        stop = threading.Event()
        stop.set()
        t0 = time.monotonic()
        assert not w.sync(30.0, stop)  # a signal ends the wait at once
        assert time.monotonic() - t0 < 5.0
    finally:
        os.kill(proc._proc.pid, signal.SIGCONT)
    w.close()
    assert w.dropped == 0
    events = [r["message"] for t, _, r in _rows(path) if t == EVENTS_TOPIC]
    assert len(events) == 30_000


def test_an_interrupt_while_a_batch_is_packed_loses_nothing(tmp_path: Path) -> None:
    """Ctrl-C landing in pump(block=True) while it pickled a batch dropped the whole batch
    (up to 2048 items), and the writer's stats still said 0 dropped (review)."""
    import can

    path = tmp_path / "interrupted.mcap"
    w = LogWriter(path, process=True, pumped=True)
    for i in range(100):
        w.frame("valves", can.Message(arbitration_id=0x101, data=bytes([i])), i * 1_000_000, True)
    proc = w._proc
    assert proc is not None
    real = proc.pack

    def interrupted(batch: object) -> bytes:
        proc.pack = real  # type: ignore[method-assign]
        raise KeyboardInterrupt

    proc.pack = interrupted  # type: ignore[method-assign,assignment]
    with pytest.raises(KeyboardInterrupt):
        w.pump(block=True)
    w.close()
    with LogFile(path) as log:
        frames = [m.data[0] for _bus, m in log.frames()]
    assert frames == list(range(100))
