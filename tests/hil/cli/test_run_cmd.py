"""Tests of ``hil run`` / ``hil controller`` / ``hil emulator`` on the command line."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest

from controller.states import Mode
from hil.cli.main import main
from hil.logs.reader import open_log


def test_run_embedded_writes_summary_and_logs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["run", "--duration", "0.3", "--bus", "virtual", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr()
    assert "run: OK" in out.out
    assert "in-process" in out.err  # says where the nodes ran
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["ok"] and summary["embedded"]
    assert summary["controller"]["mode"] == "SAFE"
    assert summary["controller"]["frames_rejected"] == 0
    assert (tmp_path / "controller.mcap").stat().st_size > 0
    assert (tmp_path / "emulator.mcap").stat().st_size > 0


def test_run_with_a_fault_fails_safe_and_says_why(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["run", "--duration", "0.3", "--bus", "virtual", "--no-log", "--json"]
    assert main([*args, "--out", str(tmp_path), "--fault", "crc:PRES_3@0.1-0.12"]) == 0
    summary = json.loads(capsys.readouterr().out)
    ctl = summary["controller"]
    assert (ctl["mode"], ctl["fault"]) == ("FAULT", "SENSOR_INVALID")
    assert ctl["rejected_by_reason"] == {"CRC": 10}
    assert "PRES_3: CRC" in ctl["fault_detail"]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "--rate", "0"], "--rate"),
        (["run", "--duration", "-1"], "--duration"),
        (["run", "--scenario", "nope"], "scenario"),
        (["run", "--bus", "a,b,c"], "--bus"),
        (["run", "--fault", "melt:POS_1"], "melt"),
        (["controller", "--bus", "vcan0", "--interface", "nosuchiface"], "nosuchiface"),
        (["emulator", "--config", "/nonexistent.toml"], "no such file"),
        (["run", "--mode", "sometimes"], "--mode"),
    ],
)
def test_bad_arguments_give_one_line(
    argv: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    try:
        status = main([*argv, "--out", str(tmp_path)])
    except SystemExit as exc:  # argparse's own choices check
        status = int(exc.code or 0)
    assert status != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:"), err
    assert needle in err[0]


def test_run_in_real_time_applies_the_realtime_section(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``[realtime]`` acts on the one process of an embedded real-time run, and is reported."""
    from hil.runtime.realtime import RealtimeReport, RealtimeSettings

    asked: list[RealtimeSettings] = []

    def fake_apply(  # not on pytest itself
        settings: RealtimeSettings, helper_pids: Sequence[int] = ()
    ) -> list[RealtimeReport]:
        asked.append(settings)
        return [RealtimeReport(f"SCHED_FIFO priority {settings.fifo_priority}", False, "EPERM")]

    monkeypatch.setattr("hil.session.apply_realtime", fake_apply)
    from hil.runtime.kernel import Preemption

    kernel = Preemption("voluntary", "test kernel")
    monkeypatch.setattr("hil.cli.run_cmd.read_preemption", lambda: kernel)
    cfg = tmp_path / "rt.toml"
    cfg.write_text("[realtime]\nfifo_priority = 42\nfreeze_gc = false\n")
    argv = ["run", "--mode", "realtime", "--bus", "virtual", "--config", str(cfg)]
    assert main([*argv, "--duration", "0.1", "--no-log", "--out", str(tmp_path)]) == 0
    assert [s.fifo_priority for s in asked] == [42]
    out = capsys.readouterr().out
    assert "real-time settings: SCHED_FIFO priority 42: EPERM" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["realtime"][0]["applied"] is False
    assert summary["controller"]["loop"]["mode"] == "realtime"
    # and what the kernel lets a SCHED_FIFO loop expect (hil.runtime.kernel)
    assert "kernel preemption: voluntary (test kernel)" in out.splitlines()
    assert summary["kernel_preemption"] == "voluntary (test kernel)"


def test_real_time_summary_says_how_close_the_overruns_came_to_the_budget(
    tmp_path: Path,
) -> None:
    from hil.cli.run_cmd import render

    argv = ["run", "--mode", "realtime", "--bus", "virtual", "--duration", "0.1", "--no-log"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    ov = summary["controller"]["overruns"]
    assert ov["window_s"] == 10.0 and ov["budget"] == 50
    assert ov["missed"] == summary["controller"]["loop"]["overruns"]
    summary["controller"]["loop"]["overruns"] = 7
    summary["controller"]["overruns"] = {**ov, "missed": 7, "max_counted": 5}
    text = render(summary, tmp_path)
    assert "overruns 7 (at most 5 within 10 s, budget 50);" in text
    summary["controller"]["overruns"]["window_s"] = 0.0
    assert "overruns 7 (since start, budget 50);" in render(summary, tmp_path)
    summary["controller"]["loop"]["overruns"] = 0
    assert "overruns 0;" in render(summary, tmp_path)


def test_a_scenario_file_runs_for_its_own_duration_unless_told_otherwise(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`duration` in a scenario file is the run length; `--duration` and a config's
    `[scenario] duration` override it (in that order)."""
    scenario = tmp_path / "short.toml"
    scenario.write_text(
        'name = "short"\nduration = "0.3 s"\n[default]\n'
        'reference = { amplitude = "0.1 m", frequency = "0.1 Hz" }\n'
        'load = { amplitude = "0 N", frequency = "0.1 Hz" }\n'
    )
    config = tmp_path / "node.toml"
    config.write_text('[scenario]\nduration = "0.4 s"\n')
    base = ["run", "--scenario", str(scenario), "--bus", "virtual", "--no-log", "--json"]
    cases = [([], 0.3), (["--duration", "0.2"], 0.2), (["--config", str(config)], 0.4)]
    for extra, want in cases:
        assert main([*base, *extra, "--out", str(tmp_path / "out")]) == 0
        summary = json.loads(capsys.readouterr().out)
        assert summary["duration_s"] == pytest.approx(want)
        assert summary["controller"]["law_calls"] == round(want * 500)
    assert main([*base, "--config", str(config), "--duration", "0.2", "--out", str(tmp_path)]) == 0
    assert json.loads(capsys.readouterr().out)["duration_s"] == pytest.approx(0.2)


def test_the_resolved_duration_is_logged_and_passed_on_exactly(tmp_path: Path) -> None:
    """The log records the length the run had (a replay must not take it from a scenario
    file that may have changed since), and `hil run` hands its node processes the exact
    float."""
    import argparse

    from hil.cli.run_cmd import _node_argv
    from hil.logs.process_replay import recorded_config
    from hil.logs.reader import open_log
    from hil.nodeconfig import NodeConfig

    scenario = tmp_path / "short.toml"
    scenario.write_text(
        'name = "short"\nduration = "0.3 s"\n[default]\n'
        'reference = { amplitude = "0.1 m", frequency = "0.1 Hz" }\n'
        'load = { amplitude = "0 N", frequency = "0.1 Hz" }\n'
    )
    out = tmp_path / "out"
    assert main(["run", "--scenario", str(scenario), "--bus", "virtual", "--out", str(out)]) == 0
    with open_log(out / "controller.mcap") as log:
        cfg, _rig = recorded_config(log)
    assert cfg.scenario.duration == pytest.approx(0.3)
    ns = argparse.Namespace(config=None, rig=None, fault=[])
    argv = _node_argv("controller", ns, NodeConfig(), 12.3456789)
    assert argv[argv.index("--duration") + 1] == "12.3456789"
    assert float(argv[argv.index("--rate") + 1]) == NodeConfig().loop.rate
    assert main(["run", "--duration", "inf", "--bus", "virtual", "--out", str(out)]) == 1


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_an_embedded_run_safe_with_its_logs_complete(
    tmp_path: Path, sig: int
) -> None:
    """`timeout`, systemd or Ctrl-C stop `hil run`: the controller's last frames disable the
    valves, both logs are closed properly (they open without `hil log recover`), the summary
    is printed and written, and the exit status says which signal (128 + N)."""
    argv = ["run", "--bus", "virtual", "--duration", "600", "--out", str(tmp_path)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil.cli.main", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    growing = tmp_path / "controller.mcap"
    deadline = time.monotonic() + 120
    while not (growing.exists() and growing.stat().st_size > 200_000):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    name = signal.Signals(sig).name
    assert proc.returncode == 128 + sig, err
    assert f"error: run failed: stopped by {name}" in err
    assert "Traceback" not in err
    assert f"run: FAILED: stopped by {name}" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (summary["ok"], summary["reason"]) == (False, f"stopped by {name}")
    assert (summary["controller"]["mode"], summary["controller"]["fault"]) == ("SAFE", "NONE")
    with open_log(tmp_path / "controller.mcap") as log:
        cmds = [rec for _, _, rec in log.messages(["/decoded/VALVE_CMD_1"])]
        beats = [rec for _, _, rec in log.messages(["/decoded/CTRL_HEARTBEAT"])]
    assert any(c["Enable"] == 1 for c in cmds)  # it was running ...
    assert cmds[-1]["Enable"] == 0 and cmds[-1]["SpoolSetpoint"] == 0  # ... and stopped safe
    assert beats[-1]["State"] in (Mode.SAFE, "SAFE")
    with open_log(tmp_path / "emulator.mcap") as log:
        assert log.message_count > 0


def test_a_run_whose_sensor_never_comes_ends_and_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It ran forever in WAIT_SENSORS (memory growing); now it ends SAFE after the run's
    time plus the start-up allowance, and the summary says it never started."""
    args = ["run", "--duration", "0.1", "--bus", "virtual", "--no-log", "--out", str(tmp_path)]
    assert main([*args, "--fault", "dropout:POS_1"]) == 0
    out = capsys.readouterr().out
    assert "never RUNNING" in out
    summary = json.loads((tmp_path / "summary.json").read_text())
    ctl = summary["controller"]
    assert (ctl["mode"], ctl["started"], ctl["law_calls"]) == ("SAFE", False, 0)
    assert ctl["loop"]["steps"] < 10.2 * 500  # duration + start-up allowance (10 s)


def test_a_run_whose_leg_is_never_at_the_start_says_which(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A leg 5 cm from where the scenario starts it: never RUNNING, and the line says why."""
    args = ["run", "--duration", "0.1", "--no-log", "--out", str(tmp_path)]
    assert main([*args, "--fault", "offset:POS_2.Position=0.05"]) == 0
    out = capsys.readouterr().out
    assert "never RUNNING: a leg was never at the scenario's start (POS_2: leg 2 at 0.0" in out
    assert "(limits.start_tolerance 10 mm))" in out


def test_timeout_stops_an_in_process_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["run", "--duration", "600", "--bus", "virtual", "--no-log", "--out", str(tmp_path)]
    assert main([*args, "--timeout", "1"]) == 1
    assert "error: run failed: run exceeded 1 s" in capsys.readouterr().err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (summary["ok"], summary["reason"]) == (False, "run exceeded 1 s")
    assert summary["wall_s"] < 30
    # stopped between two steps with the valves safe (on a loaded machine the limit may
    # come before RUNNING: then the controller never enabled them)
    assert summary["controller"]["mode"] != "RUNNING"
    assert main([*args, "--timeout", "nan"]) == 1
    assert "error: --timeout: must be a finite time > 0 s" in capsys.readouterr().err


def test_a_log_that_fails_to_close_keeps_the_other_log_and_the_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The emulator's log on a full disk: one line naming it, exit 1; the controller's log is
    still closed complete and the summary written (they were lost before)."""
    (tmp_path / "emulator.mcap").symlink_to("/dev/full")
    args = ["run", "--duration", "0.3", "--bus", "virtual", "--out", str(tmp_path)]
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: writing log") and "emulator.mcap" in err[-1]
    assert "No space left on device" in err[-1]
    assert json.loads((tmp_path / "summary.json").read_text())["controller"]["mode"] == "SAFE"
    with open_log(tmp_path / "controller.mcap") as log:
        states = list(log.messages(["/controller/state"]))
    assert len(states) > 100


def test_the_summary_lists_only_what_exists_and_says_when_a_figure_has_no_samples() -> None:
    from hil.cli.run_cmd import render

    s = {
        "ok": False,
        "reason": "controller failed (exit status 1)",
        "embedded": False,
        "wall_s": 1.0,
        "logged": True,
        "mode": "realtime",
        "rate_hz": 500.0,
        "duration_s": 2.0,
        "controller": {"orientation": {"samples": 0, "settle_s": 10.0}},
        "emulator": {},
    }
    text = render(s, Path("/nonexistent-run"))
    assert "files: /nonexistent-run/summary.json" in text and ".mcap" not in text
    assert "no figures (the controller gave no summary)" in text
    assert "orientation error: no samples" in text


def test_require_safe_fails_a_run_that_ends_in_a_fault(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["run", "--duration", "0.3", "--bus", "virtual", "--no-log", "--out", str(tmp_path)]
    assert main([*args, "--require-safe"]) == 0
    assert main([*args, "--fault", "crc:PRES_3@0.1-0.12"]) == 0  # the run itself worked
    assert main([*args, "--fault", "crc:PRES_3@0.1-0.12", "--require-safe"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: --require-safe: the controller ended FAULT (PRES_3: CRC")


def test_the_summary_names_the_two_process_transport(tmp_path: Path) -> None:
    """A two-process run over another python-can interface than SocketCAN (udp_multicast,
    pcan, ...) said "SocketCAN" all the same."""
    from hil.cli.run_cmd import render

    argv = ["run", "--bus", "virtual", "--duration", "0.05", "--no-log", "--out", str(tmp_path)]
    assert main(argv) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interface"] == "virtual"
    assert "(one process, in-process bus," in render(summary, tmp_path)
    summary["embedded"] = False
    for interface, said in (
        ("socketcan", "SocketCAN"),
        ("udp_multicast", "python-can udp_multicast"),
    ):
        summary["interface"] = interface
        assert f"(two processes, {said}," in render(summary, tmp_path)
    del summary["interface"]  # a summary of an earlier version
    assert "(two processes, SocketCAN," in render(summary, tmp_path)


def test_a_run_that_never_started_prints_no_tracking_table(tmp_path: Path) -> None:
    """Zero-sample tracking figures (a controller never RUNNING) printed a table of zeros
    under an empty window list."""
    from hil.cli.run_cmd import render

    argv = ["run", "--bus", "virtual", "--duration", "0.05", "--no-log", "--out", str(tmp_path)]
    assert main(argv) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "tracking error [mm]" in render(summary, tmp_path)
    summary["controller"]["started"] = False
    summary["controller"]["tracking"] = {
        "max_abs_error_m": [0.0] * 4,
        "rms_error_m": [0.0] * 4,
        "max_abs_error_per_window_m": {},
    }
    text = render(summary, tmp_path)
    assert "never RUNNING" in text and "tracking error" not in text and "leg 1" not in text


def test_a_run_stopped_early_says_how_far_it_got(tmp_path: Path) -> None:
    """`--timeout 1` on a 20 s run said "20 s simulated"; it says how far the loop got."""
    from hil.cli.run_cmd import render

    loop: dict[str, Any] = {"mode": "lockstep", "steps": 2750}
    summary: dict[str, Any] = {
        "ok": False,
        "reason": "timeout",
        "embedded": True,
        "mode": "lockstep",
        "rate_hz": 500.0,
        "duration_s": 20.0,
        "wall_s": 1.0,
        "controller": {"loop": loop},
    }
    assert "500 Hz, 5.5 of 20 s simulated in 1.0 s wall" in render(summary, tmp_path)
    loop["steps"] = 10_012  # the whole scenario and its start
    assert "500 Hz, 20 s simulated in 1.0 s wall" in render(summary, tmp_path)


def test_an_operator_start_on_an_in_process_bus_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Nothing can press there: the run spun until --timeout, saying 'never got ready'."""
    cfg = tmp_path / "op.toml"
    cfg.write_text('[loop]\nstart = "operator"\nmode = "lockstep"\n')
    assert main(["run", "--config", str(cfg), "--bus", "virtual", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith('error: loop.start = "operator": nothing can press'), err
