"""The example deployment in deploy/: every config loads; the systemd unit has what docs say."""

from __future__ import annotations

import configparser
import dataclasses
import typing
from pathlib import Path

import pytest

from hil.nodeconfig import NodeConfig, load_node_config
from hil.scenario import load_scenario

DEPLOY = Path(__file__).resolve().parents[1] / "deploy"
CONFIGS = sorted(DEPLOY.glob("*.toml"))


def test_there_are_example_configs() -> None:
    assert {p.name for p in CONFIGS} >= {"rig-2ch-socketcan.toml", "rig-pcan.toml"}


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_deploy_config_loads(path: Path) -> None:
    cfg = load_node_config(path)
    assert cfg.loop.rate == 500.0 and cfg.loop.mode == "realtime"
    assert cfg.loop.start == "operator"  # never RUNNING by itself (boot, restart, remote start)
    assert cfg.realtime.fifo_priority == 80 and cfg.realtime.cpu_affinity == (1,)
    assert cfg.realtime.lock_memory and cfg.realtime.freeze_gc
    assert cfg.log.dir == "/var/log/hil"
    assert cfg.limits == NodeConfig().limits  # written out, equal to the defaults
    # the platform's orientation: a leg-space scenario drives the legs against each other
    scenario = load_scenario(cfg.scenario.name)
    assert scenario.task is not None, scenario.name


def test_the_unit_can_never_start_at_boot() -> None:
    """No [Install] section: `systemctl enable` refuses it (a boot would start the rig)."""
    text = (DEPLOY / "hil-controller.service").read_text()
    sections = [line.strip() for line in text.splitlines() if line.startswith("[")]
    assert sections == ["[Unit]", "[Service]"]
    assert "WantedBy=" not in text


def test_channels() -> None:
    sock = load_node_config(DEPLOY / "rig-2ch-socketcan.toml").buses
    assert (sock.valves.interface, sock.valves.channel, sock.sensors.channel) == (
        "socketcan",
        "can0",
        "can1",
    )
    pcan = load_node_config(DEPLOY / "rig-pcan.toml").buses
    assert (pcan.valves.interface, pcan.valves.channel, pcan.sensors.channel) == (
        "pcan",
        "PCAN_USBBUS1",
        "PCAN_USBBUS2",
    )


def test_systemd_unit() -> None:
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.optionxform = str  # type: ignore[assignment,method-assign]
    unit.read(DEPLOY / "hil-controller.service")
    svc = unit["Service"]
    assert svc["User"] == "hil"
    assert svc["ExecStartPre"].endswith("hil doctor --config /etc/hil/rig.toml")
    assert svc["ExecStart"].endswith("hil controller --config /etc/hil/rig.toml")
    assert svc["Restart"] == "no"  # a restart would move the rig without an operator
    assert int(unit["Unit"]["StartLimitBurst"]) > 0
    caps = {"CAP_SYS_NICE", "CAP_IPC_LOCK", "CAP_NET_RAW"}
    assert set(svc["AmbientCapabilities"].split()) == caps
    assert set(svc["CapabilityBoundingSet"].split()) == caps
    cfg = load_node_config(DEPLOY / "rig-2ch-socketcan.toml")
    assert int(svc["LimitRTPRIO"]) >= cfg.realtime.fifo_priority
    assert svc["LimitMEMLOCK"] == "infinity"
    assert svc["LogsDirectory"] == Path(cfg.log.dir).name


def _keys(cls: type, prefix: str = "") -> list[str]:
    hints = typing.get_type_hints(cls)
    out: list[str] = []
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            out += _keys(hints[f.name], f"{prefix}{f.name}.")
        else:
            out.append(prefix + f.name)
    return out


def test_docs_list_every_config_key() -> None:
    text = (DEPLOY.parent / "docs" / "deploy.md").read_text()
    missing = []
    for key in _keys(NodeConfig):
        if key.startswith("buses.sensors."):  # one row: `buses.sensors.*`, as valves
            ok = "`buses.sensors.*`" in text and f"`{key.replace('sensors', 'valves')}`" in text
        else:
            ok = f"| `{key}` |" in text
        if not ok:
            missing.append(key)
    assert missing == []
