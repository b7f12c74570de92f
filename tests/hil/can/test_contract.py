"""The nodes' DBC contract and its check (hil/can/contract.py)."""

from __future__ import annotations

import ast
import re
from pathlib import Path
from typing import Any

import pytest

import dbc
from hil.can.contract import (
    CONTROLLER_SENDS,
    NODE_CONTRACT,
    NODE_UNITS,
    NODE_VALUE_TABLES,
    check_node_contract,
    check_nodes_loaded,
    node_messages,
)
from hil.can.database import (
    BUS_NAMES,
    E2E_SIGNALS,
    check_database,
    check_files,
    load_bus,
    load_dbc,
    shipped_files,
)
from hil.errors import DbcError

from .conftest import FILES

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
