"""``hil run`` over real SocketCAN: the launcher's two node processes under its supervisor.

`test_nodes.py` starts the nodes one by one; here `hil run` does it, as a user would, and is
then stopped by a signal half-way (what `timeout`, systemd or a CI runner do).
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest

from hil.logs.reader import open_log
from tests.vcan.nodeproc import START_TIMEOUT_S, NodeProcess
from tests.vcan.test_nodes import CONFIG

pytestmark = pytest.mark.vcan


def run_args(out: Path, duration: float) -> list[str]:
    return [
        "run",
        "--config",
        str(CONFIG),
        "--bus",
        "vcan0,vcan1",
        "--mode",
        "lockstep",
        "--duration",
        f"{duration:g}",
        "--out",
        str(out),
        "--json",
    ]


def node_pids(out: Path) -> list[int]:
    """Live node processes (``hil controller``/``hil emulator``) whose command line names
    ``out``: the nodes of that run, not its launcher (``hil run``, which names it too)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            argv = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        node = b"controller" in argv or b"emulator" in argv
        if node and b"hil.cli.main" in argv and str(out).encode() in argv:
            pids.append(int(proc.name))
    return pids


def printed_summary(run: NodeProcess) -> dict[str, object]:
    """The JSON summary `hil run --json` printed (after its exit)."""
    run.wait_line(lambda s: s == "}")  # the last line of the indented JSON
    text = "\n".join(run.lines)
    return dict(json.loads(text[text.index("{") :]))


def test_hil_run_supervises_both_nodes_over_socketcan(
    vcan_channels: tuple[str, str], tmp_path: Path
) -> None:
    run = NodeProcess(*run_args(tmp_path, 1.0))
    try:
        s = printed_summary(run)
        assert run.proc.wait(timeout=START_TIMEOUT_S) == 0, run.stderr()[-2000:]
    finally:
        run.close()
    assert s["ok"] is True and s["embedded"] is False, s
    ctl, emu = s["controller"], s["emulator"]
    assert isinstance(ctl, dict) and isinstance(emu, dict)
    assert (ctl["mode"], ctl["fault"]) == ("SAFE", "NONE"), ctl
    assert ctl["frames_rejected"] == 0 and emu["frames_rejected"] == 0
    for name in ("controller", "emulator"):
        with open_log(tmp_path / f"{name}.mcap") as log:
            assert sum(1 for _ in log.messages()) > 0
    assert node_pids(tmp_path) == []


def test_a_signal_to_hil_run_stops_both_nodes_and_keeps_their_logs(
    vcan_channels: tuple[str, str], tmp_path: Path
) -> None:
    run = NodeProcess(*run_args(tmp_path, 600.0))
    try:
        # both nodes up and the controller's log growing: the run is under way
        deadline = time.monotonic() + START_TIMEOUT_S
        growing = tmp_path / "controller.mcap"
        while time.monotonic() < deadline:
            size = growing.stat().st_size if growing.exists() else 0
            if len(node_pids(tmp_path)) == 2 and size > 100_000:
                break
            assert run.proc.poll() is None, run.stderr()[-2000:]
            time.sleep(0.2)
        else:
            pytest.fail("the run did not get under way")
        run.signal(signal.SIGTERM)
        s = printed_summary(run)
        assert run.proc.wait(timeout=120) == 128 + signal.SIGTERM
        err = run.stderr()
    finally:
        run.close()
    assert "error: run failed: stopped by SIGTERM" in err
    assert s["ok"] is False and s["reason"] == "stopped by SIGTERM"
    ctl, emu = s["controller"], s["emulator"]
    assert isinstance(ctl, dict) and isinstance(emu, dict)
    assert ctl["stopped_by_signal"] is True and emu["stopped_by_signal"] is True
    assert ctl["mode"] != "RUNNING"  # the controller left RUNNING: valves to the safe state
    assert node_pids(tmp_path) == []  # no node outlived the launcher
    # both logs were closed properly: complete files with their summary section
    for name in ("controller", "emulator"):
        with open_log(tmp_path / f"{name}.mcap") as log:
            assert sum(1 for _ in log.messages()) > 0
