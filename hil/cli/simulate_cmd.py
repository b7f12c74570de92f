"""``hil simulate``: the paper's closed-loop run offline (plant emulator + sampled law).

Writes ``trace.csv`` (t, y_ref, y, e, u, xv, p1, p2 in SI units), ``summary.json`` (error per
window, max spool, parameters, gains), ``tracking.png`` and ``error.png`` (Figs. 7 and 8) to
``--out`` and prints the error table.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from controller.discrete import MAX_DELAY_SAMPLES
from hil.config import load_rig
from hil.errors import ConfigError
from hil.plots import plot_error, plot_tracking
from hil.simulation import SimulationResult, simulate_paper

SCENARIOS = ("paper",)
#: Longest offline simulation, s (its traces are arrays of the whole run).
MAX_SIMULATE_S = 86_400.0
TRACE_COLUMNS = (
    ("t", "s"),
    ("y_ref", "m"),
    ("y", "m"),
    ("e", "m"),
    ("u", "m"),
    ("xv", "m"),
    ("p1", "Pa"),
    ("p2", "Pa"),
)


def add_subparser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``hil simulate``."""
    p = sub.add_parser(
        "simulate",
        help="run the paper's leg-1 tracking offline and write traces, summary and figures",
        description="Closed loop of the plant emulator and the sampled LQR law: y_r = "
        "2 sin(pi/4 t) m, F_L = 6000 sin(pi/4 t) N (paper Sec. 5).",
    )
    p.add_argument("--scenario", default="paper", help="scenario name (only 'paper')")
    p.add_argument(
        "--duration",
        type=float,
        default=40.0,
        metavar="S",
        help="simulated time, s (default %(default)g)",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=1000.0,
        metavar="HZ",
        help="controller rate, Hz (default %(default)g)",
    )
    p.add_argument(
        "--delay",
        type=int,
        default=1,
        metavar="N",
        help="transport delay, controller samples (default %(default)s)",
    )
    p.add_argument(
        "--design",
        choices=("discrete", "naive"),
        default="discrete",
        help="discrete: designed for the rate and delay; naive: continuous gains sampled "
        "(default %(default)s)",
    )
    p.add_argument(
        "--spool",
        choices=("ideal", "second_order", "rig"),
        default="ideal",
        help="plant spool model: ideal (the paper's u = x_v), second_order, or the rig file's "
        "(default %(default)s; `hil design --spool` defaults to rig)",
    )
    p.add_argument(
        "--valve-model",
        choices=("paper", "plant"),
        default="paper",
        help="controller's orifice law: paper (exact square root) or plant, matched to the "
        "emulator's laminar regularisation (default %(default)s)",
    )
    p.add_argument("--rig", metavar="TOML", help="rig file overlaid on the shipped parameters")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.set_defaults(func=_run)


def _check(args: argparse.Namespace) -> None:
    if args.scenario not in SCENARIOS:
        raise ConfigError(
            f"--scenario: unknown scenario {args.scenario!r} (known: {', '.join(SCENARIOS)})"
        )
    # the offline simulation holds the whole run in arrays: at most a day at 1 kHz
    if not (math.isfinite(args.duration) and 0 < args.duration <= MAX_SIMULATE_S):
        raise ConfigError(
            f"--duration: must be > 0 and <= {MAX_SIMULATE_S:g} s, got {args.duration:g}"
        )
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise ConfigError(f"--rate: must be > 0 Hz, got {args.rate:g}")
    if not 0 <= args.delay <= MAX_DELAY_SAMPLES:
        raise ConfigError(f"--delay: must be 0..{MAX_DELAY_SAMPLES} samples, got {args.delay}")


def _out_dir(path: str) -> Path:
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise ConfigError(f"--out: cannot write to {out} ({err.strerror or err})") from err
    return out


def write_trace(path: Path, r: SimulationResult) -> None:
    """``trace.csv``: one row per controller tick, header ``name [unit]``."""
    cols = np.column_stack([getattr(r, name) for name, _ in TRACE_COLUMNS])
    header = ",".join(f"{name} [{unit}]" for name, unit in TRACE_COLUMNS)
    np.savetxt(path, cols, delimiter=",", header=header, comments="", fmt="%.9g")


def summary(r: SimulationResult) -> dict[str, Any]:
    """The JSON summary of a run."""
    g = r.gains
    return {
        "windows": [
            {
                "start_s": w.start_s,
                "end_s": w.end_s,
                "max_abs_error_m": w.max_abs_e_m,
                "rms_error_m": w.rms_e_m,
            }
            for w in r.windows
        ],
        "max_spool_m": r.max_spool_m,
        "max_spool_command_m": float(np.max(np.abs(r.u))),
        "clamp_events": r.clamp_events,
        "wall_time_s": r.wall_time_s,
        "parameters": r.parameters,
        "gains": {
            "method": g.method,
            "Ts_s": g.Ts,
            "delay_samples": g.delay_samples,
            "K_b": g.K_b.tolist(),
            "K_c": g.K_c.tolist(),
            "K_d": g.K_d.tolist(),
            "K_a": g.K_a.tolist(),
            "F": g.F.tolist(),
        },
    }


def _run(args: argparse.Namespace) -> int:
    _check(args)
    out = _out_dir(args.out)
    rig = load_rig(args.rig)
    r = simulate_paper(
        rig,
        duration_s=args.duration,
        rate_hz=args.rate,
        delay_samples=args.delay,
        design=args.design,
        spool_model=None if args.spool == "rig" else args.spool,
        valve_model=args.valve_model,
    )
    write_trace(out / "trace.csv", r)
    (out / "summary.json").write_text(json.dumps(summary(r), indent=2) + "\n")
    label = f"{args.design} design, {args.rate:g} Hz, delay {args.delay}"
    if args.valve_model != "paper":
        label += f", {args.valve_model} valve model"
    plot_tracking(r.t, r.y_ref, r.y, out / "tracking.png", f"Stroke tracking (leg 1, {label})")
    plot_error(
        r.t,
        r.e,
        out / "error.png",
        f"Tracking error (leg 1, {label})",
        detail_from_s=20.0 if r.t[-1] > 25.0 else None,
    )
    print(f"paper scenario, {label}, {r.parameters['spool_model']} spool, {r.t[-1]:g} s")
    print(f"{'window (s)':>12} {'max |e| (mm)':>13} {'RMS e (mm)':>11}")
    for w in r.windows:
        span = f"{w.start_s:g}-{min(w.end_s, float(r.t[-1])):g}"
        print(f"{span:>12} {w.max_abs_e_m * 1e3:13.3f} {w.rms_e_m * 1e3:11.3f}")
    print(f"max spool {r.max_spool_m * 1e3:.2f} mm, plant clamps {r.clamp_events}")
    print(f"wrote {out}/trace.csv, summary.json, tracking.png, error.png")
    return 0
