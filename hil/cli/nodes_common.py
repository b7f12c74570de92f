"""Running one node process: signals, log, loop, readiness and summary lines."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from controller.node import ControllerNode
from hil.cli.node_args import out_dir
from hil.config import RigParams
from hil.nodeconfig import NodeConfig
from hil.runtime.loop import close_all
from hil.runtime.recorder import EventEcho, Recorder
from hil.runtime.signals import StopSignals
from hil.session import (
    LOG_NOT_READY,
    apply_and_report,
    close_logs,
    keep_previous,
    open_log,
    print_ready,
    print_summary,
    ready_logs,
    run_node,
    stop_safely,
)
from plant_emulator.node import EmulatorNode

NodeFactory = Callable[[RigParams, Recorder], ControllerNode | EmulatorNode]


def serve(
    name: str, cfg: NodeConfig, rig: RigParams, make: NodeFactory, meta: dict[str, str]
) -> int:
    """Open the log, build the node, run its loop until done or SIGINT/SIGTERM/SIGHUP,
    summarise.

    On every way out (normal end, signal, error) the controller leaves the valves safe
    (`ControllerNode.safe_stop`) and the log is closed properly, so no logged data is lost;
    the summary goes to stdout and ``<log dir>/<name>-summary.json``.
    """
    with StopSignals() as signals:
        stop = signals.event
        out = out_dir(cfg) if cfg.log.enabled else Path(cfg.log.dir)
        # in real time the loop itself forwards the log to its writer process, in its slack
        log = open_log(cfg, name, out, cfg.rig or None, meta, pumped=cfg.loop.mode == "realtime")
        pump = getattr(log, "pump", None)
        rec = EventEcho(log)
        node: ControllerNode | EmulatorNode | None = None
        try:
            node = make(rig, rec)
            rt = apply_and_report(cfg, rec, [log])
            # in real time its writer process starts first, not beside the loop's first cycles
            if cfg.loop.mode == "realtime" and ready_logs([log], stop=stop):
                rec.event(0, "WARNING", "log", LOG_NOT_READY)
            print_ready(name)
            loop = run_node(node, cfg, stop, [pump] if callable(pump) else [])
        finally:
            if node is not None:
                stop_safely(node)  # the valves safe before the log closes, on every way out
                close_all(node.buses.values())
            close_error = close_logs([log])
    summary: dict[str, Any] = {
        **node.summary(),
        "loop": loop,
        "realtime": rt,
        "stopped_by_signal": stop.is_set(),
    }
    if cfg.log.enabled:
        keep_previous(out / f"{name}-summary.json")
        (out / f"{name}-summary.json").write_text(json.dumps(summary, indent=2))
    print_summary(summary)
    if close_error is not None:  # the summary is out: now the log's failure, one line
        raise close_error
    return 0
