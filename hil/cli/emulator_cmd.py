"""``hil emulator``: the plant-emulator node standing in for the hydraulic rig."""

from __future__ import annotations

import argparse

from hil.cli.node_args import add_node_options, node_config
from hil.cli.nodes_common import serve
from hil.config import RigParams
from hil.runtime.loop import close_all
from hil.runtime.recorder import Recorder
from hil.session import load_inputs, open_node_buses
from plant_emulator.faults import KINDS, FaultPlan
from plant_emulator.node import EmulatorNode


def add_subparser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``hil emulator``."""
    p = sub.add_parser(
        "emulator",
        help="run the plant-emulator node over CAN",
        description="Emulate the rig: the valve drivers, the displacement and "
        "pressure sensors and the E-stop panel, with the hydraulics running.",
    )
    add_node_options(p)
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND[:TARGET][=VALUE][@T0[-T1]]",
        help=f"inject a fault ({', '.join(KINDS)}), times in s; repeatable",
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    cfg = node_config(args)
    cfg, rig, scenario = load_inputs(cfg)
    faults = FaultPlan.parse(args.fault)

    def make(rig: RigParams, rec: Recorder) -> EmulatorNode:
        buses = open_node_buses(cfg, "emulator")
        try:
            return EmulatorNode(rig, cfg, scenario, buses, rec, faults)
        except BaseException:  # a refused configuration: no bus left open
            close_all(buses.values())
            raise

    return serve(
        "emulator",
        cfg,
        rig,
        make,
        {
            "mode": cfg.loop.mode,
            "rate_hz": f"{cfg.loop.rate:g}",
            "scenario": scenario.name,
            "faults": ",".join(args.fault),
        },
    )
