"""What the controller and the emulator use of each bus, as data: the nodes' DBC contract.

`NODE_CONTRACT` (with `CONTROLLER_SENDS`, `NODE_VALUE_TABLES`, `NODE_UNITS`) lists the
messages, signals, senders, units and value-table codes the nodes read and write;
`check_node_contract` and `check_nodes_loaded` list what a database lacks of it, one line each
(``hil dbc check --nodes``). The rules every DBC of the rig must follow are
`hil.can.database`'s.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping
from types import MappingProxyType
from typing import Final

from cantools.database.can import Database, Message, Signal

from hil.can.database import NO_NODE, bus_name, physical_to_raw_bounds, raw_limits
from hil.errors import DbcError

#: Legs of the rig; a per-leg message ``NAME_{leg}`` is ``NAME_1`` .. ``NAME_4``.
N_LEGS: Final = 4

#: What the controller (controller/node.py) and the emulator (plant_emulator/node.py) read
#: and write of each bus: message -> the signals they use, besides ``CRC`` and ``Counter``
#: (the packer's and parser's, which `check_database` covers). ``{leg}`` stands for the leg
#: number. tests/hil/can/test_contract.py scans the two nodes' sources, so that a name they
#: start to use cannot be missing here.
NODE_CONTRACT: Final[Mapping[str, Mapping[str, tuple[str, ...]]]] = MappingProxyType(
    {
        "valves": MappingProxyType(
            {
                "VALVE_CMD_{leg}": ("Enable", "Mode", "SpoolSetpoint"),
                "VALVE_STATUS_{leg}": ("State", "SpoolActual", "FaultCode"),
                "CTRL_HEARTBEAT": ("State", "FaultCode", "CycleOverruns"),
                "ESTOP": ("StopRequest",),
                "CTRL_RESET": ("ResetRequest",),
            }
        ),
        "sensors": MappingProxyType(
            {
                "POS_{leg}": ("Status", "Position", "Velocity"),
                "PRES_{leg}": ("Status", "P1", "P2"),
                "ESTOP": ("StopRequest",),
            }
        ),
    }
)
#: The messages the controller sends (its node is ``CTRL``, which `consumed_ids` relies on);
#: it reads every other message of the contract, and the emulator sends them.
CONTROLLER_SENDS: Final = frozenset({"VALVE_CMD_{leg}", "CTRL_HEARTBEAT"})
#: The codes the nodes send or compare, ``"MESSAGE.Signal"`` -> value -> label: the members of
#: `controller.states.Mode` and `Fault` and of `plant_emulator.valve_driver.ValveState`,
#: `ValveFault` and `ValveMode` (a test keeps them equal), and the sensors' ``Status`` 0 (OK),
#: the only one the controller accepts.
NODE_VALUE_TABLES: Final[Mapping[str, Mapping[int, str]]] = MappingProxyType(
    {
        "CTRL_HEARTBEAT.State": MappingProxyType(
            {0: "INIT", 1: "WAIT_SENSORS", 2: "READY", 3: "RUNNING", 4: "SAFE", 5: "FAULT"}
        ),
        "CTRL_HEARTBEAT.FaultCode": MappingProxyType(
            {
                0: "NONE",
                1: "SENSOR_TIMEOUT",
                2: "SENSOR_INVALID",
                3: "VALVE_TIMEOUT",
                4: "VALVE_FAULT",
                5: "ESTOP",
                6: "TRACKING_ERROR",
                7: "STROKE_LIMIT",
                8: "PRESSURE_LIMIT",
                9: "CYCLE_OVERRUN",
                10: "INTERNAL",
                11: "BUS_ERROR",
                12: "FORCE_LIMIT",
            }
        ),
        "VALVE_STATUS_{leg}.State": MappingProxyType(
            {0: "INIT", 1: "DISABLED", 2: "ENABLED", 3: "FAULT", 4: "SAFE"}
        ),
        "VALVE_STATUS_{leg}.FaultCode": MappingProxyType(
            {
                0: "NONE",
                1: "CMD_TIMEOUT",
                2: "CMD_E2E",
                3: "SPOOL_FOLLOWING",
                4: "SUPPLY_LOW",
                5: "OVERTEMP",
                6: "HEARTBEAT_LOST",
                7: "ESTOP",
                8: "INTERNAL",
            }
        ),
        "VALVE_CMD_{leg}.Mode": MappingProxyType({0: "DISABLED", 1: "SPOOL_POSITION", 2: "HOLD"}),
        "POS_{leg}.Status": MappingProxyType({0: "OK"}),
        "PRES_{leg}.Status": MappingProxyType({0: "OK"}),
    }
)
#: The units of the physical values the nodes read and write, ``"MESSAGE.Signal"`` -> unit
#: (SI; spool positions in % of the spool stroke x_v,max).
NODE_UNITS: Final[Mapping[str, str]] = MappingProxyType(
    {
        "VALVE_CMD_{leg}.SpoolSetpoint": "%",
        "VALVE_STATUS_{leg}.SpoolActual": "%",
        "POS_{leg}.Position": "m",
        "POS_{leg}.Velocity": "m/s",
        "PRES_{leg}.P1": "Pa",
        "PRES_{leg}.P2": "Pa",
    }
)
_CTRL: Final = "CTRL"


def node_messages(bus: str, n_legs: int = N_LEGS) -> dict[str, str]:
    """The messages of `NODE_CONTRACT` on ``bus``, legs spelled out: name -> its template.

    For example ``node_messages("sensors")["POS_2"] == "POS_{leg}"``.

    Raises
    ------
    DbcError
        ``bus`` is not one of the rig's buses.
    """
    if bus not in NODE_CONTRACT:
        raise DbcError(f"unknown bus {bus!r} (known: {', '.join(NODE_CONTRACT)})")
    out: dict[str, str] = {}
    for template in NODE_CONTRACT[bus]:
        if "{leg}" in template:
            out.update((template.format(leg=i), template) for i in range(1, n_legs + 1))
        else:
            out[template] = template
    return out


def check_node_contract(
    db: Database, bus: str, *, source: str = "", n_legs: int = N_LEGS
) -> list[str]:
    """What ``db``, the DBC of ``bus``, lacks of what the nodes use, one line each.

    Findings: a message of `NODE_CONTRACT` missing, or one of its signals; a message with the
    wrong sender (``CTRL`` must send exactly `CONTROLLER_SENDS`); a signal without the unit of
    `NODE_UNITS`; a signal of `NODE_VALUE_TABLES` without a value table, without one of the
    nodes' codes, with another label for it, or whose bit field cannot carry it. Empty: the
    nodes find everything they need.
    """
    return _contract_findings({m.name: (source, m) for m in db.messages}, bus, source, n_legs)


def check_nodes_loaded(
    loaded: Iterable[tuple[str, Database]], *, n_legs: int = N_LEGS
) -> list[str]:
    """`check_node_contract` on the union of the files of each bus, ``(source, database)``
    pairs; only the buses the files name (``BusName``) are checked. A file without a
    ``BusName`` is left to `check_database`; one of another bus is a finding."""
    by_bus: dict[str, dict[str, tuple[str, Message]]] = defaultdict(dict)
    sources: dict[str, list[str]] = defaultdict(list)
    out: list[str] = []
    for src, db in loaded:
        bus = bus_name(db)
        if bus is None:
            continue
        if bus not in NODE_CONTRACT:
            out.append(
                f"{src}: bus {bus!r} is none of the rig's buses ({', '.join(NODE_CONTRACT)}): "
                "the nodes do not use it"
            )
            continue
        sources[bus].append(src)
        for m in db.messages:
            by_bus[bus].setdefault(m.name, (src, m))
    for bus, messages in by_bus.items():
        out += _contract_findings(messages, bus, ", ".join(sources[bus]), n_legs)
    return out


def _contract_findings(
    messages: Mapping[str, tuple[str, Message]], bus: str, source: str, n_legs: int
) -> list[str]:
    out: list[str] = []
    for name, template in node_messages(bus, n_legs).items():
        sent = template in CONTROLLER_SENDS
        role = "the controller sends it" if sent else "the controller reads it"
        if name not in messages:
            out.append(f"{source}: bus {bus}: no message {name} ({role})")
            continue
        src, m = messages[name]
        where = f"{src}: message {name} (0x{m.frame_id:X})"
        senders = [s for s in m.senders if s != NO_NODE]
        if sent and _CTRL not in senders:
            out.append(f"{where}: sent by {', '.join(senders) or 'no node'}, expected {_CTRL}")
        elif not sent and _CTRL in senders:
            out.append(f"{where}: sent by {_CTRL}, but {role} (a device's frame)")
        signals = {s.name: s for s in m.signals}
        for sig_name in NODE_CONTRACT[bus][template]:
            sig = signals.get(sig_name)
            if sig is None:
                out.append(f"{where}: no signal {sig_name} ({role})")
                continue
            key = f"{template}.{sig_name}"
            unit = NODE_UNITS.get(key)
            if unit is not None and (sig.unit or "") != unit:
                out.append(
                    f"{where}: signal {sig_name}: unit {sig.unit or ''!r}, the nodes use {unit}"
                )
            table = NODE_VALUE_TABLES.get(key)
            if table is not None:
                out += _table_findings(sig, table, f"{where}: signal {sig_name}")
    return out


def _table_findings(sig: Signal, table: Mapping[int, str], here: str) -> list[str]:
    """A value table against the codes the nodes send or compare."""
    if not sig.choices:
        codes = ", ".join(f"{v} {label}" for v, label in table.items())
        return [f"{here}: no value table (the nodes use {codes})"]
    try:
        lo, hi = physical_to_raw_bounds(sig)
    except DbcError:  # check_database reports the signal's scale or limits
        lo, hi = raw_limits(sig)
    have = {int(v): str(label) for v, label in sig.choices.items()}
    out: list[str] = []
    for value, label in table.items():
        if value not in have:
            out.append(f"{here}: value table lacks {value} {label}")
        elif have[value] != label:
            out.append(
                f"{here}: value {value} is {have[value]} in the table, the nodes mean {label}"
            )
        if not lo <= value <= hi:
            out.append(f"{here}: value {value} {label} is outside the signal's range [{lo}, {hi}]")
    return out
