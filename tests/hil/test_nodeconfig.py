"""Tests of the node configuration: defaults, a full file, plausible ranges, one-line errors
naming the key."""

from __future__ import annotations

import dataclasses
import re
import typing
from pathlib import Path
from typing import Any

import pytest

from hil.errors import ConfigError
from hil.nodeconfig import NodeConfig, load_node_config, with_changes
from hil.units import load_dataclass, merge, plausible_range, plausible_si


def test_defaults_are_the_documented_decision() -> None:
    cfg = NodeConfig()
    assert cfg.loop.rate == 500.0  # docs/can.md: 500 Hz fits two classic buses
    assert cfg.loop.period_ns == 2_000_000
    assert (cfg.buses.valves.channel, cfg.buses.sensors.channel) == ("valves", "sensors")
    assert cfg.timeouts.sensor_timeout == pytest.approx(0.005)


def test_file_with_units(tmp_path: Path) -> None:
    p = tmp_path / "rig.toml"
    p.write_text(
        '[buses.valves]\ninterface = "socketcan"\nchannel = "can0"\n'
        '[buses.sensors]\ninterface = "socketcan"\nchannel = "can1"\n'
        '[loop]\nrate = "0.4 kHz"\nmode = "lockstep"\n'
        '[timeouts]\nvalve_watchdog = "20 ms"\n'
        "[realtime]\nfifo_priority = 80\ncpu_affinity = [1]\n"
    )
    cfg = load_node_config(p)
    assert cfg.buses.sensors.channel == "can1"
    assert cfg.loop.rate == pytest.approx(400.0)
    assert cfg.timeouts.valve_watchdog == pytest.approx(0.02)
    assert cfg.realtime.cpu_affinity == (1,)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('[loop]\nrate = "0.5 Hz"\n', "loop.rate"),
        ('[loop]\nrate = "2 m"\n', "loop.rate"),
        ('[loop]\nmode = "fast"\n', "loop.mode"),
        ("[buses.valvez]\n", "valvez"),
        (
            '[buses.valves]\ninterface = "socketcan"\nchannel = "can0"\nbitrate = 5000000\n',
            "buses.valves.bitrate",
        ),
        ('[buses.valves]\nchannel = "can0"\n', "buses.valves.interface"),
        ("[loop\n", "TOML"),
        ('[timeouts]\nsensor_timeout = "-1 ms"\n', "sensor_timeout"),
    ],
)
def test_bad_files(tmp_path: Path, text: str, needle: str) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_node_config(p)
    assert needle in str(exc.value)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize(("rate", "ok"), [(38.0, False), (99.9, False), (100.0, True), (1e4, True)])
def test_the_loop_rate_must_carry_the_10_ms_frames(tmp_path: Path, rate: float, ok: bool) -> None:
    """At 10-99 Hz the heartbeat and the emulated ESTOP (one per cycle at most) arrived
    staler than their 25 ms timeout: the run never started and said OK."""
    p = tmp_path / "rate.toml"
    timeouts = '[timeouts]\nsensor_timeout = "25 ms"\nvalve_watchdog = "25 ms"\n'
    p.write_text(f'[loop]\nrate = "{rate} Hz"\n{timeouts}')
    if ok:
        assert load_node_config(p).loop.rate == rate
    else:
        with pytest.raises(ConfigError, match=r"loop.rate = .* 100 Hz \.\. 10 kHz"):
            load_node_config(p)


def test_with_changes_overrides_sections() -> None:
    cfg = with_changes(NodeConfig(), loop={"mode": "lockstep"}, rig="my.toml")
    assert cfg.loop.mode == "lockstep"
    assert cfg.loop.rate == 500.0
    assert cfg.rig == "my.toml"


# -- plausible ranges ----------------------------------------------------------------------

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted([*ROOT.glob("deploy/*.toml"), *ROOT.glob("tests/vcan/files/*.toml")])


def _ranged_fields() -> list[tuple[str, dataclasses.Field[Any]]]:
    """``(section.name, field)`` of every node-configuration quantity with a plausible range."""
    out: list[tuple[str, dataclasses.Field[Any]]] = []
    for section, cls in typing.get_type_hints(NodeConfig).items():
        if dataclasses.is_dataclass(cls):
            out.extend(
                (f"{section}.{f.name}", f) for f in dataclasses.fields(cls) if plausible_range(f)
            )
    return out


RANGED = dict(_ranged_fields())


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_files_load(path: Path) -> None:
    load_node_config(path)


def test_shipped_files_found() -> None:
    assert {p.name for p in SHIPPED} >= {"rig-2ch-socketcan.toml", "rig-pcan.toml"}


def test_timing_values_have_ranges_and_the_defaults_lie_inside() -> None:
    cfg = NodeConfig()
    for key in (
        "loop.rate",
        "loop.lockstep_timeout",
        "timeouts.sensor_timeout",
        "timeouts.valve_watchdog",
        "timeouts.heartbeat_timeout",
        "limits.velocity_max",
        "limits.pressure_max",
    ):
        assert key in RANGED, key
    for key, f in RANGED.items():
        section, name = key.split(".")
        lo, hi = plausible_si(plausible_range(f), f.metadata["unit"])
        assert lo <= getattr(getattr(cfg, section), name) <= hi, key


#: Other values the cross-section rules need at a range's ends (overrun window within the
#: rate, a non-empty soft stroke window).
_COMPANIONS: dict[str, dict[str, dict[str, Any]]] = {
    "loop.rate": {
        "limits": {"overrun_window": 0.0},
        "timeouts": {"sensor_timeout": 0.5, "valve_watchdog": 0.5, "enable_timeout": 1.0},
    },
    # the shortest timeouts need the fastest loop: longer than its period (check_timeouts)
    "timeouts.sensor_timeout": {"loop": {"rate": 10_000.0}},
    "timeouts.valve_watchdog": {"loop": {"rate": 10_000.0}},
    "limits.stroke_min": {"limits": {"stroke_max": 20.0, "stroke_margin": 0.0}},
    "limits.stroke_max": {"limits": {"stroke_min": -20.0, "stroke_margin": 0.0}},
    "limits.stroke_margin": {"limits": {"stroke_min": -20.0, "stroke_max": 20.0}},
}


@pytest.mark.parametrize("key", sorted(RANGED))
def test_range_accepts_just_inside_and_rejects_just_outside(key: str) -> None:
    f = RANGED[key]
    section, name = key.split(".")
    unit, text = f.metadata["unit"], f.metadata["plausible"]
    lo, hi = plausible_si(text, unit)
    for inside in (lo + 1e-6 * abs(lo) if lo else 0.0, hi - 1e-6 * abs(hi)):
        data = merge({section: {name: inside}}, _COMPANIONS.get(key, {}))
        cfg = load_dataclass(NodeConfig, data, "node.toml")
        assert getattr(getattr(cfg, section), name) == pytest.approx(inside)
    outside = [
        v for v in (hi + 0.01 * abs(hi), lo - 0.01 * abs(lo)) if v and f.metadata["check"](v)
    ]
    assert outside, key
    for value in outside:
        raw = f"{value!r} {unit}"
        with pytest.raises(ConfigError) as exc:
            load_dataclass(NodeConfig, {section: {name: raw}}, "node.toml")
        message = str(exc.value)
        expected = f"node.toml.{key} = {raw} is outside the plausible range {text[0]} .. {text[1]}"
        assert message.startswith(expected), message
        assert "\n" not in message


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            '[timeouts]\nsensor_timeout = "5 s"\n',
            "node.toml.timeouts.sensor_timeout = 5 s is outside the plausible range "
            "0.1 ms .. 1 s (units: did you mean ms?)",
        ),
        (
            "[timeouts]\nheartbeat_timeout = 50\n",
            "node.toml.timeouts.heartbeat_timeout = 50 s is outside the plausible range "
            "1 ms .. 10 s (units: a bare number is in s; did you mean ms?)",
        ),
        (
            '[limits]\npressure_max = "230 Pa"\n',
            "node.toml.limits.pressure_max = 230 Pa is outside the plausible range "
            "10 bar .. 2000 bar (units: did you mean bar?)",
        ),
    ],
)
def test_unit_slips_in_a_node_file(tmp_path: Path, text: str, expected: str) -> None:
    p = tmp_path / "node.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_node_config(p)
    assert str(exc.value) == expected


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("[realtime]\nfifo_priority = 500\n", "realtime.fifo_priority: must be 0 (off) or 1..99"),
        ("[realtime]\nfifo_priority = -1\n", "realtime.fifo_priority: must be 0 (off) or 1..99"),
        ("[realtime]\nfifo_priority = 1" + "0" * 400 + "\n", "fifo_priority: must be 0"),
        ("[realtime]\ncpu_affinity = [0, 4096]\n", "realtime.cpu_affinity: CPUs are 0..1023"),
        ("[timeouts]\nheartbeat_timeout = 1" + "0" * 4400 + "\n", "not valid TOML"),
    ],
)
def test_real_time_ranges_and_huge_numbers_are_one_line_errors(
    tmp_path: Path, text: str, says: str
) -> None:
    """A priority of 500 loaded and was then only 'not applied'; a 400-digit one was an
    OverflowError traceback, and a 4400-digit integer tomllib's ValueError."""
    p = tmp_path / "node.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(says)) as err:
        load_node_config(p)
    assert "\n" not in str(err.value) and len(str(err.value)) < 300


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ('[loop]\nrate = "100 Hz"\n', "timeouts.sensor_timeout: 5 ms is not longer than the loop"),
        (
            '[loop]\nrate = "100 Hz"\n[timeouts]\nsensor_timeout = "25 ms"\n',
            "timeouts.valve_watchdog: 10 ms is not longer than the loop period (10 ms at 100 Hz)",
        ),
        (
            '[loop]\nrate = "100 Hz"\n[timeouts]\nsensor_timeout = "25 ms"\n'
            'valve_watchdog = "50 ms"\nenable_timeout = "15 ms"\n',
            "timeouts.enable_timeout: 15 ms is not over two loop periods (10 ms at 100 Hz)",
        ),
    ],
)
def test_timeouts_shorter_than_the_loop_period_are_refused(
    tmp_path: Path, text: str, says: str
) -> None:
    """At 100 Hz the default 5 ms sensor timeout judged every frame stale before the next:
    the run waited in WAIT_SENSORS for its whole time and said OK."""
    p = tmp_path / "node.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(says)):
        load_node_config(p)


def test_the_rate_flag_is_checked_against_the_timeouts() -> None:
    from hil.cli.main import main

    assert main(["run", "--rate", "100", "--duration", "0.1", "--no-log"]) == 1
    assert main(["run", "--rate", "250", "--duration", "0.1", "--no-log"]) == 0
