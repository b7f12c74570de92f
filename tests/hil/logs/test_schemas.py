"""schemas: topic names, Foxglove fields, DBC-generated schemas carry units."""

from __future__ import annotations

import pytest

from hil.logs import schemas
from hil.logs.dbcs import load_dbc

from .conftest import SENSORS_DBC


def test_topics() -> None:
    assert schemas.frame_topic("valves") == "/can/valves/frames"
    assert schemas.frame_topic("can 0/x") == "/can/can_0_x/frames"
    assert schemas.frame_topic_bus("/can/sensors/frames") == "sensors"
    assert schemas.frame_topic_bus("/decoded/X") is None
    assert schemas.bus_name("") == "can"


def test_foxglove_log_fields() -> None:
    props = schemas.LOG_SCHEMA["properties"]
    assert schemas.LOG_SCHEMA["title"] == "foxglove.Log"
    assert set(schemas.LOG_SCHEMA["required"]) == {
        "timestamp",
        "level",
        "message",
        "name",
        "file",
        "line",
    }
    assert [o["const"] for o in props["level"]["oneOf"]] == [0, 1, 2, 3, 4, 5]


def test_node_schemas_have_the_per_leg_fields() -> None:
    c = schemas.CONTROLLER_STATE_SCHEMA
    assert set(c["required"]) >= {"t", "y_ref", "y", "e", "z", "z_c", "v", "u", "mode"}
    assert c["properties"]["u"]["items"]["unit"] == "m"
    t = schemas.EMULATOR_TRUTH_SCHEMA
    assert set(t["required"]) >= {"y", "ydot", "p1", "p2", "xv", "F_L"}
    assert t["properties"]["p1"]["items"]["unit"] == "Pa"


def test_decoded_schema_from_dbc() -> None:
    msg = load_dbc(SENSORS_DBC).get_message_by_name("LEG_SENSORS")
    s = schemas.decoded_message_schema(msg, bus="sensors", source="sensors.dbc")
    p1 = s["properties"]["P1"]
    assert (p1["unit"], p1["minimum"], p1["maximum"]) == ("MPa", 0, 65.535)
    assert "[MPa]" in p1["description"]
    assert "0x200" in s["description"] and "2 ms" in s["description"]
    assert s["title"] == "hil.decoded.LEG_SENSORS"


@pytest.mark.parametrize("scenario", ["paper", "tilt"])
def test_every_field_the_nodes_write_is_declared_in_its_schema(scenario: str) -> None:
    """Tools that build their field lists from the schema (Foxglove) did not offer tau, the
    rpy angles, the drivers' targets and states, the platform's forces (review)."""
    from hil.config import load_rig
    from hil.logs.schemas import (
        CONTROLLER_STATE_SCHEMA,
        CONTROLLER_STATE_TOPIC,
        EMULATOR_TRUTH_SCHEMA,
    )
    from hil.nodeconfig import NodeConfig, with_changes
    from hil.runtime.recorder import MemoryRecorder
    from hil.scenario import load_scenario
    from hil.session import run_embedded

    rig = load_rig()
    cfg = with_changes(NodeConfig(), loop={"mode": "lockstep"})
    recs = {"controller": MemoryRecorder(), "emulator": MemoryRecorder()}
    run_embedded(cfg, rig, load_scenario(scenario, rig.n_legs, 0.1), recs)
    for name, topic, schema in (
        ("controller", CONTROLLER_STATE_TOPIC, CONTROLLER_STATE_SCHEMA),
        ("emulator", "/emulator/truth", EMULATOR_TRUTH_SCHEMA),
    ):
        written = {k for t, _, r in recs[name].records if t == topic for k in r}
        assert written, topic
        assert written - {"t_ns"} <= set(schema["properties"]), (topic, written)
