"""``hil log replay`` onto real SocketCAN: each recorded bus to its own vcan, one direction.

A log with frames of both buses in both directions is replayed by the command (a child
process, as a user runs it) with ``--bus valves=vcan0 --bus sensors=vcan1 --direction tx``;
receivers on the two interfaces must get exactly the logging node's own frames of their bus,
in log order, with their IDs, payloads and flags.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import can
import pytest

from hil.logs.writer import LogWriter
from tests.vcan.conftest import CHECKOUT

pytestmark = pytest.mark.vcan

#: (bus, id, payload, tx, extended) of the log, every 1 ms, the buses interleaved.
FRAMES = [
    (
        "valves" if k % 3 else "sensors",
        0x100 + k,
        bytes([k, 255 - k]) * (k % 5),
        k % 4 != 1,
        k % 7 == 0,
    )
    for k in range(120)
]
#: The slowest the command may take in the VM (imports are slow there; the replay is 12 ms).
RUN_TIMEOUT_S = 300.0


def _write_log(path: Path) -> None:
    with LogWriter(path) as w:
        for k, (bus, ident, data, tx, ext) in enumerate(FRAMES):
            w.log_frame(bus, (k + 1) * 1_000_000, ident, data, rx=not tx, extended=ext)


def _receiver(channel: str) -> can.BusABC:
    bus = can.Bus(interface="socketcan", channel=channel)
    sock = getattr(bus, "socket", None)
    if sock is not None:  # room for the whole replay while this process waits for the child
        for option in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
            if option is not None:
                try:
                    sock.setsockopt(socket.SOL_SOCKET, option, 4 << 20)
                    break
                except OSError:
                    continue
    return bus


def _drain(bus: can.BusABC, expected: int) -> list[can.Message]:
    got: list[can.Message] = []
    while len(got) < expected:
        msg = bus.recv(timeout=30.0)
        if msg is None:
            break
        got.append(msg)
    extra = bus.recv(timeout=0.5)  # nothing else may come
    if extra is not None:
        got.append(extra)
    return got


def test_replay_sends_each_bus_to_its_channel_and_one_direction(
    vcan_channels: tuple[str, str], tmp_path: Path
) -> None:
    log = tmp_path / "both.mcap"
    _write_log(log)
    ch_valves, ch_sensors = vcan_channels
    with _receiver(ch_valves) as rx_valves, _receiver(ch_sensors) as rx_sensors:
        argv = [sys.executable, "-m", "hil.cli.main", "log", "replay", str(log), "--speed", "10"]
        argv += ["--bus", f"valves={ch_valves}", "--bus", f"sensors={ch_sensors}"]
        argv += ["--direction", "tx", "--json"]
        done = subprocess.run(
            argv, cwd=CHECKOUT, capture_output=True, text=True, timeout=RUN_TIMEOUT_S, check=False
        )
        assert done.returncode == 0, done.stderr
        for bus, rx in (("valves", rx_valves), ("sensors", rx_sensors)):
            want = [f for f in FRAMES if f[0] == bus and f[3]]
            got = _drain(rx, len(want))
            assert [(m.arbitration_id, bytes(m.data), m.is_extended_id) for m in got] == [
                (ident, data, ext) for _, ident, data, _, ext in want
            ], bus
    report = json.loads(done.stdout)
    assert report["sent"] == sum(1 for f in FRAMES if f[3]), report
