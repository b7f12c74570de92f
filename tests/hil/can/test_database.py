"""Strict DBC loading and the project's DBC rules (hil/can/database.py)."""

from __future__ import annotations

import ast
import re
from pathlib import Path
from typing import Any

import pytest

import dbc
from hil.can.database import (
    BUS_NAMES,
    CONTROLLER_SENDS,
    COUNTER_SIGNAL,
    CRC_SIGNAL,
    E2E_SIGNALS,
    NODE_CONTRACT,
    NODE_UNITS,
    NODE_VALUE_TABLES,
    RESOLUTION_LIMITS,
    check_database,
    check_files,
    check_node_contract,
    check_nodes_loaded,
    choice_value,
    frame_spec,
    load_bus,
    load_dbc,
    node_messages,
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


# -- the nodes' contract (NODE_CONTRACT) ---------------------------------------------------

ROOT = Path(__file__).resolve().parents[3]
NODE_SOURCES = (ROOT / "controller" / "node.py", ROOT / "plant_emulator" / "node.py")
#: Calls whose string arguments name DBC messages or signals in the nodes.
_DBC_CALLS = frozenset(
    {
        "pack",
        "values",
        "state",
        "get_message_by_name",
        "get_signal_by_name",
        "_send",
        "_send_plain",
        "send",
        "not_sent",
        "_signal",
        "_schedule",
        "Parser",
    }
)
_DBC_NAME = re.compile(r"[A-Z][A-Za-z0-9]*(_[A-Z0-9]+)*(_\{leg\})?")


def _leg_template(name: str) -> str:
    """``POS_1`` and ``f"POS_{i + 1}"`` (already ``POS_{leg}``) -> ``POS_{leg}``."""
    return re.sub(r"_\d+$", "_{leg}", name)


def _strings(node: ast.AST) -> set[str]:
    """String constants and f-strings (each formatted field as ``{leg}``) under ``node``."""
    out: set[str] = set()
    for n in ast.walk(node):
        if isinstance(n, ast.Constant) and isinstance(n.value, str):
            out.add(n.value)
        elif isinstance(n, ast.JoinedStr):
            out.add(
                "".join(str(v.value) if isinstance(v, ast.Constant) else "{leg}" for v in n.values)
            )
    return out


def _names_used(source: str, dbc_names: set[str]) -> tuple[set[str], set[str]]:
    """``(used, everything)``: the DBC names a node's source uses with the parser, packer or
    database (arguments of those calls, subscripts of decoded values, and any string that is a
    shipped DBC name), legs as ``{leg}``; and all its strings, legs as ``{leg}``."""
    tree = ast.parse(source)
    everything = {_leg_template(s) for s in _strings(tree)}
    used = everything & dbc_names
    for n in ast.walk(tree):
        found: set[str] = set()
        if isinstance(n, ast.Call):
            f = n.func
            name = (
                f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            )
            if name in _DBC_CALLS:
                for arg in n.args:
                    found |= _strings(arg)
        elif isinstance(n, ast.Subscript):
            found = _strings(n.slice)
        used |= {_leg_template(s) for s in found if _DBC_NAME.fullmatch(_leg_template(s))}
    return used, everything


def _shipped_names() -> set[str]:
    names: set[str] = set()
    for bus in BUS_NAMES:
        for m in load_bus(bus).messages:
            names.add(_leg_template(m.name))
            names.update(s.name for s in m.signals)
    return names - E2E_SIGNALS


def _contract_names() -> set[str]:
    return {n for msgs in NODE_CONTRACT.values() for n in msgs} | {
        s for msgs in NODE_CONTRACT.values() for sigs in msgs.values() for s in sigs
    }


def test_contract_holds_every_name_the_nodes_use_and_no_other() -> None:
    """Scans controller/node.py and plant_emulator/node.py: a message or signal they start to
    use must be added to NODE_CONTRACT, and one they stop using removed from it."""
    dbc_names = _shipped_names()
    used: set[str] = set()
    everything: set[str] = set()
    for path in NODE_SOURCES:
        u, e = _names_used(path.read_text(encoding="utf-8"), dbc_names)
        used |= u
        everything |= e
    contract = _contract_names()
    assert used - contract == set(), "used by the nodes, missing from NODE_CONTRACT"
    assert contract - everything == set(), "in NODE_CONTRACT, used by neither node"
    assert {"VALVE_CMD_{leg}", "POS_{leg}", "CTRL_HEARTBEAT", "SpoolSetpoint", "P2"} <= used


def test_the_scan_finds_a_new_name() -> None:
    """The scan can fail: names in the parser/packer calls and decoded values' subscripts."""
    source = (
        "v = parser.values('BRAKE_STATUS')\n"
        "x = v['Pressure']\n"
        "packer.pack(f'BRAKE_CMD_{i + 1}', {'Torque': 1.0}, t_ns)\n"
        "self.db['valves']\n"
    )
    used, _ = _names_used(source, _shipped_names())
    assert used - _contract_names() == {"BRAKE_STATUS", "Pressure", "BRAKE_CMD_{leg}", "Torque"}


def test_value_tables_are_the_nodes_enums() -> None:
    from controller.states import Fault, Mode
    from plant_emulator.valve_driver import ValveFault, ValveMode, ValveState

    def table(enum: Any) -> dict[int, str]:
        return {int(m.value): m.name for m in enum}

    assert dict(NODE_VALUE_TABLES["CTRL_HEARTBEAT.State"]) == table(Mode)
    assert dict(NODE_VALUE_TABLES["CTRL_HEARTBEAT.FaultCode"]) == table(Fault)
    assert dict(NODE_VALUE_TABLES["VALVE_STATUS_{leg}.State"]) == table(ValveState)
    assert dict(NODE_VALUE_TABLES["VALVE_STATUS_{leg}.FaultCode"]) == table(ValveFault)
    assert dict(NODE_VALUE_TABLES["VALVE_CMD_{leg}.Mode"]) == table(ValveMode)
    contract = {
        f"{m}.{s}" for msgs in NODE_CONTRACT.values() for m, sigs in msgs.items() for s in sigs
    }
    assert set(NODE_VALUE_TABLES) <= contract
    assert set(NODE_UNITS) <= contract
    assert {m for msgs in NODE_CONTRACT.values() for m in msgs} >= CONTROLLER_SENDS


def test_shipped_buses_meet_the_contract() -> None:
    for bus in BUS_NAMES:
        assert check_node_contract(load_bus(bus), bus, source=bus) == []
    assert check_files(shipped_files(), nodes=True) == []
    assert sorted(node_messages("valves"))[:3] == ["CTRL_HEARTBEAT", "CTRL_RESET", "ESTOP"]
    assert node_messages("sensors", n_legs=2)["PRES_2"] == "PRES_{leg}"
    with pytest.raises(DbcError, match="unknown bus 'chassis'"):
        node_messages("chassis")


def _edited(tmp_path: Path, edits: list[tuple[str, str]], name: str = "rig_valves.dbc") -> Path:
    """A copy of a shipped file with each ``(old, new)`` replaced exactly once."""
    text = dbc.path(name).read_text(encoding="utf-8")
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    p = tmp_path / f"edited_{name}"
    p.write_text(text, encoding="utf-8")
    return p


@pytest.mark.parametrize(
    ("edits", "expected"),
    [
        (
            [
                ("BU_: CTRL VALVE_1", "BU_: ECU CTRL VALVE_1"),
                ("BO_ 128 CTRL_HEARTBEAT: 5 CTRL", "BO_ 128 CTRL_HEARTBEAT: 5 ECU"),
            ],
            "message CTRL_HEARTBEAT (0x80): sent by ECU, expected CTRL",
        ),
        (
            [("BO_ 17 CTRL_RESET: 2 PANEL", "BO_ 17 CTRL_RESET: 2 CTRL")],
            "message CTRL_RESET (0x11): sent by CTRL, but the controller reads it "
            "(a device's frame)",
        ),
        (
            [
                (
                    'SG_ SpoolSetpoint : 16|16@1- (0.01,0) [-100|100] "%" VALVE_2',
                    'SG_ SpoolSetpoint : 16|16@1- (0.01,0) [-100|100] "pct" VALVE_2',
                )
            ],
            "message VALVE_CMD_2 (0x102): signal SpoolSetpoint: unit 'pct', the nodes use %",
        ),
        (
            [
                (
                    '5 "FAULT" ;\nVAL_ 128 FaultCode',
                    '5 "STOPPED" ;\nVAL_ 128 FaultCode',
                )
            ],
            "message CTRL_HEARTBEAT (0x80): signal State: value 5 is STOPPED in the table, the "
            "nodes mean FAULT",
        ),
        (
            [('VAL_ 257 Mode 0 "DISABLED" 1 "SPOOL_POSITION" 2 "HOLD" ;\n', "")],
            "message VALVE_CMD_1 (0x101): signal Mode: no value table (the nodes use 0 DISABLED, "
            "1 SPOOL_POSITION, 2 HOLD)",
        ),
        (
            [
                (
                    'SG_ State : 12|3@1+ (1,0) [0|5] "" VALVE_1',
                    'SG_ State : 12|3@1+ (1,0) [0|4] "" VALVE_1',
                )
            ],
            "message CTRL_HEARTBEAT (0x80): signal State: value 5 FAULT is outside the signal's "
            "range [0, 4]",
        ),
    ],
)
def test_each_contract_breach_is_one_line(
    tmp_path: Path, edits: list[tuple[str, str]], expected: str
) -> None:
    p = _edited(tmp_path, edits)
    assert check_database(load_dbc(p), source=str(p)) == []  # only the contract is broken
    assert check_node_contract(load_dbc(p), "valves", source=str(p)) == [f"{p}: {expected}"]


def test_units_of_the_sensors(tmp_path: Path) -> None:
    p = _edited(
        tmp_path,
        [
            (
                '[0|4] "" CTRL\n SG_ Position : 16|24@1- (1e-06,0) [-8|8] "m" CTRL\n'
                ' SG_ Velocity : 40|16@1- (0.0001,0) [-3.2|3.2] "m/s" CTRL\n\nBO_ 515',
                '[0|4] "" CTRL\n SG_ Position : 16|24@1- (0.001,0) [-8000|8000] "mm" CTRL\n'
                ' SG_ Velocity : 40|16@1- (0.0001,0) [-3.2|3.2] "m/s" CTRL\n\nBO_ 515',
            )
        ],
        name="rig_sensors.dbc",
    )
    findings = check_files([p], nodes=True)
    assert findings == [f"{p}: message POS_2 (0x202): signal Position: unit 'mm', the nodes use m"]


def test_a_bus_split_over_files_is_checked_as_one(tmp_path: Path) -> None:
    """The union of a bus's files is what the nodes get (`load_bus` merges them)."""
    first = _edited(tmp_path, [])
    findings = check_nodes_loaded([(str(first), load_dbc(first))])
    assert findings == []
    assert check_nodes_loaded([("x.dbc", load_dbc(FILES / "minimal.dbc"))]) == [
        "x.dbc: bus 'test' is none of the rig's buses (valves, sensors): the nodes do not use it"
    ]
