"""Options shared by ``hil controller``, ``hil emulator`` and ``hil run``.

The node configuration comes from ``--config FILE`` (or the built-in defaults); each flag
given on the command line overrides the matching key of the file.
"""

from __future__ import annotations

import argparse
import os
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

from hil.can.bus import BusConfig
from hil.errors import ConfigError
from hil.nodeconfig import NodeConfig, check_timeouts, load_node_config, with_changes
from hil.scenario import check_duration_s


def add_node_options(p: argparse.ArgumentParser) -> None:
    """Register the shared options on ``p``."""
    p.add_argument("--config", metavar="TOML", help="node configuration file (see deploy/)")
    p.add_argument(
        "--mode",
        choices=("realtime", "lockstep"),
        help="timing mode: real time on the monotonic clock, or lockstep on frames (default: "
        "the config's, realtime; `hil run` on the in-process bus: lockstep)",
    )
    p.add_argument("--rate", type=float, metavar="HZ", help="control loop rate, Hz (default: 500)")
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="scenario length, s (default: the scenario's own; 40 for the built-ins)",
    )
    p.add_argument(
        "--scenario",
        metavar="NAME|TOML",
        help="'paper', 'tilt' or a scenario file (default: paper)",
    )
    p.add_argument("--rig", metavar="TOML", help="rig parameters overlaid on the shipped ones")
    p.add_argument(
        "--plant",
        choices=("legs", "coupled"),
        help="emulated plant: 'legs' (independent legs, the scenario's load forces) or "
        "'coupled' (the platform on B5 driven by the four legs: the leg loads emerge from its "
        "dynamics and the scenario's load is ignored; a task-space scenario such as 'tilt' "
        "always runs coupled)",
    )
    p.add_argument(
        "--bus",
        metavar="CH[,CH]",
        help="channels for the valves and sensors buses: 'virtual' (in-process), or names "
        "like vcan0,vcan1 (one name N<k> means N<k>,N<k+1>); only the channels change, the "
        "config's bit rates and CAN FD stay (default: the config's; `hil run`: vcan0 where "
        "the host has vcan0/vcan1, else virtual)",
    )
    p.add_argument(
        "--interface",
        metavar="NAME",
        help="python-can interface of the --bus channels (default: the config's, socketcan "
        "when that is the in-process bus)",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        help="folder for the MCAP logs and summaries (default: the config's log.dir, logs); "
        "files of an earlier run there are kept, renamed with their time",
    )
    p.add_argument("--no-log", action="store_true", help="do not write an MCAP log")


def split_channels(spec: str) -> tuple[str, str]:
    """``"vcan0"`` -> ``("vcan0", "vcan1")``; ``"can0,can2"`` -> ``("can0", "can2")``."""
    parts = [s.strip() for s in spec.split(",") if s.strip()]
    if len(parts) == 2:
        return parts[0], parts[1]
    if len(parts) == 1:
        m = re.fullmatch(r"(.*?)(\d+)", parts[0])
        if m is None:
            raise ConfigError(f"--bus {spec!r}: give two channels, e.g. vcan0,vcan1")
        return parts[0], f"{m.group(1)}{int(m.group(2)) + 1}"
    raise ConfigError(f"--bus {spec!r}: expected one or two channel names")


def host_has_vcan() -> bool:
    """True when this host has the vcan0 and vcan1 interfaces."""
    return os.path.exists("/sys/class/net/vcan0") and os.path.exists("/sys/class/net/vcan1")


def node_config(args: argparse.Namespace) -> NodeConfig:
    """The configuration a node command runs with (file, then flags)."""
    cfg = load_node_config(args.config) if args.config else NodeConfig()
    loop: dict[str, Any] = {}
    if args.mode:
        loop["mode"] = args.mode
    if args.rate is not None:
        if not args.rate > 0:
            raise ConfigError(f"--rate: must be > 0 Hz, got {args.rate:g}")
        loop["rate"] = args.rate
    scenario: dict[str, Any] = {}
    if args.scenario:
        scenario["name"] = args.scenario
    if args.duration is not None:
        scenario["duration"] = check_duration_s(args.duration, "--duration")
    changes: dict[str, Any] = {"loop": loop, "scenario": scenario}
    # --bus / --interface override the channel and interface only: the config's bit rates,
    # CAN FD and the rest of each bus table stay
    if args.bus and args.bus != "virtual":
        valves, sensors = split_channels(args.bus)

        def on(bus: BusConfig, channel: str) -> BusConfig:
            iface = args.interface or ("socketcan" if bus.interface == "virtual" else bus.interface)
            return replace(bus, interface=iface, channel=channel)

        changes["buses"] = {
            "valves": on(cfg.buses.valves, valves),
            "sensors": on(cfg.buses.sensors, sensors),
        }
    elif args.bus == "virtual":
        changes["buses"] = {
            "valves": replace(cfg.buses.valves, interface="virtual", channel="valves"),
            "sensors": replace(cfg.buses.sensors, interface="virtual", channel="sensors"),
        }
    log: dict[str, Any] = {}
    if args.no_log:
        log["enabled"] = False
    if args.out:
        log["dir"] = args.out
    changes["log"] = log
    cfg = with_changes(cfg, **changes)
    if args.rig:
        cfg = with_changes(cfg, rig=args.rig)
    if getattr(args, "plant", None):
        cfg = with_changes(cfg, plant=args.plant)
    cfg.loop.validate()
    check_timeouts(cfg.timeouts, cfg.loop.rate)  # --rate against the file's timeouts
    return cfg


def out_dir(cfg: NodeConfig) -> Path:
    """The folder logs and summaries go to (created)."""
    from hil.logs.outputs import writable_dir

    return writable_dir(cfg.log.dir, "--out (log.dir)")
