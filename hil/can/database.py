"""Strict loading and rule checking of the rig's DBC files.

A bus is the set of shipped DBC files whose network attribute ``BusName`` names it ("valves",
"sensors"). `load_dbc` loads one file with cantools' ``strict=True``; `check_database` lists the
project's rule violations of one database; `check_files` adds the rules across the files of a
bus; `load_bus` loads, checks and merges the files of a bus and raises `DbcError` on any
violation (fail at start-up, not in the loop). `frame_spec` gives the DBC attributes of one
message (cycle time, E2E profile and data ID, ...) resolved against the file's defaults.
What the nodes use of each bus is `hil.can.contract` (``hil dbc check --nodes``).

The message attributes the rig's files define (see docs/can.md)::

    GenMsgCycleTime  INT   period in ms (> 0 for every message)
    LoopSynchronous  INT   1: sent once per control cycle, period scales with the loop rate
    ControlRelevant  INT   1 (default): must carry the E2E CRC and alive counter
    E2EProfile       ENUM  "NONE" | "PROFILE2" (AUTOSAR E2E profile 2)
    E2EDataID        INT   1..255, the profile-2 data ID (0 = unset), unique on a bus
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections import defaultdict
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import cantools
from cantools.database.can import Database, Message, Signal

import dbc
from hil.errors import DbcError

#: The rig's buses (one CAN channel each).
BUS_NAMES: Final = ("valves", "sensors")
#: Default control-loop period of the rig [s]; ``LoopSynchronous`` frames declare it.
DEFAULT_LOOP_PERIOD_S: Final = 0.002
#: E2E profile used by the rig (AUTOSAR profile 2: CRC-8 in byte 0, 4-bit counter in byte 1).
PROFILE2: Final = "PROFILE2"
#: Names of the E2E signals the packer fills and the parser checks.
CRC_SIGNAL: Final = "CRC"
COUNTER_SIGNAL: Final = "Counter"
E2E_SIGNALS: Final = frozenset({CRC_SIGNAL, COUNTER_SIGNAL})
#: Coarsest allowed resolution (signal scale) per unit.
RESOLUTION_LIMITS: Final[dict[str, float]] = {
    "m": 1e-6,  # position: 1 um
    "m/s": 1e-4,  # velocity
    "%": 0.1,  # spool stroke
    "Pa": 1e4,  # pressure: 0.1 bar
}
#: cantools' name for "no node" in senders and receivers (the DBC's placeholder).
NO_NODE: Final = "Vector__XXX"


@dataclass(frozen=True)
class FrameSpec:
    """The project-relevant DBC attributes of one message, defaults resolved.

    Attributes
    ----------
    name, frame_id, is_extended, length :
        As in the DBC (``length`` is the DLC in bytes).
    cycle_time_s : float or None
        ``GenMsgCycleTime`` in seconds; None when missing or zero.
    loop_synchronous : bool
        Sent once per control cycle (its period follows the loop rate).
    control_relevant : bool
        Must be E2E protected.
    e2e_profile : str
        ``"NONE"`` or ``"PROFILE2"``.
    e2e_data_id : int
        Profile-2 data ID (0 when unset).
    senders, receivers : tuple of str
        Transmitting node(s) and the union of the signals' receivers.
    """

    name: str
    frame_id: int
    is_extended: bool
    length: int
    cycle_time_s: float | None
    loop_synchronous: bool
    control_relevant: bool
    e2e_profile: str
    e2e_data_id: int
    senders: tuple[str, ...]
    receivers: tuple[str, ...]

    @property
    def protected(self) -> bool:
        """True when the frame carries an E2E profile-2 CRC and counter."""
        return self.e2e_profile == PROFILE2


def _one_line(err: BaseException) -> str:
    """The error on one line: whitespace runs as one space, other non-printable characters
    escaped (a binary file's bytes in cantools' excerpt), at most 300 characters."""
    text = " ".join(str(err).split()) or type(err).__name__
    text = "".join(c if c.isprintable() else f"\\x{ord(c):02x}" for c in text)
    return text if len(text) <= 300 else text[:297] + "..."


@contextlib.contextmanager
def _quiet_overwrites() -> Iterator[None]:
    """Silence cantools' "Overwriting message" warning: `check_database` reports duplicates."""

    def drop(record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Overwriting message")

    logger = logging.getLogger("cantools.database.can.database")
    logger.addFilter(drop)
    try:
        yield
    finally:
        logger.removeFilter(drop)


def load_dbc(path: str | Path) -> Database:
    """Load one DBC file strictly (overlapping signals, signals beyond the DLC are errors).

    Raises
    ------
    DbcError
        The file is missing, unreadable or not valid DBC; the message names the file.
    """
    try:
        with _quiet_overwrites():
            db = cantools.database.load_file(str(path), database_format="dbc", strict=True)
    except (cantools.database.Error, OSError, UnicodeDecodeError, ValueError) as err:
        raise DbcError(f"{path}: {_one_line(err)}") from err
    if not isinstance(db, Database):  # pragma: no cover - database_format="dbc" gives CAN
        raise DbcError(f"{path}: not a CAN database")
    return db


def attribute(db: Database, message: Message, name: str) -> Any:
    """Value of the message attribute ``name``, the file's default if unset (ENUM as label)."""
    definitions = db.dbc.attribute_definitions if db.dbc is not None else {}
    definition = definitions.get(name)
    attrs = message.dbc.attributes if message.dbc is not None else {}
    value: Any
    if name in attrs:
        value = attrs[name].value
        definition = attrs[name].definition
    elif definition is not None:
        value = definition.default_value
    else:
        return None
    choices: list[Any] = list(getattr(definition, "choices", None) or [])
    enum = definition is not None and definition.type_name == "ENUM"
    if enum and isinstance(value, int) and 0 <= value < len(choices):
        return choices[value]
    if definition is not None and definition.type_name in ("INT", "HEX") and value is not None:
        return int(value)
    return value


def bus_name(db: Database) -> str | None:
    """The network attribute ``BusName`` of a database, or None."""
    if db.dbc is None or "BusName" not in db.dbc.attributes:
        return None
    value = db.dbc.attributes["BusName"].value
    return str(value) if value else None


def frame_spec(db: Database, message: Message) -> FrameSpec:
    """Resolve the project's attributes of ``message`` (see the module docstring)."""
    cycle_ms = attribute(db, message, "GenMsgCycleTime")
    receivers = sorted({r for s in message.signals for r in s.receivers if r != NO_NODE})
    return FrameSpec(
        name=message.name,
        frame_id=message.frame_id,
        is_extended=message.is_extended_frame,
        length=message.length,
        cycle_time_s=float(cycle_ms) / 1000.0 if cycle_ms else None,
        loop_synchronous=bool(attribute(db, message, "LoopSynchronous") or 0),
        control_relevant=bool(attribute(db, message, "ControlRelevant") in (None, 1)),
        e2e_profile=str(attribute(db, message, "E2EProfile") or "NONE"),
        e2e_data_id=int(attribute(db, message, "E2EDataID") or 0),
        senders=tuple(s for s in message.senders if s != NO_NODE),
        receivers=tuple(receivers),
    )


def raw_limits(signal: Signal) -> tuple[int, int]:
    """Raw integer range of the signal's bit field."""
    if signal.is_signed:
        return -(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1
    return 0, (1 << signal.length) - 1


def physical_to_raw_bounds(signal: Signal) -> tuple[int, int]:
    """Raw values of the signal's physical minimum and maximum (rounded inwards).

    A bound within 1e-6 raw steps of an integer counts as that integer, so that a limit like
    8 m at 1e-6 m per bit gives exactly 8_000_000 despite floating-point division.

    Raises
    ------
    DbcError
        A scale of 0, or limits that are no finite raw value at the signal's scale.
    """
    if not signal.scale or not math.isfinite(signal.scale):
        raise DbcError(f"signal {signal.name}: scale {signal.scale!r} (must be finite, not 0)")
    lo_raw, hi_raw = raw_limits(signal)
    if signal.minimum is None or signal.maximum is None:
        return lo_raw, hi_raw

    def snap(x: float, rounding: Any) -> int:
        r = round(x)
        return int(r) if abs(x - r) <= 1e-6 * max(1.0, abs(r)) else int(rounding(x))

    a = (signal.minimum - signal.offset) / signal.scale
    b = (signal.maximum - signal.offset) / signal.scale
    if not (math.isfinite(a) and math.isfinite(b)):
        raise DbcError(
            f"signal {signal.name}: limits [{signal.minimum:g}, {signal.maximum:g}] are no "
            f"finite raw value at scale {signal.scale:g}"
        )
    if signal.scale < 0:
        a, b = b, a
    return snap(a, math.ceil), snap(b, math.floor)


def _is_physical(signal: Signal) -> bool:
    return bool(signal.scale != 1 or signal.offset != 0 or signal.is_float)


def _used_bytes(message: Message) -> int:
    last = 0
    for s in message.signals:
        if s.byte_order == "little_endian":
            last = max(last, (s.start + s.length - 1) // 8 + 1)
        else:  # Motorola: start is the MSB in sawtooth numbering; the LSB byte is the last one
            msb = (s.start // 8) * 8 + (7 - s.start % 8)
            last = max(last, (msb + s.length - 1) // 8 + 1)
    return last


def _check_e2e_layout(message: Message, where: str) -> list[str]:
    out: list[str] = []
    sigs = {s.name: s for s in message.signals}
    for name, start, length in ((CRC_SIGNAL, 0, 8), (COUNTER_SIGNAL, 8, 4)):
        s = sigs.get(name)
        if s is None:
            out.append(f"{where}: control-relevant frame has no {name} signal")
        elif (s.start, s.length, s.byte_order, s.is_signed) != (
            start,
            length,
            "little_endian",
            False,
        ):
            out.append(
                f"{where}: E2E profile 2 expects {name} at bit {start}, {length} bits, unsigned "
                f"little-endian; got bit {s.start}, {s.length} bits, "
                f"{'signed' if s.is_signed else 'unsigned'} {s.byte_order.replace('_', '-')}"
            )
    if message.length < 2:
        out.append(f"{where}: E2E profile 2 needs a DLC of at least 2, got {message.length}")
    return out


def _check_signal(message: Message, s: Signal, where: str) -> list[str]:
    out: list[str] = []
    here = f"{where}: signal {s.name}"
    if not [r for r in s.receivers if r != NO_NODE]:
        out.append(f"{here}: no receiver")
    if s.is_float:
        out.append(f"{here}: float signals are not supported by the hil packer")
    if s.minimum is None or s.maximum is None:
        out.append(f"{here}: no minimum/maximum (write [min|max] in the SG_ line)")
    else:
        if s.minimum > s.maximum:
            out.append(f"{here}: minimum {s.minimum} > maximum {s.maximum}")
        lo_raw, hi_raw = raw_limits(s)
        try:
            lo, hi = physical_to_raw_bounds(s)
        except DbcError as err:
            out.append(f"{where}: {err}")
            lo, hi = lo_raw, hi_raw  # reported: no range check on top
        if lo < lo_raw or hi > hi_raw:
            out.append(
                f"{here}: range [{s.minimum}, {s.maximum}] needs raw values [{lo}, {hi}] but "
                f"{s.length} {'signed' if s.is_signed else 'unsigned'} bits hold "
                f"[{lo_raw}, {hi_raw}]"
            )
    if _is_physical(s) and not s.unit:
        out.append(f"{here}: physical signal (scale {s.scale}, offset {s.offset}) has no unit")
    limit = RESOLUTION_LIMITS.get(s.unit or "")
    if limit is not None and abs(s.scale) > limit * (1 + 1e-9):
        out.append(f"{here}: resolution {s.scale} {s.unit} is coarser than the limit {limit}")
    return out


def check_database(db: Database, *, source: str = "") -> list[str]:
    """Violations of the project's DBC rules in one database, one line each (empty: all good).

    Rules: the network has a ``BusName``; every message has a cycle time, a transmitter, a
    receiver for every signal, min/max on every signal that fit its bit field, a unit on
    every scaled signal, resolution within `RESOLUTION_LIMITS`, a minimal DLC, no
    multiplexing; loop-synchronous messages declare the default loop period; every
    control-relevant message uses E2E profile 2 with a data ID and the CRC/Counter layout
    the profile requires; frame IDs, names and data IDs are unique.
    """
    prefix = f"{source}: " if source else ""
    out: list[str] = []
    if bus_name(db) is None:
        out.append(f'{prefix}no BusName network attribute (BA_ "BusName" "<bus>";)')
    ids: dict[tuple[int, bool], str] = {}
    names: set[str] = set()
    data_ids: dict[int, str] = {}
    for m in db.messages:
        spec = frame_spec(db, m)
        where = f"{prefix}message {m.name} (0x{m.frame_id:X})"
        key = (m.frame_id, m.is_extended_frame)
        if key in ids:
            out.append(f"{where}: duplicate frame ID, also used by {ids[key]}")
        ids.setdefault(key, m.name)
        if m.name in names:
            out.append(f"{where}: duplicate message name")
        names.add(m.name)
        if spec.cycle_time_s is None:
            out.append(f"{where}: no GenMsgCycleTime")
        elif spec.loop_synchronous and abs(spec.cycle_time_s - DEFAULT_LOOP_PERIOD_S) > 1e-9:
            out.append(
                f"{where}: LoopSynchronous frame must declare GenMsgCycleTime "
                f"{DEFAULT_LOOP_PERIOD_S * 1e3:g} ms, got {spec.cycle_time_s * 1e3:g} ms"
            )
        if not spec.senders:
            out.append(f"{where}: no transmitter")
        if m.is_multiplexed():
            out.append(f"{where}: multiplexed frames are not supported")
        used = _used_bytes(m)
        if used < m.length:
            out.append(f"{where}: DLC {m.length} but the signals need only {used} bytes")
        if spec.control_relevant:
            if spec.e2e_profile != PROFILE2:
                out.append(f"{where}: control-relevant frame without E2EProfile PROFILE2")
            out.extend(_check_e2e_layout(m, where))
        if spec.e2e_profile == PROFILE2:
            if not 1 <= spec.e2e_data_id <= 255:
                out.append(f"{where}: E2EDataID must be in 1..255, got {spec.e2e_data_id}")
            elif spec.e2e_data_id in data_ids:
                out.append(
                    f"{where}: E2EDataID {spec.e2e_data_id} also used by "
                    f"{data_ids[spec.e2e_data_id]}"
                )
            else:
                data_ids[spec.e2e_data_id] = m.name
        for s in m.signals:
            out.extend(_check_signal(m, s, where))
    return out


def check_files(paths: Iterable[str | Path], *, nodes: bool = False) -> list[str]:
    """Violations in DBC files, each checked alone and together with the files of its bus.

    Load errors are reported as violations (not raised). Across the files of one bus, frame
    IDs and data IDs must be unique; across buses a data ID may be reused only by the same
    frame (same name and ID, e.g. ``ESTOP`` on both buses). With ``nodes``, also what each
    bus the files belong to (by ``BusName``) lacks of what the nodes use
    (`hil.can.contract.check_nodes_loaded`).
    """
    out: list[str] = []
    loaded: list[tuple[str, Database]] = []
    for p in paths:
        try:
            loaded.append((str(p), load_dbc(p)))
        except DbcError as err:
            out.append(str(err))
    out += check_loaded(loaded)
    if nodes:
        from hil.can.contract import check_nodes_loaded  # it builds on this module

        out += check_nodes_loaded(loaded)
    return out


def check_loaded(loaded: Iterable[tuple[str, Database]]) -> list[str]:
    """`check_files` on databases already loaded, as ``(source, database)`` pairs."""
    out: list[str] = []
    by_bus: dict[str, list[tuple[str, Database]]] = defaultdict(list)
    for src, db in loaded:
        out.extend(check_database(db, source=src))
        by_bus[bus_name(db) or f"<no bus: {src}>"].append((src, db))
    global_ids: dict[int, tuple[str, int, str]] = {}
    for bus, members in by_bus.items():
        seen: dict[tuple[int, bool], tuple[str, str]] = {}
        seen_data: dict[int, tuple[str, str]] = {}
        for src, db in members:
            for m in db.messages:
                where = f"{src}: message {m.name} (0x{m.frame_id:X})"
                key = (m.frame_id, m.is_extended_frame)
                first = seen.setdefault(key, (src, m.name))
                if first[0] != src:  # duplicates inside one file: check_database reports them
                    out.append(
                        f"{where}: frame ID also used on bus {bus} by {first[1]} in {first[0]}"
                    )
                spec = frame_spec(db, m)
                if spec.e2e_profile != PROFILE2 or not spec.e2e_data_id:
                    continue
                first = seen_data.setdefault(spec.e2e_data_id, (src, m.name))
                if first[0] != src:
                    out.append(
                        f"{where}: E2EDataID {spec.e2e_data_id} also used on bus {bus} by "
                        f"{first[1]} in {first[0]}"
                    )
                owner = global_ids.setdefault(spec.e2e_data_id, (m.name, m.frame_id, src))
                if owner[2] != src and owner[:2] != (m.name, m.frame_id):
                    out.append(
                        f"{where}: E2EDataID {spec.e2e_data_id} also used by {owner[0]} "
                        f"(0x{owner[1]:X}) in {owner[2]}"
                    )
    return out


def shipped_files(bus: str | None = None) -> list[Path]:
    """The shipped DBC files, all or those of one bus."""
    files = dbc.files()
    if bus is None:
        return files
    return [p for p in files if bus_name(load_dbc(p)) == bus]


def load_bus(name: str, paths: Sequence[str | Path] | None = None) -> Database:
    """Load, check and merge the DBC files of bus ``name`` (default: the shipped files).

    Raises
    ------
    DbcError
        Unknown bus, a file fails to load, or any rule of `check_files` is violated.
    """
    if paths is None:  # each shipped file is loaded once, here
        shipped = [(p, load_dbc(p)) for p in dbc.files()]
        pairs = [(p, db) for p, db in shipped if bus_name(db) == name]
        if not pairs:
            known = ", ".join(sorted({bus_name(db) or "?" for _, db in shipped}))
            raise DbcError(f"unknown bus {name!r} (known: {known})")
    else:
        pairs = [(Path(p), load_dbc(p)) for p in paths]
        if not pairs:
            raise DbcError(f"bus {name!r}: no DBC files given")
    for p, db in pairs:
        if bus_name(db) != name:
            raise DbcError(f"{p}: BusName is {bus_name(db)!r}, expected {name!r}")
    dbs = [db for _, db in pairs]
    violations = check_loaded((str(p), db) for p, db in pairs)
    if violations:
        more = f" (and {len(violations) - 1} more)" if len(violations) > 1 else ""
        raise DbcError(f"{violations[0]}{more}")
    if len(dbs) == 1:
        return dbs[0]
    nodes = {n.name: n for db in dbs for n in db.nodes}
    return Database(
        messages=[m for db in dbs for m in db.messages],
        nodes=list(nodes.values()),
        version=dbs[0].version,
        dbc_specifics=dbs[0].dbc,
        strict=True,
    )


def choice_value(db: Database, message: str, signal: str, label: str) -> int:
    """Raw value of the value-table entry ``label`` of ``message.signal``.

    For example ``choice_value(db, "VALVE_CMD_1", "Mode", "SPOOL_POSITION") == 1``.

    Raises
    ------
    DbcError
        Unknown message, signal or label.
    """
    try:
        sig = db.get_message_by_name(message).get_signal_by_name(signal)
    except KeyError as err:
        raise DbcError(f"no signal {message}.{signal} in the database") from err
    for value, choice in (sig.choices or {}).items():
        if str(choice) == label:
            return int(value)
    known = ", ".join(str(c) for c in (sig.choices or {}).values()) or "none"
    raise DbcError(f"{message}.{signal} has no value {label!r} (known: {known})")


def consumed_ids(db: Database, node_kind: str) -> frozenset[int]:
    """Frame IDs of ``db`` that a node consumes: the controller every device's frames (the
    senders other than ``CTRL``), the emulator the controller's (it plays every device)."""
    if node_kind == "controller":
        return frozenset(m.frame_id for m in db.messages if m.senders and "CTRL" not in m.senders)
    return frozenset(m.frame_id for m in db.messages if m.senders and "CTRL" in m.senders)
