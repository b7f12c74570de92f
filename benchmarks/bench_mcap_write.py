"""Sustained write throughput of raw frames: our MCAP `LogWriter` vs python-can's BLFWriter.

Usage::

    .venv/bin/python benchmarks/bench_mcap_write.py [--frames N] [--repeat R] [--out DIR]
        [--scenario S]

The same prebuilt `can.Message` objects (8-byte payloads, 8 identifiers, one bus) go to

- ``LogWriter.on_message_received`` (the `can.Listener` path) and ``LogWriter.log_frame``:
  *into the queue* = frames / time of the caller's loop (what the control loop pays);
  *onto disk* = frames / time from the first call until `close` returned (file finished);
- ``can.BLFWriter.on_message_received`` + ``stop`` (serialises and compresses in the caller).

The queue bound is set above N so nothing is dropped; the best of R runs is reported.

The *scenario mix* replays what both nodes of ``hil run --bus virtual`` hand to their logs in
``S`` simulated seconds of the paper scenario (recorded once with a `MemoryRecorder`: every
frame rx and tx, the state records, the events) into two `LogWriter` set up as
`hil.session.open_log` does (every DBC attached and decoded by the writer), one after the
other, with the writer thread serialising and with a writer process (``process=True``, what
``hil run`` uses). *On the loop's GIL* is the CPU time of the calls plus the writer thread
(close included): what the control loop shares its interpreter with; *child CPU* is the
writer process's. Per item = over the items written (``/decoded/*`` records included).
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

from hil.can.database import shipped_files
from hil.config import load_rig
from hil.logs.writer import LogWriter
from hil.nodeconfig import ROLES, NodeConfig, with_changes
from hil.runtime.recorder import MemoryRecorder
from hil.scenario import load_scenario
from hil.session import run_embedded


def _frames(n: int) -> list[can.Message]:
    t0 = time.time()
    return [
        can.Message(
            timestamp=t0 + i * 1e-4,
            arbitration_id=0x100 + i % 8,
            is_extended_id=False,
            data=(i & 0xFFFFFFFFFFFFFFFF).to_bytes(8, "little"),
            channel="vcan0",
        )
        for i in range(n)
    ]


def _mcap_listener(frames: list[can.Message], path: Path) -> tuple[float, float, int]:
    w = LogWriter(path, max_queue=len(frames) + 10)
    t0 = time.perf_counter()
    for msg in frames:
        w.on_message_received(msg)
    t1 = time.perf_counter()
    w.close()
    t2 = time.perf_counter()
    assert w.dropped == 0
    return t1 - t0, t2 - t0, path.stat().st_size


def _mcap_log_frame(frames: list[can.Message], path: Path) -> tuple[float, float, int]:
    rows = [(round(m.timestamp * 1e9), m.arbitration_id, bytes(m.data)) for m in frames]
    w = LogWriter(path, max_queue=len(frames) + 10)
    log = w.log_frame
    t0 = time.perf_counter()
    for t_ns, ident, data in rows:
        log("valves", t_ns, ident, data)
    t1 = time.perf_counter()
    w.close()
    t2 = time.perf_counter()
    assert w.dropped == 0
    return t1 - t0, t2 - t0, path.stat().st_size


def _blf(frames: list[can.Message], path: Path) -> tuple[float, float, int]:
    w = can.BLFWriter(str(path))
    t0 = time.perf_counter()
    for msg in frames:
        w.on_message_received(msg)
    t1 = time.perf_counter()
    w.stop()
    t2 = time.perf_counter()
    return t1 - t0, t2 - t0, path.stat().st_size


def _scenario_calls(duration_s: float) -> dict[str, MemoryRecorder]:
    """What both nodes of a lockstep paper-scenario run hand to their recorders."""
    cfg = with_changes(NodeConfig(), loop={"mode": "lockstep"}, scenario={"duration": duration_s})
    rig = load_rig(None)
    recs = {"emulator": MemoryRecorder(), "controller": MemoryRecorder()}
    run_embedded(cfg, rig, load_scenario("paper", rig.n_legs, duration_s), dict(recs))
    return recs


def _replay_items(rec: MemoryRecorder) -> list[tuple[Any, ...]]:
    """A node's recorder calls in time order, as ``(t_ns, kind, args)``."""
    items: list[tuple[Any, ...]] = [(t, 0, (b, m, t, tx)) for b, m, t, tx in rec.frames]
    items += [(t, 1, (topic, t, d)) for topic, t, d in rec.records]
    items += [(e[0], 2, e) for e in rec.events]
    items.sort(key=lambda it: it[0])  # stable: each node's order within one step is kept
    return items


def _scenario_log(path: Path, process: bool) -> LogWriter:
    """A log set up as `hil.session.open_log` does: every shipped DBC attached and decoded."""
    log = LogWriter(path, process=process)
    for role in ROLES:
        for dbc in shipped_files(role):
            log.add_dbc(dbc, role, decode=True)
    return log


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _mcap_scenario(
    calls: dict[str, list[tuple[Any, ...]]], out: Path, process: bool
) -> tuple[float, float, float, float, int, int]:
    """Both logs, one after the other.

    Returns caller s, wall s (to closed), writer thread CPU s, writer process CPU s, items
    written, bytes.
    """
    caller_s = wall_s = cpu_s = child_s = 0.0
    written = size = 0
    for name, items in calls.items():
        path = out / f"{name}.mcap"
        log = _scenario_log(path, process)
        hooks = (log.frame, log.record, log.event)
        k0 = _children_cpu_s()
        c0, t0, own0 = time.process_time(), time.perf_counter(), time.thread_time()
        for _t, kind, args in items:
            hooks[kind](*args)
        t1, own1 = time.perf_counter(), time.thread_time()
        log.close()
        # process CPU (all threads) minus this thread's: the writer thread's CPU time
        cpu_s += (time.process_time() - c0) - (own1 - own0)
        child_s += _children_cpu_s() - k0
        caller_s += t1 - t0
        wall_s += time.perf_counter() - t0
        assert log.dropped == 0 and log.errors == 0
        written += sum(log.written.values())
        size += path.stat().st_size
    return caller_s, wall_s, cpu_s, child_s, written, size


def main() -> None:
    """Run the benchmark and print one line per writer."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200_000, help="frames per run")
    ap.add_argument("--repeat", type=int, default=3, help="runs per writer (best is shown)")
    ap.add_argument("--out", default=None, help="directory for the files (default: a tmp dir)")
    ap.add_argument(
        "--scenario", type=float, default=4.0, help="simulated s of the scenario mix (0: skip)"
    )
    args = ap.parse_args()
    frames = _frames(args.frames)
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_mcap_"))
    out.mkdir(parents=True, exist_ok=True)
    cases: list[tuple[str, str, Callable[[list[can.Message], Path], tuple[float, float, int]]]] = [
        ("LogWriter.on_message_received", "a.mcap", _mcap_listener),
        ("LogWriter.log_frame", "b.mcap", _mcap_log_frame),
        ("can.BLFWriter", "c.blf", _blf),
    ]
    print(f"{args.frames} frames, best of {args.repeat}, {os.cpu_count()} CPUs, files in {out}")
    print(f"{'writer':32s} {'into queue/caller':>18s} {'onto disk':>14s} {'bytes/frame':>12s}")
    for name, fname, fn in cases:
        best = min((fn(frames, out / fname) for _ in range(args.repeat)), key=lambda r: r[1])
        caller_s, total_s, size = best
        print(
            f"{name:32s} {args.frames / caller_s:>12,.0f} fr/s {args.frames / total_s:>9,.0f} fr/s"
            f" {size / args.frames:>12.1f}"
        )
    if args.scenario > 0:
        steps = args.scenario * NodeConfig().loop.rate
        calls = {name: _replay_items(rec) for name, rec in _scenario_calls(args.scenario).items()}
        n_calls = sum(len(c) for c in calls.values())
        print(
            f"scenario mix, {args.scenario:g} s simulated ({steps:.0f} steps): {n_calls} recorder "
            f"calls into 2 logs, best of {args.repeat} (by loop-side CPU)"
        )
        for label, process in (("writer thread", False), ("writer process", True)):
            runs = [_mcap_scenario(calls, out, process) for _ in range(args.repeat)]
            caller_s, wall_s, cpu_s, child_s, written, size = min(runs, key=lambda r: r[2])
            loop_side = caller_s + cpu_s  # what shares the GIL with the loop
            print(
                f"  {label:14s} {written} items; on the loop's GIL {loop_side:5.2f} s = "
                f"{loop_side / steps * 1e6:4.0f} us/step (calls {caller_s / n_calls * 1e6:4.2f} "
                f"us each, thread {cpu_s / written * 1e6:4.2f} us/item); child CPU "
                f"{child_s / written * 1e6:4.2f} us/item; onto disk {written / wall_s:>7,.0f} "
                f"items/s; {size / written:4.1f} B/item"
            )


if __name__ == "__main__":
    main()
