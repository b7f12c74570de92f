"""Topics and JSON schemas of the project's MCAP logs.

Every channel uses ``message_encoding="json"`` with a ``jsonschema`` schema, so Foxglove plots
every field without plugins. Topics (see docs/logs.md):

==========================  ==============================  ====================================
topic                       schema name                     content
==========================  ==============================  ====================================
``/can/<bus>/frames``       ``hil.CanFrame``                every raw CAN frame seen or sent
``/decoded/<MESSAGE>``      ``hil.decoded.<MESSAGE>``       physical signals of one DBC message
``/events``                 ``foxglove.Log``                faults, check failures, state, drops
``/controller/state``       ``hil.ControllerState``         controller internals, per leg
``/emulator/truth``         ``hil.EmulatorTruth``           plant-emulator true state, per leg
==========================  ==============================  ====================================

All times are integer nanoseconds; the MCAP ``log_time`` of every message equals its ``t_ns``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from enum import IntEnum
from typing import Any, Final

#: MCAP profile and encodings of our files.
PROFILE: Final = ""
MESSAGE_ENCODING: Final = "json"
SCHEMA_ENCODING: Final = "jsonschema"

#: Topic of the events (`foxglove.Log`).
EVENTS_TOPIC: Final = "/events"
#: Prefix of the decoded-signal topics: ``/decoded/<MESSAGE>``.
DECODED_PREFIX: Final = "/decoded/"
CONTROLLER_STATE_TOPIC: Final = "/controller/state"
CONTROLLER_LOOP_TOPIC: Final = "/controller/loop"
EMULATOR_TRUTH_TOPIC: Final = "/emulator/truth"

#: Media type of the DBC attachments; their names are ``dbc/<bus>/<file name>``.
DBC_MEDIA_TYPE: Final = "application/x-dbc"
#: Metadata record the writer adds when it closes: counts of written/dropped/failed items.
WRITER_STATS_METADATA: Final = "hil.log.writer"

_FRAME_TOPIC_RE: Final = re.compile(r"^/can/([A-Za-z0-9_.\-]+)/frames$")
_BUS_BAD_CHARS: Final = re.compile(r"[^A-Za-z0-9_.\-]")


class LogLevel(IntEnum):
    """Levels of `foxglove.Log` (the values are Foxglove's)."""

    UNKNOWN = 0
    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5


class EventKind:
    """Values of the ``kind`` field of ``/events`` (our extension of `foxglove.Log`)."""

    INFO: Final = "info"
    CHECK_FAILURE: Final = "check_failure"
    FAULT: Final = "fault"
    STATE: Final = "state"
    DROP: Final = "drop"


def bus_name(raw: str) -> str:
    """Topic-safe bus name: characters outside ``[A-Za-z0-9_.-]`` become ``_`` (``""`` -> can)."""
    return _BUS_BAD_CHARS.sub("_", raw) or "can"


def frame_topic(bus: str) -> str:
    """Topic of the raw frames of ``bus``: ``/can/<bus>/frames``."""
    return f"/can/{bus_name(bus)}/frames"


def frame_topic_bus(topic: str) -> str | None:
    """The bus of a raw-frame topic, or None if ``topic`` is not ``/can/<bus>/frames``."""
    match = _FRAME_TOPIC_RE.match(topic)
    return match.group(1) if match else None


def decoded_topic(message_name: str) -> str:
    """Topic of the decoded signals of DBC message ``message_name``."""
    return f"{DECODED_PREFIX}{message_name}"


def _num(description: str, unit: str) -> dict[str, Any]:
    return {"type": "number", "description": f"{description} [{unit}]", "unit": unit}


def _numbers(description: str) -> dict[str, Any]:
    return {"type": "array", "items": {"type": "number"}, "description": description}


def _per_leg(item: dict[str, Any], description: str) -> dict[str, Any]:
    return {"type": "array", "items": item, "description": f"{description}, one entry per leg"}


_T_NS: Final[dict[str, Any]] = {
    "type": "integer",
    "minimum": 0,
    "description": "time of the sample (equals the MCAP log time) [ns]",
    "unit": "ns",
}

#: One raw CAN frame (``/can/<bus>/frames``).
FRAME_SCHEMA: Final[dict[str, Any]] = {
    "title": "hil.CanFrame",
    "description": "A raw CAN or CAN FD frame seen (rx) or sent (tx) on one bus",
    "type": "object",
    "properties": {
        "t_ns": _T_NS,
        "bus": {"type": "string", "description": "logical bus name (e.g. valves, sensors)"},
        "channel": {"type": "string", "description": "interface channel (e.g. vcan0)"},
        "id": {"type": "integer", "minimum": 0, "description": "arbitration id"},
        "extended": {"type": "boolean", "description": "29-bit identifier"},
        "fd": {"type": "boolean", "description": "CAN FD frame"},
        "brs": {"type": "boolean", "description": "CAN FD bit-rate switch"},
        "esi": {"type": "boolean", "description": "CAN FD error-state indicator"},
        "error": {"type": "boolean", "description": "error frame"},
        "remote": {"type": "boolean", "description": "remote transmission request"},
        "dir": {"type": "string", "enum": ["rx", "tx"], "description": "received or sent"},
        "dlc": {"type": "integer", "minimum": 0, "maximum": 15, "description": "data length code"},
        "data": {
            "type": "array",
            "items": {"type": "integer", "minimum": 0, "maximum": 255},
            "description": "payload bytes",
        },
    },
    "required": ["t_ns", "bus", "id", "dir", "dlc", "data"],
}

#: An event (``/events``): Foxglove's `foxglove.Log` plus our ``kind`` field.
LOG_SCHEMA: Final[dict[str, Any]] = {
    "title": "foxglove.Log",
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "title": "time",
            "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
            },
            "description": "Timestamp of log message",
        },
        "level": {
            "title": "foxglove.LogLevel",
            "description": "Log level",
            "oneOf": [{"title": lv.name, "const": int(lv)} for lv in LogLevel],
        },
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
        "kind": {
            "type": "string",
            "enum": ["info", "check_failure", "fault", "state", "drop"],
            "description": "hil extension: what the event reports (info review counts these)",
        },
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}

#: Controller internals (``/controller/state``), one message per control period. Arrays are
#: indexed by leg (0 = leg 1). ``z`` is the Brunovsky state of eq. (12) (y, dy/dt, d2y/dt2),
#: ``z_c`` the servo-compensator state of eqs. (13)-(14), ``v`` the linear-loop input of eq. (12)
#: and ``u = x_v`` the spool command from the feedback linearisation of eq. (7).
CONTROLLER_STATE_SCHEMA: Final[dict[str, Any]] = {
    "title": "hil.ControllerState",
    "description": "LQR tracking controller internals, one sample per control period",
    "type": "object",
    "properties": {
        "t_ns": _T_NS,
        "t": _num("controller time", "s"),
        "y_ref": _per_leg(_num("reference rod displacement", "m"), "y_ref"),
        "y": _per_leg(_num("measured rod displacement", "m"), "y"),
        "e": _per_leg(_num("tracking error y_ref - y", "m"), "e"),
        "z": _per_leg(
            _numbers("z = (y [m], dy/dt [m/s], d2y/dt2 [m/s^2]), eq. (12)"),
            "z",
        ),
        "z_c": _per_leg(
            _numbers("servo-compensator state, eqs. (13)-(14)"),
            "z_c",
        ),
        "v": _per_leg(_num("linear-loop input v of eq. (12)", "m/s^3"), "v"),
        "u": _per_leg(_num("spool displacement command u = x_v", "m"), "u"),
        "mode": {"type": "string", "description": "controller mode (e.g. idle, run, fault)"},
        "tau": _num("scenario time since RUNNING began", "s"),
        "rpy_ref_deg": _numbers("task-space scenarios: reference roll, pitch, yaw [deg]"),
        "rpy_deg": _numbers("task-space scenarios: roll, pitch, yaw from the measured legs [deg]"),
        "lag_ns": {
            "type": "integer",
            "description": "lateness of this period on the loop timer's schedule [ns]",
            "unit": "ns",
        },
    },
    "required": ["t_ns", "t", "y_ref", "y", "e", "z", "z_c", "v", "u", "mode"],
}

#: The controller loop's missed deadlines (``/controller/loop``): one message per cycle in
#: which the loop's total changed (none in lockstep, none while real time keeps its period).
#: A stall counts once, however many deadlines it skips.
#: Process replay (`hil.logs.process_replay`) feeds ``overruns`` back to the node, so that the
#: ``CYCLE_OVERRUN`` budget and the heartbeat's ``CycleOverruns`` replay exactly.
CONTROLLER_LOOP_SCHEMA: Final[dict[str, Any]] = {
    "title": "hil.ControllerLoop",
    "description": "missed loop deadlines, one sample per cycle in which their total changed",
    "type": "object",
    "properties": {
        "t_ns": _T_NS,
        "overruns": {
            "type": "integer",
            "description": "missed deadlines since the loop started",
        },
        "counted": {
            "type": "integer",
            "description": "of these, within limits.overrun_window (what CYCLE_OVERRUN budgets)",
        },
    },
    "required": ["t_ns", "overruns", "counted"],
}


def loop_counts(record: Mapping[str, Any]) -> tuple[int, int]:
    """``(overruns, counted)`` of a ``/controller/loop`` record.

    Raises
    ------
    KeyError
        A field is missing.
    ValueError
        A field is not a non-negative integer (callers turn both into `LogFileError`).
    """
    out = []
    for key in ("overruns", "counted"):
        v = record[key]
        if type(v) is not int or v < 0:
            raise ValueError(f"{key} must be a non-negative integer, got {v!r}")
        out.append(v)
    return out[0], out[1]


#: Plant-emulator true state (``/emulator/truth``); arrays indexed by leg, state of eq. (7).
EMULATOR_TRUTH_SCHEMA: Final[dict[str, Any]] = {
    "title": "hil.EmulatorTruth",
    "description": "True state of the emulated hydraulic legs, one sample per plant step",
    "type": "object",
    "properties": {
        "t_ns": _T_NS,
        "t": _num("emulator time", "s"),
        "y": _per_leg(_num("rod displacement x1", "m"), "y"),
        "ydot": _per_leg(_num("rod velocity x2", "m/s"), "ydot"),
        "p1": _per_leg(_num("chamber-1 pressure x3", "Pa"), "p1"),
        "p2": _per_leg(_num("chamber-2 pressure x4", "Pa"), "p2"),
        "xv": _per_leg(_num("spool displacement", "m"), "xv"),
        "F_L": _per_leg(_num("load force", "N"), "F_L"),
        "spool_target": _per_leg(_num("the valve driver's spool target", "m"), "spool_target"),
        "valve_state": _per_leg(
            {"type": "string", "description": "valve driver state (INIT, DISABLED, ...)"},
            "valve_state",
        ),
        "rpy_deg": _numbers("coupled platform: roll, pitch, yaw [deg]"),
        "omega": _numbers("coupled platform: angular velocity [rad/s]"),
        "leg_force": _per_leg(_num("coupled platform: leg force", "N"), "leg_force"),
        "internal_force": _num("coupled platform: internal (force-fighting) force n . F", "N"),
    },
    "required": ["t_ns", "t", "y", "ydot", "p1", "p2", "xv", "F_L"],
}


def decoded_message_schema(
    message: Any, bus: str | None = None, source: str | None = None
) -> dict[str, Any]:
    """JSON schema of the decoded signals of one cantools message.

    Parameters
    ----------
    message : cantools.database.can.Message
        The DBC message; its signals become number properties carrying their DBC unit (as a
        ``unit`` keyword and in the ``description``) and their DBC minimum/maximum.
    bus : str, optional
        Logical bus the message travels on (goes into the description).
    source : str, optional
        DBC file name (goes into the description).

    Returns
    -------
    dict
        A jsonschema object with ``t_ns`` plus one property per signal.
    """
    props: dict[str, Any] = {
        "t_ns": _T_NS,
        "bus": {"type": "string", "description": "bus the frame was on (when logged)"},
    }
    for sig in message.signals:
        unit = sig.unit or ""
        prop: dict[str, Any] = {
            "type": "number",
            "unit": unit,
            "description": f"{sig.comment or sig.name} [{unit or '-'}]",
        }
        if sig.minimum is not None:
            prop["minimum"] = sig.minimum
        if sig.maximum is not None:
            prop["maximum"] = sig.maximum
        props[sig.name] = prop
    where = f" on bus {bus}" if bus else ""
    period = f", period {message.cycle_time} ms" if message.cycle_time else ""
    origin = f", from {source}" if source else ""
    return {
        "title": f"hil.decoded.{message.name}",
        "description": (
            f"Signals of {message.name} (frame 0x{message.frame_id:X}{where}{period}{origin})"
        ),
        "type": "object",
        "properties": props,
        "required": ["t_ns"],
    }
