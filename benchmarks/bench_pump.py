"""How the lockstep loop hands its logs to the writer processes: wall time per variant.

Usage::

    .venv/bin/python benchmarks/bench_pump.py [--duration S] [--rounds N]
        [--variants threads,pumped:1,pumped:10,...]

The embedded lockstep paper run of ``hil run --bus virtual`` (`hil.session.run_embedded`,
both MCAP logs from `hil.session.open_log`), once per variant and round, each run in a fresh
process, the variants alternating so that all see the same host:

- ``threads``: each log's forwarding thread pickles and pipes (``pumped=False``, as before
  session 3);
- ``pumped:K``: the loop pumps both logs every K steps (`LogWriter.pump(block=True)`;
  ``hil.session.LOCKSTEP_PUMP_STEPS`` is 10);
- ``nolog``: logging off;
- ``queue``: recorders that only queue the items (the calls' own cost, nothing sent).

Prints the minimum and median wall time of the loop per variant (the minimum is the robust
figure on a noisy host).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from collections import deque
from pathlib import Path
from typing import Any

from _common import machine

DEFAULT_VARIANTS = "threads,pumped:1,pumped:5,pumped:10,pumped:25,nolog,queue"


class _QueueOnly:
    """A `Recorder` that builds the queue items as `LogWriter` does, and drops them."""

    def __init__(self) -> None:
        self.q: deque[tuple[Any, ...]] = deque()

    def frame(self, bus: str, msg: Any, t_ns: int, tx: bool) -> None:
        flags = (
            msg.is_extended_id
            | msg.is_fd << 1
            | msg.bitrate_switch << 2
            | msg.error_state_indicator << 3
            | msg.is_error_frame << 4
            | msg.is_remote_frame << 5
            | bool(tx) << 6
        )
        channel = "" if msg.channel is None else str(msg.channel)
        self.q.append((0, bus, channel, t_ns, msg.arbitration_id, bytes(msg.data), flags, msg.dlc))
        if len(self.q) > 512:
            self.q.clear()

    def record(self, topic: str, t_ns: int, data: dict[str, Any]) -> None:
        self.q.append((1, topic, t_ns, data))

    def event(self, t_ns: int, level: str, name: str, message: str) -> None:
        self.q.append((2, t_ns, level, name, message))


def _one(variant: str, duration: float) -> float:
    """Run the scenario once with ``variant``; the loop's wall time, s."""
    import hil.session as session
    from hil.config import load_rig
    from hil.nodeconfig import NodeConfig, with_changes
    from hil.runtime.recorder import Recorder
    from hil.scenario import load_scenario

    out = Path(tempfile.mkdtemp(prefix="bench_pump_"))
    cfg = with_changes(
        NodeConfig(),
        loop={"mode": "lockstep"},
        scenario={"duration": duration},
        log={"dir": str(out), "enabled": variant not in ("nolog", "queue")},
    )
    rig = load_rig(None)
    scenario = load_scenario("paper", rig.n_legs, duration)
    logs: dict[str, Recorder] = {}
    if variant == "queue":
        logs = {name: _QueueOnly() for name in ("emulator", "controller")}
    elif variant != "nolog":
        pumped = variant.startswith("pumped:")
        if pumped:
            session.LOCKSTEP_PUMP_STEPS = int(variant.split(":", 1)[1])
        for name in ("emulator", "controller"):
            logs[name] = session.open_log(cfg, name, out, None, {"bench": "pump"}, pumped=pumped)
    t0 = time.perf_counter()
    try:
        session.run_embedded(cfg, rig, scenario, logs)
        return time.perf_counter() - t0
    finally:
        error = session.close_logs(logs.values())
        if error is not None:  # every log closed first (`close_logs`), then its failure
            raise error


def main() -> None:
    """Alternate the variants ``--rounds`` times and print min / median per variant."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--rounds", type=int, default=5, help="runs per variant")
    ap.add_argument("--variants", default=DEFAULT_VARIANTS, help="comma-separated variants")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)  # child: run one variant
    args = ap.parse_args()
    if args.one is not None:
        print(f"{_one(args.one, args.duration):.4f}")
        return
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    for v in variants:
        if not (v in ("threads", "nolog", "queue") or v.startswith("pumped:")):
            sys.exit(f"error: unknown variant {v!r} (threads, pumped:K, nolog, queue)")
    walls: dict[str, list[float]] = {v: [] for v in variants}
    for _ in range(args.rounds):
        for v in variants:
            cmd = [sys.executable, __file__, "--one", v, "--duration", str(args.duration)]
            done = subprocess.run(cmd, capture_output=True, text=True, check=True)
            walls[v].append(float(done.stdout.strip().splitlines()[-1]))
    print(
        f"bench_pump: lockstep paper run {args.duration:g} s, {args.rounds} alternating rounds; "
        f"{machine()}"
    )
    for v, w in walls.items():
        print(f"  {v:11s} loop wall min {min(w):6.2f} s  median {statistics.median(w):6.2f} s")


if __name__ == "__main__":
    main()
