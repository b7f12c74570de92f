"""The node options on top of a config file: flags override single keys."""

from __future__ import annotations

import argparse
from pathlib import Path

from hil.cli.node_args import add_node_options, node_config
from hil.nodeconfig import NodeConfig


def _cfg(tmp_path: Path, *argv: str) -> NodeConfig:
    p = tmp_path / "fd.toml"
    p.write_text(
        "[buses.valves]\n"
        'interface = "pcan"\nchannel = "PCAN_USBBUS1"\nbitrate = 500000\n'
        "fd = true\ndata_bitrate = 2000000\n"
        "[buses.sensors]\n"
        'interface = "pcan"\nchannel = "PCAN_USBBUS2"\nbitrate = 500000\n'
        "fd = true\ndata_bitrate = 2000000\n"
    )
    ap = argparse.ArgumentParser()
    add_node_options(ap)
    return node_config(ap.parse_args(["--config", str(p), *argv]))


def test_bus_overrides_the_channel_only(tmp_path: Path) -> None:
    """--bus replaced the whole bus table: an FD config at 500 kbit/s ran classic at 1 Mbit/s
    (and `hil run --config` passes --bus to its nodes, so every two-process run did)."""
    cfg = _cfg(tmp_path, "--bus", "PCAN_USBBUS3,PCAN_USBBUS4")
    for bus, channel in ((cfg.buses.valves, "PCAN_USBBUS3"), (cfg.buses.sensors, "PCAN_USBBUS4")):
        assert (bus.interface, bus.channel) == ("pcan", channel)
        assert (bus.bitrate, bus.fd, bus.data_bitrate) == (500_000, True, 2_000_000)


def test_interface_overrides_too_and_virtual_keeps_the_rest(tmp_path: Path) -> None:
    cfg = _cfg(tmp_path, "--bus", "vcan0,vcan1", "--interface", "socketcan")
    assert (cfg.buses.valves.interface, cfg.buses.valves.channel) == ("socketcan", "vcan0")
    assert cfg.buses.valves.fd and cfg.buses.valves.bitrate == 500_000
    cfg = _cfg(tmp_path, "--bus", "virtual")
    assert (cfg.buses.sensors.interface, cfg.buses.sensors.channel) == ("virtual", "sensors")
    assert cfg.buses.sensors.fd


def test_a_channel_without_a_config_is_socketcan(tmp_path: Path) -> None:
    ap = argparse.ArgumentParser()
    add_node_options(ap)
    cfg = node_config(ap.parse_args(["--bus", "vcan0"]))
    assert (cfg.buses.valves.interface, cfg.buses.valves.channel) == ("socketcan", "vcan0")
    assert cfg.buses.sensors.channel == "vcan1"
