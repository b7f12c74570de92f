"""Strict DBC loading and the project's DBC rules (hil/can/database.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

import dbc
from hil.can.database import (
    BUS_NAMES,
    COUNTER_SIGNAL,
    CRC_SIGNAL,
    RESOLUTION_LIMITS,
    check_database,
    check_files,
    choice_value,
    frame_spec,
    load_bus,
    load_dbc,
    physical_to_raw_bounds,
    shipped_files,
)
from hil.errors import DbcError

from .conftest import FILES


def test_shipped_files_pass_every_rule():
    assert [p.name for p in dbc.files()] == ["rig_sensors.dbc", "rig_valves.dbc"]
    assert check_files(shipped_files()) == []


@pytest.mark.parametrize("bus", BUS_NAMES)
def test_every_shipped_message_is_complete(buses, bus):
    db = buses[bus]
    for m in db.messages:
        spec = frame_spec(db, m)
        assert spec.cycle_time_s is not None and spec.cycle_time_s > 0
        assert spec.senders and spec.receivers
        assert spec.protected and 1 <= spec.e2e_data_id <= 255
        names = {s.name for s in m.signals}
        assert {CRC_SIGNAL, COUNTER_SIGNAL} <= names
        for s in m.signals:
            assert s.minimum is not None and s.maximum is not None
            if s.unit in RESOLUTION_LIMITS:
                assert s.scale <= RESOLUTION_LIMITS[s.unit]


def test_brief_signal_resolutions_and_ranges(valves_db, sensors_db):
    spool = valves_db.get_message_by_name("VALVE_CMD_1").get_signal_by_name("SpoolSetpoint")
    assert spool.unit == "%" and spool.scale <= 0.01
    assert (spool.minimum, spool.maximum) == (-100, 100)
    pos = sensors_db.get_message_by_name("POS_3")
    assert pos.get_signal_by_name("Position").scale <= 1e-6
    vel = pos.get_signal_by_name("Velocity")
    assert vel.scale <= 1e-4 and vel.minimum <= -3 and vel.maximum >= 3
    p1 = sensors_db.get_message_by_name("PRES_2").get_signal_by_name("P1")
    assert p1.unit == "Pa" and p1.scale <= 1e4 and p1.minimum <= 0 and p1.maximum >= 400e5


def test_frame_ids_periods_and_senders_of_the_brief(valves_db, sensors_db):
    def spec(db, name):
        return frame_spec(db, db.get_message_by_name(name))

    for i in range(1, 5):
        cmd = spec(valves_db, f"VALVE_CMD_{i}")
        assert (cmd.frame_id, cmd.senders, cmd.receivers) == (0x100 + i, ("CTRL",), (f"VALVE_{i}",))
        st = spec(valves_db, f"VALVE_STATUS_{i}")
        assert (st.frame_id, st.senders, st.receivers) == (0x180 + i, (f"VALVE_{i}",), ("CTRL",))
        assert spec(sensors_db, f"POS_{i}").frame_id == 0x200 + i
        assert spec(sensors_db, f"PRES_{i}").frame_id == 0x210 + i
        assert cmd.cycle_time_s == st.cycle_time_s == 0.002 and cmd.loop_synchronous
    assert spec(valves_db, "CTRL_HEARTBEAT").frame_id == 0x080
    assert spec(valves_db, "CTRL_HEARTBEAT").cycle_time_s == 0.010
    # the same ESTOP frame on both buses
    a, b = spec(valves_db, "ESTOP"), spec(sensors_db, "ESTOP")
    assert (
        (a.frame_id, a.length, a.e2e_data_id)
        == (b.frame_id, b.length, b.e2e_data_id)
        == (
            0x010,
            2,
            a.e2e_data_id,
        )
    )


def test_load_bus_rejects_unknown_name():
    with pytest.raises(DbcError, match=r"unknown bus 'nope'.*sensors, valves"):
        load_bus("nope")


def test_load_bus_merges_files_and_rejects_cross_file_duplicates():
    with pytest.raises(DbcError, match=r"EXTRA_CMD \(0x101\): frame ID also used on bus valves"):
        load_bus("valves", [dbc.path("rig_valves.dbc"), FILES / "dup_valves_id.dbc"])
    with pytest.raises(DbcError, match="BusName is 'test', expected 'valves'"):
        load_bus("valves", [FILES / "minimal.dbc"])
    merged = load_bus("test", [FILES / "minimal.dbc"])
    assert [m.name for m in merged.messages] == ["CMD", "STATUS"]


@pytest.mark.parametrize(
    ("fixture", "expected"),
    [
        ("missing_cycle_time.dbc", "message STATUS (0x501): no GenMsgCycleTime"),
        ("duplicate_id.dbc", "message STATUS (0x500): duplicate frame ID, also used by CMD"),
        ("missing_crc.dbc", "message CMD (0x500): control-relevant frame has no CRC signal"),
        ("bad_syntax.dbc", "Invalid syntax at line 12"),
    ],
)
def test_broken_fixtures_name_their_problem(fixture, expected):
    violations = check_files([FILES / fixture])
    assert violations, fixture
    assert any(expected in v for v in violations), violations
    assert all("\n" not in v and v.startswith(str(FILES / fixture)) for v in violations)


def test_minimal_fixture_is_clean(minimal_db):
    assert check_database(minimal_db) == []


def test_load_dbc_errors_are_one_line_dbc_errors(tmp_path):
    with pytest.raises(DbcError, match="No such file"):
        load_dbc(tmp_path / "missing.dbc")
    with pytest.raises(DbcError) as info:
        load_dbc(FILES / "bad_syntax.dbc")
    assert "\n" not in str(info.value) and "bad_syntax.dbc" in str(info.value)
    overlap = tmp_path / "overlap.dbc"
    overlap.write_text(
        'VERSION ""\nBU_: A B\nBO_ 1 X: 2 A\n SG_ a : 0|8@1+ (1,0) [0|1] "" B\n'
        ' SG_ b : 4|8@1+ (1,0) [0|1] "" B\n'
    )
    with pytest.raises(DbcError, match="overlap"):  # cantools' strict=True
        load_dbc(overlap)


def _mutated(tmp_path, old, new):
    text = (FILES / "minimal.dbc").read_text()
    assert old in text
    p = tmp_path / "mutated.dbc"
    p.write_text(text.replace(old, new))
    return check_files([p])


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ('[-100|100] "%" DEV', '[-100|100] "" DEV', "signal Level: physical signal"),
        ('(0.01,0) [-100|100] "%"', '(0.5,0) [-100|100] "%"', "coarser than the limit 0.1"),
        ('[-100|100] "%"', '[-400|400] "%"', "needs raw values [-40000, 40000]"),
        ('[-100|100] "%"', '[0|0] "%"', "signal Level: no minimum/maximum"),
        ('"%" DEV', '"%" Vector__XXX', "signal Level: no receiver"),
        ("BO_ 1280 CMD: 4 CTRL", "BO_ 1280 CMD: 6 CTRL", "DLC 6 but the signals need only 4"),
        ("BO_ 1280 CMD: 4 CTRL", "BO_ 1280 CMD: 4 Vector__XXX", "CMD (0x500): no transmitter"),
        ('BA_ "E2EDataID" BO_ 1281 101;', 'BA_ "E2EDataID" BO_ 1281 100;', "E2EDataID 100 also"),
        ('BA_ "E2EDataID" BO_ 1281 101;', "", "E2EDataID must be in 1..255, got 0"),
        ('BA_ "E2EProfile" BO_ 1281 1;', "", "STATUS (0x501): control-relevant frame without"),
        ("Counter : 8|4@1+", "Counter : 8|4@1-", "expects Counter at bit 8, 4 bits, unsigned"),
        ('BA_ "GenMsgCycleTime" BO_ 1280 2;', 'BA_ "GenMsgCycleTime" BO_ 1280 4;', "must declare"),
        ('BA_ "BusName" "test";', "", "no BusName network attribute"),
        ("(0.01,0) [-100|100]", "(1e-307,0) [-100|100]", "are no finite raw value at scale"),
        ("(0.01,0) [-100|100]", "(0,0) [-100|100]", "signal Level: scale 0 (must be finite"),
    ],
)
def test_each_rule_reports_its_violation(tmp_path, old, new, expected):
    violations = _mutated(tmp_path, old, new)
    assert any(expected in v for v in violations), violations


def test_data_id_may_repeat_across_buses_only_for_the_same_frame(tmp_path):
    text = dbc.path("rig_sensors.dbc").read_text()
    # give POS_1 the data ID of VALVE_CMD_1 (0x11 = 17) of the other bus
    p = tmp_path / "sensors.dbc"
    p.write_text(text.replace('BA_ "E2EDataID" BO_ 513 49;', 'BA_ "E2EDataID" BO_ 513 17;'))
    violations = check_files([dbc.path("rig_valves.dbc"), p])
    assert any("POS_1 (0x201): E2EDataID 17 also used by VALVE_CMD_1" in v for v in violations)
    assert check_files([dbc.path("rig_valves.dbc"), dbc.path("rig_sensors.dbc")]) == []


def test_attributes_resolve_defaults_and_enum_labels(minimal_db):
    cmd = frame_spec(minimal_db, minimal_db.get_message_by_name("CMD"))
    status = frame_spec(minimal_db, minimal_db.get_message_by_name("STATUS"))
    assert (cmd.e2e_profile, cmd.e2e_data_id, cmd.loop_synchronous) == ("PROFILE2", 100, True)
    assert (status.loop_synchronous, status.control_relevant) == (False, True)  # defaults
    assert status.cycle_time_s == pytest.approx(0.020)


def test_raw_bounds_snap_to_integers_despite_float_division(sensors_db):
    pos = sensors_db.get_message_by_name("POS_1").get_signal_by_name("Position")
    assert physical_to_raw_bounds(pos) == (-8_000_000, 8_000_000)
    p1 = sensors_db.get_message_by_name("PRES_1").get_signal_by_name("P1")
    assert physical_to_raw_bounds(p1) == (0, 50_100)


def test_choice_value(valves_db):
    assert choice_value(valves_db, "VALVE_CMD_2", "Mode", "SPOOL_POSITION") == 1
    assert choice_value(valves_db, "CTRL_HEARTBEAT", "State", "RUNNING") == 3
    with pytest.raises(DbcError, match=r"has no value 'FAST'.*DISABLED, SPOOL_POSITION, HOLD"):
        choice_value(valves_db, "VALVE_CMD_2", "Mode", "FAST")
    with pytest.raises(DbcError, match=r"no signal VALVE_CMD_2\.Nope"):
        choice_value(valves_db, "VALVE_CMD_2", "Nope", "X")


def test_a_binary_dbc_error_is_one_short_printable_line(tmp_path: Path) -> None:
    import random

    from hil.can.database import load_dbc

    p = tmp_path / "rand.dbc"
    p.write_bytes(bytes(random.Random(1).randrange(256) for _ in range(3000)))
    with pytest.raises(DbcError) as err:
        load_dbc(p)
    text = str(err.value)
    assert "\n" not in text and len(text) < 400 + len(str(p))
    assert all(c.isprintable() for c in text)
