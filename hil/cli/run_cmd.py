"""``hil run``: the emulator and the controller together, with a one-screen summary.

On SocketCAN (``--bus vcan0`` or any channel pair) the two nodes run as two OS processes,
supervised: if one dies the other is stopped and the run is marked failed with the reason.
With ``--bus virtual`` — the default on a host without vcan0/vcan1 — both nodes run in this
process on an in-process bus (`hil.can.membus`; lockstep: alternating in one thread; real
time: one thread each), and the output says so. Either way each node leaves its MCAP log.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from pathlib import Path
from typing import Any

from hil.cli.node_args import add_node_options, host_has_vcan, node_config, out_dir
from hil.errors import ConfigError, NodeError
from hil.nodeconfig import NodeConfig
from hil.runtime.kernel import read_preemption
from hil.runtime.recorder import NullRecorder, Recorder
from hil.runtime.signals import StopSignals
from hil.runtime.supervisor import Supervisor
from hil.session import (
    apply_and_report,
    close_logs,
    keep_previous,
    load_inputs,
    open_log,
    run_embedded,
)
from plant_emulator.faults import FaultPlan

#: How long a node may take to stop (close its log) after SIGTERM before it is killed, s: a
#: slow machine (the VM of the vcan tests, ~25x slower) needs more than a few seconds.
STOP_GRACE_S = 30.0


def add_subparser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``hil run``."""
    p = sub.add_parser(
        "run",
        help="run emulator and controller together and summarise",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    add_node_options(p)
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="SPEC",
        help="fault to inject in the emulator (see `hil emulator --help`)",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=None,
        metavar="S",
        help="wall-clock limit for the whole run, s (default: none); past it the run stops "
        "(valves safe, logs closed) and fails",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument(
        "--require-safe",
        action="store_true",
        help="exit 2 unless the controller ended SAFE after RUNNING (a latched fault, or a "
        "run that never started, is then a failure; for CI and integration tests)",
    )
    p.set_defaults(func=_run)


def _node_argv(
    kind: str, args: argparse.Namespace, cfg: NodeConfig, duration_s: float
) -> list[str]:
    argv = [
        sys.executable,
        "-m",
        "hil.cli.main",
        kind,
        "--bus",
        f"{cfg.buses.valves.channel},{cfg.buses.sensors.channel}",
        "--interface",
        cfg.buses.valves.interface,
        "--mode",
        cfg.loop.mode,
        "--rate",
        repr(cfg.loop.rate),
        "--duration",
        repr(duration_s),
        "--scenario",
        cfg.scenario.name,
        "--out",
        cfg.log.dir,
    ]
    if args.config:
        argv += ["--config", args.config]
    if args.rig:
        argv += ["--rig", args.rig]
    if cfg.plant != "legs":
        argv += ["--plant", cfg.plant]
    if not cfg.log.enabled:
        argv.append("--no-log")
    if kind == "emulator":
        for f in args.fault:
            argv += ["--fault", f]
    return argv


def _run(args: argparse.Namespace) -> int:
    if args.bus is None and not args.config:
        args.bus = "vcan0" if host_has_vcan() else "virtual"
    if args.mode is None and args.bus == "virtual":
        args.mode = "lockstep"
    cfg = node_config(args)
    out = out_dir(cfg)
    embedded = cfg.buses.valves.interface == "virtual"
    if embedded and cfg.loop.start == "operator":
        raise ConfigError(
            'loop.start = "operator": nothing can press the reset button on an in-process '
            'bus; run on vcan (and press with `hil reset`) or set start = "auto"'
        )
    faults = FaultPlan.parse(args.fault)  # bad specs fail here, before anything starts
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout > 0):
        raise ConfigError(f"--timeout: must be a finite time > 0 s, got {args.timeout:g}")
    cfg, rig, scenario = load_inputs(cfg)
    t0 = time.monotonic()
    close_error: BaseException | None = None
    if embedded:
        print(
            "note: no SocketCAN bus given (or none on this host): both nodes run in this "
            "process on an in-process CAN bus",
            file=sys.stderr,
        )
        with StopSignals() as signals:  # a signal ends the loop: valves safe, logs closed
            timer = None
            if args.timeout is not None:
                why = f"run exceeded {args.timeout:g} s"
                timer = threading.Timer(args.timeout, signals.stop, (why,))
                timer.daemon = True
                timer.start()
            logs: dict[str, Recorder] = {}
            try:
                if cfg.log.enabled:
                    for name in ("emulator", "controller"):
                        logs[name] = open_log(
                            cfg,
                            name,
                            out,
                            cfg.rig or None,
                            {"mode": cfg.loop.mode, "embedded": "true"},
                            pumped=True,  # the loop forwards its logs (`hil.session._alternate`)
                        )
                realtime: list[dict[str, Any]] = []
                if cfg.loop.mode == "realtime":  # [realtime] applies to this process too
                    realtime = apply_and_report(
                        cfg, logs.get("controller", NullRecorder()), logs.values()
                    )
                result = run_embedded(
                    cfg,
                    rig,
                    scenario,
                    logs,
                    faults,
                    progress=_progress if sys.stderr.isatty() else None,
                    stop=signals.event,
                )
                if realtime:
                    result["realtime"] = realtime
            finally:
                if timer is not None:
                    timer.cancel()
                close_error = close_logs(logs.values())  # every one, whatever fails
        signum = signals.signum
        ok, reason = not signals.reason, signals.reason or "ok"
    else:
        sup = Supervisor(
            [
                # the controller first: it listens before the emulator's first frames
                ("controller", _node_argv("controller", args, cfg, scenario.duration_s)),
                ("emulator", _node_argv("emulator", args, cfg, scenario.duration_s)),
            ],
            primary="controller",
            grace_s=STOP_GRACE_S,
        )
        outcome = sup.run(timeout_s=args.timeout)
        result = {name: c.summary or {} for name, c in outcome.children.items()}
        ok, reason, signum = outcome.ok, outcome.reason, outcome.signum
    wall = time.monotonic() - t0
    summary = {
        "ok": ok,
        "reason": reason,
        "embedded": embedded,
        "interface": cfg.buses.valves.interface,
        "wall_s": wall,
        "logged": cfg.log.enabled,
        "mode": cfg.loop.mode,
        "rate_hz": cfg.loop.rate,
        "duration_s": scenario.duration_s,
        **result,
    }
    if cfg.loop.mode == "realtime":  # what a SCHED_FIFO loop can expect (hil.runtime.kernel)
        summary["kernel_preemption"] = read_preemption().describe()
    keep_previous(Path(out) / "summary.json")
    (Path(out) / "summary.json").write_text(json.dumps(summary, indent=2))
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(render(summary, out))
    if close_error is not None:  # the summary is out: now the log's failure
        raise close_error
    if signum is not None:  # both nodes were stopped and their logs closed: say so, as 128+N
        print(f"error: run failed: {reason}", file=sys.stderr)
        return 128 + signum
    if not ok:
        raise NodeError(f"run failed: {reason}")
    ctl = result.get("controller", {})
    if args.require_safe and (ctl.get("mode") != "SAFE" or not ctl.get("started", False)):
        why = ctl.get("fault_detail") or ("never RUNNING" if not ctl.get("started") else "")
        print(
            f"error: --require-safe: the controller ended {ctl.get('mode', '?')}"
            + (f" ({why})" if why else ""),
            file=sys.stderr,
        )
        return 2
    return 0


def _progress(t_s: float) -> None:
    print(f"\r  simulated {t_s:6.1f} s", end="", file=sys.stderr, flush=True)


def _transport(s: dict[str, Any]) -> str:
    """The two-process run's python-can interface as the summary names it (summaries written
    before the field existed were all SocketCAN)."""
    interface = str(s.get("interface", "socketcan"))
    return "SocketCAN" if interface == "socketcan" else f"python-can {interface}"


def _simulated(s: dict[str, Any], ctl: dict[str, Any]) -> str:
    """``40 s simulated``: the scenario's time, or, for a run stopped before its end (a signal,
    ``--timeout``, a node that died), how far the controller's loop got of it."""
    steps = ctl.get("loop", {}).get("steps")
    if isinstance(steps, int):
        ran_s = steps / s["rate_hz"]
        if ran_s < s["duration_s"]:
            return f"{ran_s:.1f} of {s['duration_s']:g} s simulated"
        if ran_s > s["duration_s"] + 1.0:  # a reset started the scenario over, a late start
            return f"{ran_s:.1f} s simulated ({s['duration_s']:g} s scenario)"
    return f"{s['duration_s']:g} s simulated"


def _never_started(ctl: dict[str, Any]) -> str:
    """Why a run never reached RUNNING, from the controller's ``waiting_for``."""
    why = str(ctl.get("waiting_for") or "")
    if ctl.get("fault") not in (None, "NONE"):  # it got ready, and faulted before RUNNING
        return "a fault came first"
    if why.startswith("the operator's start"):
        return f"every device was ready; it waited for {why}"
    if "limits.start_tolerance" in why:  # the start gate (controller/node.py _start_offset)
        return f"a leg was never at the scenario's start ({why})"
    return "the sensors or valves never got ready" + (f" (last: {why})" if why else "")


def render(s: dict[str, Any], out: Path) -> str:
    """The one-screen summary."""
    ctl, emu = s.get("controller", {}), s.get("emulator", {})
    where = "one process, in-process bus" if s["embedded"] else "two processes, " + _transport(s)
    lines = [
        f"run: {'OK' if s['ok'] else 'FAILED: ' + s['reason']}  ({where}, {s['mode']}, "
        f"{s['rate_hz']:g} Hz, {_simulated(s, ctl)} in {s['wall_s']:.1f} s wall)",
        f"controller: final state {ctl.get('mode', '?')}, fault {ctl.get('fault', '?')}"
        + (f" ({ctl['fault_detail']})" if ctl.get("fault_detail") else "")
        + ("" if ctl.get("started", True) else " - never RUNNING: " + _never_started(ctl)),
    ]
    if ctl.get("valve_runaway"):  # whatever fault is latched: a driver ignoring the disables
        lines.append(f"valve runaway: {ctl['valve_runaway']}")
    tr = ctl.get("tracking", {})
    windows = tr.get("max_abs_error_per_window_m", {})
    if tr.get("max_abs_error_m") and windows:  # no window: no sample (never RUNNING)
        names = list(windows)
        lines.append(
            "tracking error [mm]   max |e|     RMS   max |e| per window ("
            + ", ".join(f"{w} s" for w in names)
            + ")"
        )
        for i, (mx, rms) in enumerate(zip(tr["max_abs_error_m"], tr["rms_error_m"], strict=True)):
            per = "  ".join(f"{windows[w][i] * 1e3:9.3f}" for w in names)
            lines.append(f"  leg {i + 1}            {mx * 1e3:9.3f} {rms * 1e3:8.3f}   {per}")
    lines += _orientation_lines(ctl, emu)
    for name, node in (("controller", ctl), ("emulator", emu)):
        lines.append(
            f"{name} frames: sent {node.get('frames_sent', 0)}, received "
            f"{node.get('frames_received', 0)}, rejected {node.get('frames_rejected', 0)}"
            + (f" {node['rejected_by_reason']}" if node.get("rejected_by_reason") else "")
        )
    loop = ctl.get("loop", {})
    if loop.get("mode") == "realtime":
        cyc, late = loop.get("cycle_us", {}), loop.get("lateness_us", {})
        ov = ctl.get("overruns", {})
        window = ov.get("window_s", 0.0)
        within = (
            f"at most {ov.get('max_counted', 0)} within {window:g} s" if window else "since start"
        )
        most = f" ({within}, budget {ov.get('budget', 0)})" if loop.get("overruns", 0) else ""
        lines.append(
            f"controller loop: {loop.get('steps', 0)} cycles, overruns "
            f"{loop.get('overruns', 0)}{most}; cycle p50/p99/max {cyc.get('p50_us', 0):.0f}/"
            f"{cyc.get('p99_us', 0):.0f}/{cyc.get('max_us', 0):.0f} us; lateness "
            f"p99/max {late.get('p99_us', 0):.0f}/{late.get('max_us', 0):.0f} us"
        )
    elif loop.get("mode") == "lockstep":
        lines.append(
            f"controller loop: lockstep, {loop.get('steps', 0)} steps, peer timeouts "
            f"{loop.get('peer_timeouts', 0)}"
        )
    else:  # the controller gave no summary (it failed)
        lines.append("controller loop: no figures (the controller gave no summary)")
    if s.get("realtime"):
        done = "; ".join(f"{r['setting']}: {r['detail']}" for r in s["realtime"])
        lines.append(f"real-time settings: {done}")
    if s.get("kernel_preemption"):
        lines.append(f"kernel preemption: {s['kernel_preemption']}")
    files = [Path(out) / "summary.json"]
    if s.get("logged") is not False:  # the logs that exist (a failed run may have none)
        files += [p for n in ("controller", "emulator") if (p := Path(out) / f"{n}.mcap").exists()]
    lines.append("files: " + ", ".join(str(f) for f in files))
    return "\n".join(lines)


def _orientation_lines(ctl: dict[str, Any], emu: dict[str, Any]) -> list[str]:
    """Orientation tracking (FK of the measured legs) and internal force, when present."""
    lines: list[str] = []
    o = ctl.get("orientation")
    if o and not o.get("samples"):  # a run shorter than the settling time
        lines.append(
            f"orientation error: no samples (the run is shorter than its {o.get('settle_s', 0):g} "
            "s settling time)"
        )
    elif o:
        mx, rms = o.get("max_abs_error_deg", []), o.get("rms_error_deg", [])
        lines.append(
            f"orientation error [deg] after {o.get('settle_s', 0):g} s (FK of measured legs, "
            f"{o.get('samples', 0)} samples):   max      RMS"
        )
        for axis, a, b in zip(o.get("axes", []), mx, rms, strict=False):
            lines.append(f"  {axis:<6}               {a:9.4f} {b:8.4f}")
        lines.append(
            f"  FK residual max {o.get('fk_residual_max_m', 0) * 1e3:.3g} mm (sensor "
            f"consistency), FK failures {o.get('fk_failures', 0)}"
        )
    plat = emu.get("platform")
    if plat:
        lines.append(
            f"platform: max |internal force| {plat.get('internal_force_max_n', 0):.1f} N, "
            f"travel events {plat.get('travel_events', 0)}"
        )
    return lines
