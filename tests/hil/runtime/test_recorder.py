"""EventEcho: events forwarded to the log and echoed on stdout, which may fail."""

from __future__ import annotations

import io

import pytest

from hil.runtime.recorder import EventEcho, MemoryRecorder


class _BrokenStdout(io.StringIO):
    """A stdout whose reader is gone."""

    def write(self, s: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")


def test_events_are_logged_and_echoed(capsys: pytest.CaptureFixture[str]) -> None:
    rec = MemoryRecorder()
    echo = EventEcho(rec, max_per_name=2)
    for k in range(3):
        echo.event(k * 1_000_000, "ERROR", "state", f"e{k}")
    out = capsys.readouterr().out.splitlines()
    assert out == [
        "HIL-EVENT 0.000000 ERROR state: e0",
        "HIL-EVENT 0.001000 ERROR state: e1 (further such events only in the log)",
    ]
    assert [e[3] for e in rec.events] == ["e0", "e1", "e2"]


def test_a_broken_stdout_ends_the_echo_not_the_caller(monkeypatch: pytest.MonkeyPatch) -> None:
    """A fault event while the reader of stdout is gone must not raise into the cycle that
    detected the fault (it has still to write the valves' safe commands)."""
    monkeypatch.setattr("sys.stdout", _BrokenStdout())
    rec = MemoryRecorder()
    echo = EventEcho(rec)
    echo.event(5, "ERROR", "state", "RUNNING -> FAULT (SENSOR_INVALID: POS_1: CRC)")
    echo.event(6, "WARNING", "frame_rejected", "sensors 0x201 POS_1: CRC")
    texts = [e[3] for e in rec.events]
    assert texts[0].startswith("RUNNING -> FAULT") and texts[-1] == "sensors 0x201 POS_1: CRC"
    assert sum("echo stopped" in t for t in texts) == 1  # said once, in the log
