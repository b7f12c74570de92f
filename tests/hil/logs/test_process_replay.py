"""Tests of `hil log check-controller` (process replay): the committed reference log, and logs
with missed loop deadlines."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from controller.node import ControllerNode
from hil.can.membus import MemoryNetwork
from hil.cli.main import main
from hil.config import RigParams, load_rig
from hil.errors import LogFileError
from hil.logs import process_replay
from hil.logs.process_replay import check_controller, recorded_config
from hil.logs.reader import open_log
from hil.logs.schemas import CONTROLLER_LOOP_TOPIC
from hil.logs.writer import LogWriter
from hil.nodeconfig import NodeConfig, with_changes
from hil.runtime.loop import close_all, wait_for
from hil.scenario import load_scenario
from hil.session import design, memory_buses
from hil.session import open_log as open_node_log
from plant_emulator.node import EmulatorNode

REFERENCE = Path(__file__).parents[2] / "files" / "logs" / "reference_controller.mcap"


def test_reference_log_replays_identically() -> None:
    with open_log(REFERENCE) as log:
        report = check_controller(log)
        cfg, _rig = recorded_config(log)
    # made before limits.overrun_window: it replays with the count since the start it ran with
    assert cfg.limits.overrun_window == 0.0
    assert report.ok, report.mismatches[:3]
    assert report.cycles > 500
    assert report.identical == report.frames


def _scaled_gain(cfg: NodeConfig, rig: RigParams):  # type: ignore[no-untyped-def]
    params = design(cfg, rig)
    gains = dataclasses.replace(params.gains, K_b=params.gains.K_b * np.array([1.0, 1.0, 1.05]))
    return dataclasses.replace(params, gains=gains)


def test_a_changed_gain_shows_up_as_a_diff() -> None:
    with open_log(REFERENCE) as log:
        report = check_controller(log, make_params=_scaled_gain)
    assert not report.ok
    assert report.mismatches[0].message.startswith("VALVE_CMD")
    assert report.max_spool_diff_pct > 0
    with open_log(REFERENCE) as log:  # a generous tolerance accepts the small change
        loose = check_controller(log, make_params=_scaled_gain, tolerance_pct=50.0)
    assert loose.ok


def test_cli_pass_and_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["log", "check-controller", str(REFERENCE)]) == 0
    assert "PASS" in capsys.readouterr().out
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    assert main(["log", "check-controller", str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "\n" not in err


def test_a_task_space_log_replays_identically(tmp_path: Path) -> None:
    """The tilt scenario's log replays with its own design (not the paper's) and the same
    reference motion (computed a chunk ahead in the run, in order in the replay)."""
    assert main(["run", "--scenario", "tilt", "--duration", "0.4", "--out", str(tmp_path)]) == 0
    with open_log(tmp_path / "controller.mcap") as log:
        report = check_controller(log)
    assert report.ok, report.mismatches[:3]
    assert report.cycles > 200 and report.identical == report.frames


def _log_with_overruns(out: Path, totals: list[int], window_s: float) -> None:
    """A controller log of the embedded pair where the loop reports ``totals`` (one per cycle
    from cycle 60, the controller RUNNING), as a real-time loop does; stops at a fault."""
    cfg = with_changes(
        NodeConfig(),
        loop={"mode": "lockstep"},
        scenario={"duration": 1.0},
        limits={"overrun_budget": 3, "overrun_window": window_s},
    )
    rig = load_rig()
    scenario = load_scenario("paper", rig.n_legs, 1.0)
    net = MemoryNetwork()
    log = open_node_log(cfg, "controller", out, None, {"mode": "test"})
    emu = EmulatorNode(rig, cfg, scenario, memory_buses(net, "emulator"))
    ctl = ControllerNode(rig, cfg, scenario, memory_buses(net, "controller"), design(cfg, rig), log)
    period = cfg.loop.period_ns
    try:
        for k in range(60 + len(totals)):
            if k >= 60:
                ctl.note_overruns(totals[k - 60])
            for node in (emu, ctl):
                exp = node.expected(k)
                if exp:
                    wait_for(node, exp, k * period, 0.01)
                node.cycle(k, k * period)
        assert ctl.overruns == totals[-1]
    finally:
        close_all([*emu.buses.values(), *ctl.buses.values()])
        log.close()  # type: ignore[attr-defined]


@pytest.mark.parametrize(("window_s", "fault"), [(0.02, False), (0.0, True)])
def test_missed_deadlines_replay_exactly(tmp_path: Path, window_s: float, fault: bool) -> None:
    """Overruns as a real-time loop notes them: the replay sees them where the node did."""
    spread = [k // 4 + 1 for k in range(100)]  # 3 in any 20 ms, 25 in all
    _log_with_overruns(tmp_path, spread, window_s)
    with open_log(tmp_path / "controller.mcap") as log:
        topics = {t.topic: t.count for t in log.topics()}
        loop = [r for _t, _ns, r in log.messages([CONTROLLER_LOOP_TOPIC])]
        heartbeats = [
            r for _t, _ns, r in log.messages(["/decoded/CTRL_HEARTBEAT"]) if r["CycleOverruns"]
        ]
        events = [r["message"] for _t, _ns, r in log.messages(["/events"])]
        report = check_controller(log)
    assert topics[CONTROLLER_LOOP_TOPIC] == 25  # one record per cycle whose total grew
    assert [r["overruns"] for r in loop] == list(range(1, 26))
    assert max(r["counted"] for r in loop) == (25 if fault else 3)
    assert heartbeats  # the recorded heartbeats carry the totals: the replay must match them
    assert any("CYCLE_OVERRUN" in e for e in events) is fault
    assert report.ok, report.mismatches[:3]
    assert report.identical == report.frames


@pytest.mark.parametrize(
    ("topic", "record", "why"),
    [
        (CONTROLLER_LOOP_TOPIC, {"counted": 1}, "KeyError: 'overruns'"),
        (CONTROLLER_LOOP_TOPIC, {"overruns": "many", "counted": 1}, "ValueError"),
        (CONTROLLER_LOOP_TOPIC, {"overruns": 2.5, "counted": 1}, "non-negative integer, got 2.5"),
        (CONTROLLER_LOOP_TOPIC, {"overruns": float("inf"), "counted": 1}, "got None"),
        (CONTROLLER_LOOP_TOPIC, {"overruns": 3, "counted": True}, "counted must be"),
        ("/can/valves/frames", {"t_ns": 0, "id": 256}, "KeyError: 'dlc'"),
    ],
)
def test_a_bad_record_is_a_one_line_error(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    topic: str,
    record: dict,
    why: str,
) -> None:
    """A log whose loop or frame record is bad: `LogFileError` naming it, no traceback, and
    the replay's buses shut down all the same."""
    opened: list[process_replay.SinkBus] = []

    class Tracked(process_replay.SinkBus):
        def __init__(self, channel: str) -> None:
            super().__init__(channel)
            opened.append(self)

    monkeypatch.setattr(process_replay, "SinkBus", Tracked)
    _log_with_overruns(tmp_path, [1, 2], 0.02)
    bad = tmp_path / "bad.mcap"
    with open_log(tmp_path / "controller.mcap") as log, LogWriter(bad) as w:
        for name, meta in log.metadata().items():
            w.add_metadata(name, meta)
        for name, media, blob in log.attachments():
            w.add_attachment(name, blob, media)
        w.record(topic, 10_000_000, record)  # read first (file order), fails the replay
    with open_log(bad) as log, pytest.raises(LogFileError, match=f"bad record on {topic}"):
        check_controller(log)
    assert len(opened) == 2 and all(b._is_shutdown for b in opened)
    assert main(["log", "check-controller", str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and why in err and "\n" not in err


def test_a_scenario_file_replays_from_the_log_not_from_its_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The replay read the scenario at its recorded path: from another folder it failed, and
    with the file edited since it gave a false FAIL. It uses the log's attached copy."""
    run = tmp_path / "run"
    run.mkdir()
    monkeypatch.chdir(run)
    (run / "small.toml").write_text(
        '[default]\nreference = { amplitude = "0.05 m", frequency = "0.1 Hz" }\n'
    )
    out = tmp_path / "out"
    assert main(["run", "--scenario", "small.toml", "--duration", "0.5", "--out", str(out)]) == 0
    (run / "small.toml").write_text(  # edited after the run
        '[default]\nreference = { amplitude = "0.06 m", frequency = "0.1 Hz" }\n'
    )
    for where in (run, tmp_path):  # beside the edited file, and where there is none
        monkeypatch.chdir(where)
        with open_log(out / "controller.mcap") as log:
            report = check_controller(log)
        assert report.ok and report.identical == report.frames > 0, report.mismatches[:3]


def test_a_scenario_file_not_attached_is_a_one_line_error(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    with LogWriter(path) as w:
        w.add_attachment("scenario-other.toml", b"", "application/toml")
    with (
        open_log(path) as log,
        pytest.raises(
            LogFileError, match=r"scenario a/small.toml is not attached \(no scenario-small.toml\)"
        ),
    ):
        process_replay.recorded_scenario(log, "a/small.toml")
    with open_log(path) as log:
        assert process_replay.recorded_scenario(log, "paper") is None


def test_a_scenario_file_of_any_suffix_is_attached_and_replayed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`roll.TOML` loads, but only `.toml` was attached: the replay read the file again."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "small.TOML").write_text(
        '[default]\nreference = { amplitude = "0.05 m", frequency = "0.1 Hz" }\n'
    )
    out = tmp_path / "out"
    assert main(["run", "--scenario", "small.TOML", "--duration", "0.3", "--out", str(out)]) == 0
    (tmp_path / "small.TOML").unlink()
    with open_log(out / "controller.mcap") as log:
        assert any(name == "scenario-small.TOML" for name, _, _ in log.attachments())
        assert check_controller(log).ok
