"""Tests of the process supervisor with tiny Python children (real OS processes)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil.runtime.supervisor import Supervisor

PY = sys.executable

NODE = """
import json, os, signal, sys, time
name = sys.argv[1]
stop = False
def on_term(*_):
    global stop
    stop = True
signal.signal(signal.SIGTERM, on_term)
print("HIL-READY", name, flush=True)
if len(sys.argv) > 3:  # a folder to say "I am running" in, with the pid
    open(f"{sys.argv[3]}/{name}.pid", "w").write(str(os.getpid()))
mode = sys.argv[2]
if mode == "crash":
    sys.exit(3)
if mode == "finish":
    print("HIL-SUMMARY", json.dumps({"name": name}), flush=True)
    sys.exit(0)
while not stop:  # "serve": run until told to stop
    time.sleep(0.01)
print("HIL-SUMMARY", json.dumps({"name": name, "stopped": True}), flush=True)
"""


def child(name: str, mode: str) -> tuple[str, list[str]]:
    return name, [PY, "-c", NODE, name, mode]


def test_primary_finishing_stops_the_other_cleanly() -> None:
    sup = Supervisor(
        [child("emulator", "serve"), child("controller", "finish")],
        primary="controller",
        grace_s=5.0,
    )
    out = sup.run(timeout_s=30)
    assert out.ok, out.reason
    assert out.children["emulator"].summary == {"name": "emulator", "stopped": True}
    assert out.children["controller"].summary == {"name": "controller"}


def test_a_dying_child_fails_the_run_and_stops_the_other() -> None:
    sup = Supervisor(
        [child("emulator", "serve"), child("controller", "crash")],
        primary="controller",
        grace_s=5.0,
    )
    out = sup.run(timeout_s=30)
    assert not out.ok
    assert out.reason == "controller failed (exit status 3)"
    proc = out.children["emulator"].proc
    assert proc is not None and proc.poll() is not None  # stopped, not orphaned


def test_child_that_never_gets_ready() -> None:
    sup = Supervisor(
        [("mute", [PY, "-c", "import time; time.sleep(30)"])], ready_timeout_s=0.5, grace_s=1.0
    )
    out = sup.run(timeout_s=10)
    assert not out.ok
    assert "did not become ready" in out.reason


SUPERVISE = """
import json, sys
from hil.runtime.supervisor import Supervisor
node, piddir = sys.argv[1], sys.argv[2]
py = sys.executable
sup = Supervisor(
    [(n, [py, "-c", node, n, "serve", piddir]) for n in ("emulator", "controller")],
    primary="controller",
    grace_s=5.0,
)
out = sup.run(timeout_s=60)
print(json.dumps({"ok": out.ok, "reason": out.reason, "signum": out.signum,
                  "summaries": {n: c.summary for n, c in out.children.items()}}))
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_a_stop_signal_to_the_supervisor_stops_every_child(tmp_path: Path, sig: int) -> None:
    """`timeout`, systemd or Ctrl-C stop the supervisor: no node may be left running."""
    sup = subprocess.Popen(
        [PY, "-c", SUPERVISE, NODE, str(tmp_path)], stdout=subprocess.PIPE, text=True
    )
    pids: dict[str, int] = {}
    deadline = time.monotonic() + 30
    while len(pids) < 2 and time.monotonic() < deadline:
        for name in ("emulator", "controller"):
            f = tmp_path / f"{name}.pid"
            if name not in pids and f.exists() and f.read_text():
                pids[name] = int(f.read_text())
        time.sleep(0.02)
    assert len(pids) == 2, "the children did not start"
    sup.send_signal(sig)
    stdout, _ = sup.communicate(timeout=30)
    assert sup.returncode == 0
    out = json.loads(stdout.strip().splitlines()[-1])
    assert out["ok"] is False
    assert out["reason"] == f"stopped by {signal.Signals(sig).name}"
    assert out["signum"] == sig
    # each child was told to stop and had the time to print its summary (its log is closed)
    for name in pids:
        assert out["summaries"][name] == {"name": name, "stopped": True}
    for pid in pids.values():
        assert not _alive(pid), "a node outlived its supervisor"
