"""``hil design``: the paper's continuous LQR gains and the sampled designs for a rate/delay."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np

from controller.design import PAPER_Q, PAPER_R, paper_design
from controller.discrete import MAX_DELAY_SAMPLES, DiscreteServoDesign
from controller.law import sampled_design
from controller.linearization import LinearizationModel
from hil.config import load_rig
from hil.errors import ConfigError


def add_subparser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``hil design``."""
    p = sub.add_parser(
        "design",
        help="print the LQR servo gains K_T, K_b, K_c and the closed-loop poles",
        description="The paper's continuous design (Steps 1-7, Q = diag(20, 0, 10, 10, 40), "
        "R = 1) and the sampled designs for a controller rate and transport delay.",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=1000.0,
        metavar="HZ",
        help="controller rate, Hz (default %(default)g: the paper's; the controller node "
        "runs at 500 by default, give --rate 500 for its gains)",
    )
    p.add_argument(
        "--delay",
        type=int,
        default=1,
        metavar="N",
        help="transport delay, controller samples, 0..10 (default %(default)s)",
    )
    p.add_argument(
        "--spool",
        choices=("rig", "ideal", "second_order"),
        default="rig",
        help="spool the discrete design models: the rig file's (what the controller node "
        "uses), ideal (the paper's u = x_v) or second_order (default %(default)s; "
        "`hil simulate --spool` defaults to ideal)",
    )
    p.add_argument("--rig", metavar="TOML", help="rig file overlaid on the shipped parameters")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=_run)


def _c(z: np.ndarray) -> list[list[float]]:
    return [[float(np.real(x)), float(np.imag(x))] for x in np.ravel(z)]


def _sampled(d: DiscreteServoDesign) -> dict[str, Any]:
    return {
        "method": d.method,
        "Ts_s": d.Ts,
        "delay_samples": d.delay_samples,
        "K_b": d.K_b[0].tolist(),
        "K_c": d.K_c[0].tolist(),
        "K_d": d.K_d[0].tolist(),
        "K_a": d.K_a[0].tolist(),
        "spool_model": None if d.actuator is None else list(d.actuator),
        "F": d.F[0].tolist(),
        "poles_z": _c(d.poles_z),
        "max_abs_pole_z": float(np.max(np.abs(d.poles_z))),
        "poles_s_rad_s": _c(d.poles_s),
    }


def design_report(
    rate_hz: float, delay_samples: int, rig_path: str | None, spool: str = "rig"
) -> dict[str, Any]:
    """Everything ``hil design`` prints, as a JSON-ready mapping."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f"--rate: must be > 0 Hz, got {rate_hz:g}")
    if delay_samples < 0:
        raise ConfigError(f"--delay: must be >= 0 samples, got {delay_samples}")
    rig = load_rig(rig_path)
    model = LinearizationModel.from_rig(rig)
    kind = rig.valve.spool_model if spool == "rig" else spool
    actuator = (
        (2 * math.pi * rig.valve.spool_bandwidth, rig.valve.spool_damping)
        if kind == "second_order"
        else None
    )
    cont = paper_design()
    return {
        "Q": list(PAPER_Q),
        "R": PAPER_R,
        "continuous": {
            "K_T": cont.K_T[0].tolist(),
            "K_b": cont.K_b[0].tolist(),
            "K_c": cont.K_c[0].tolist(),
            "poles_rad_s": _c(cont.poles),
        },
        "omega_h_rad_s": float(np.sqrt(model.stiffness)),
        "discrete": _sampled(
            sampled_design(model, rate_hz, delay_samples, "discrete", spool=actuator)
        ),
        "naive": _sampled(sampled_design(model, rate_hz, delay_samples, "naive")),
    }


def _fmt(v: list[float]) -> str:
    return "[" + ", ".join(f"{x:.4f}" for x in v) + "]"


def _poles(p: list[list[float]], digits: int = 4) -> str:
    return ", ".join(
        f"{re:.{digits}f}{im:+.{digits}f}j" if im else f"{re:.{digits}f}" for re, im in p
    )


def _run(args: argparse.Namespace) -> int:
    if not 0 <= args.delay <= MAX_DELAY_SAMPLES:
        raise ConfigError(f"--delay: must be 0..{MAX_DELAY_SAMPLES} samples, got {args.delay}")
    rep = design_report(args.rate, args.delay, args.rig, args.spool)
    if args.json:
        print(json.dumps(rep, indent=2))
        return 0
    c = rep["continuous"]
    print(f"continuous design, Q = diag{tuple(rep['Q'])}, R = {rep['R']:g}: v = -K_b z - K_c z_c")
    print(f"  K_T = {_fmt(c['K_T'])}")
    print(f"  K_b = {_fmt(c['K_b'])}   K_c = {_fmt(c['K_c'])}")
    print(f"  poles (rad/s): {_poles(c['poles_rad_s'])}")
    print(
        f"hydraulic stiffness kept in the sampled model: omega_h = {rep['omega_h_rad_s']:.2f} rad/s"
    )
    for key in ("discrete", "naive"):
        d = rep[key]
        print(
            f"{key} design at {1 / d['Ts_s']:g} Hz, delay {args.delay} sample(s):"
            " v = -K_b zeta - K_c z_c - K_d w_buf - K_a a"
        )
        print(f"  K_b = {_fmt(d['K_b'])}   K_c = {_fmt(d['K_c'])}   K_d = {_fmt(d['K_d'])}")
        if d["spool_model"]:
            w, z = d["spool_model"]
            print(f"  K_a = {_fmt(d['K_a'])} on the spool states (omega {w:.1f} rad/s, zeta {z:g})")
        print(f"  poles z: {_poles(d['poles_z'], 6)}   (max |z| = {d['max_abs_pole_z']:.6f})")
        slow = [p for p in d["poles_s_rad_s"] if np.isfinite(p[0]) and p[0] > -50]
        print(f"  poles s = ln(z)/Ts (rad/s, slow ones): {_poles(slow)}")
    return 0
