"""Running one node process: signals, log, loop, readiness and summary lines."""

from __future__ import annotations

import json
import signal
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from controller.node import ControllerNode
from hil.config import RigParams
from hil.nodeconfig import NodeConfig
from hil.runtime.loop import close_all
from hil.runtime.recorder import EventEcho, Recorder
from hil.session import (
    LOG_NOT_READY,
    apply_and_report,
    open_log,
    print_ready,
    print_summary,
    ready_logs,
    run_node,
)
from plant_emulator.node import EmulatorNode

NodeFactory = Callable[[RigParams, Recorder], ControllerNode | EmulatorNode]


def serve(
    name: str, cfg: NodeConfig, rig: RigParams, make: NodeFactory, meta: dict[str, str]
) -> int:
    """Open the log, build the node, run its loop until done or SIGINT/SIGTERM, summarise.

    The log is closed properly on every way out (normal end, signal, error), so no logged data
    is lost; the summary goes to stdout and ``<log dir>/<name>-summary.json``.
    """
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    out = Path(cfg.log.dir)
    # in real time the loop itself forwards the log to its writer process, in its slack
    log = open_log(cfg, name, out, cfg.rig or None, meta, pumped=cfg.loop.mode == "realtime")
    pump = getattr(log, "pump", None)
    rec = EventEcho(log)
    node: ControllerNode | EmulatorNode | None = None
    try:
        node = make(rig, rec)
        rt = apply_and_report(cfg, rec)
        # in real time its writer process starts first, not beside the loop's first cycles
        if cfg.loop.mode == "realtime" and ready_logs([log], stop=stop):
            rec.event(0, "WARNING", "log", LOG_NOT_READY)
        print_ready(name)
        loop = run_node(node, cfg, stop, [pump] if callable(pump) else [])
        summary: dict[str, Any] = {
            **node.summary(),
            "loop": loop,
            "realtime": rt,
            "stopped_by_signal": stop.is_set(),
        }
    finally:
        if node is not None:
            close_all(node.buses.values())
        close = getattr(log, "close", None)
        if callable(close):
            close()
        for s, h in old.items():
            signal.signal(s, h)
    if cfg.log.enabled:
        (out / f"{name}-summary.json").write_text(json.dumps(summary, indent=2))
    print_summary(summary)
    return 0
