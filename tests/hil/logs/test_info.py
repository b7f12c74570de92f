"""info: figures of the sample log against what was written (closed-form tracking RMS)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hil.logs.info import format_summary, summarize
from hil.logs.reader import open_log
from hil.logs.schemas import CONTROLLER_LOOP_TOPIC
from hil.logs.writer import LogWriter

from .conftest import AMPLITUDES_M, DURATION_S, Sample


@pytest.fixture(scope="module")
def figures(sample: Sample) -> dict:
    with open_log(sample.path) as log:
        return summarize(log)


def test_duration_topics_and_metadata(figures: dict, sample: Sample) -> None:
    assert figures["duration_s"] == pytest.approx(DURATION_S)
    counts = {t["topic"]: t["count"] for t in figures["topics"]}
    assert counts["/decoded/VALVE_CMD"] == len(sample.valve_cmds)
    assert counts["/decoded/LEG_SENSORS"] == len(sample.sensors)
    assert figures["metadata"]["versions"] == {"hil": "test"}
    assert figures["dropped"] == 0 and figures["writer_closed"]


def test_frame_rates_against_dbc_periods(figures: dict) -> None:
    rows = {f["message"]: f for f in figures["frames"]}
    assert rows["VALVE_CMD"]["rate_hz"] == pytest.approx(1000.0)
    assert rows["VALVE_CMD"]["dbc_period_s"] == pytest.approx(0.001)
    assert rows["VALVE_CMD"]["on_time"] is True and rows["VALVE_CMD"]["dir"] == "tx"
    assert rows["LEG_SENSORS"]["rate_hz"] == pytest.approx(500.0)
    assert rows["LEG_SENSORS"]["on_time"] is True
    # VALVE_STATUS is sent every 20 ms against a 10 ms DBC period
    assert rows["VALVE_STATUS"]["period_ratio"] == pytest.approx(2.0)
    assert rows["VALVE_STATUS"]["on_time"] is False
    assert rows["VALVE_STATUS"]["max_gap_s"] == pytest.approx(0.02)


def test_events_modes_and_loop(figures: dict) -> None:
    ev = figures["events"]
    assert [e["message"] for e in ev["check_failures"]] == ["LEG_SENSORS counter stuck"]
    assert [(e["name"], e["level"]) for e in ev["faults"]] == [("emulator", "ERROR")]
    assert [e["t_s"] for e in ev["state_changes"]] == [pytest.approx(0.5)]
    assert [(m["mode"], m["t_s"]) for m in figures["mode_changes"]] == [
        ("idle", 0.0),
        ("run", pytest.approx(0.5)),
    ]
    assert figures["loop"]["mean_period_s"] == pytest.approx(1e-3)
    assert figures["loop"]["std_period_s"] == pytest.approx(0.0, abs=1e-9)


def test_tracking_error_max_and_rms_per_leg(figures: dict) -> None:
    # e = A sin(2 pi k / 1000), k = 0..2000: sum of sin^2 over two whole periods is 1000
    n = int(DURATION_S * 1000) + 1
    for leg, a in zip(figures["tracking"], AMPLITUDES_M, strict=True):
        assert leg["samples"] == n
        assert leg["rms_e_m"] == pytest.approx(a * math.sqrt(1000 / n), rel=1e-9)
        assert leg["max_abs_e_m"] == pytest.approx(a, rel=1e-9)


def test_after_window_and_text(sample: Sample) -> None:
    with open_log(sample.path) as log:
        late = summarize(log, after_s=1.0)
    assert late["tracking"][0]["samples"] == 1001
    text = format_summary(late)
    assert "OFF-RATE" in text and "valve 2 fault" in text and "leg 4" in text


def test_missed_deadlines_from_the_loop_topic(tmp_path: Path) -> None:
    path = tmp_path / "rt.mcap"
    with LogWriter(path) as w:  # as a real-time controller writes them: totals that grew
        for t_ms, total, counted in [(100, 1, 1), (102, 3, 3), (5000, 4, 1)]:
            w.record(
                CONTROLLER_LOOP_TOPIC, t_ms * 1_000_000, {"overruns": total, "counted": counted}
            )
    with open_log(path) as log:
        s = summarize(log)
    assert s["overruns"] == {"missed": 4, "max_counted": 3, "last_t_s": pytest.approx(4.9)}
    assert "missed deadlines: 4 (last at 4.900 s; at most 3 counted at once" in format_summary(s)


def test_no_loop_topic_no_missed_deadlines(figures: dict) -> None:
    assert figures["overruns"] is None
    assert "missed deadlines" not in format_summary(figures)


def test_loop_synchronous_frames_follow_the_recorded_loop_rate(tmp_path: Path) -> None:
    """A 100 Hz run: every once-per-cycle frame was OFF-RATE against the DBC's 2 ms."""
    from hil.cli.main import main

    config = Path(__file__).parents[2] / "vcan" / "files" / "vm-100hz.toml"
    out = tmp_path / "run"
    assert (
        main(
            [
                "run",
                "--config",
                str(config),
                "--bus",
                "virtual",
                "--duration",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    with open_log(out / "controller.mcap") as log:
        rows = summarize(log)["frames"]
    cmd = next(r for r in rows if r["message"] == "VALVE_CMD_1")
    assert cmd["dbc_period_s"] == pytest.approx(0.01) and cmd["on_time"], cmd
    hb = next(r for r in rows if r["message"] == "CTRL_HEARTBEAT")
    assert hb["dbc_period_s"] == pytest.approx(0.01)  # its own 10 ms (not loop-synchronous)
    assert all(r["on_time"] for r in rows if r["on_time"] is not None), [
        r["message"] for r in rows if r["on_time"] is False
    ]
