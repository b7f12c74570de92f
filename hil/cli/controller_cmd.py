"""``hil controller``: the controller node (the only thing an operator runs on the rig)."""

from __future__ import annotations

import argparse

from controller.node import ControllerNode
from hil.cli.node_args import add_node_options, node_config
from hil.cli.nodes_common import serve
from hil.config import RigParams
from hil.runtime.recorder import Recorder
from hil.session import design, load_inputs, open_node_buses


def add_subparser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``hil controller``."""
    p = sub.add_parser(
        "controller",
        help="run the controller node over CAN",
        description="Run the LQR tracking controller node over CAN: read the "
        "checked sensor frames, run the control law, write the valve commands.",
    )
    add_node_options(p)
    p.add_argument(
        "--listen-only",
        action="store_true",
        help="decode, check and log everything, transmit nothing",
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    cfg = node_config(args)
    cfg, rig, scenario = load_inputs(cfg)
    params = design(cfg, rig, scenario)

    def make(rig: RigParams, rec: Recorder) -> ControllerNode:
        buses = open_node_buses(cfg, "controller")
        return ControllerNode(rig, cfg, scenario, buses, params, rec, listen_only=args.listen_only)

    return serve(
        "controller",
        cfg,
        rig,
        make,
        {
            "mode": cfg.loop.mode,
            "rate_hz": f"{cfg.loop.rate:g}",
            "scenario": scenario.name,
            "gains": repr(params.gains),
        },
    )
