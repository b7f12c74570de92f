"""Raw CAN frames as ``hil.CanFrame`` JSON records (``/can/<bus>/frames``) and back.

The writer thread serialises frames with a prebuilt template (about three times faster than
`json.dumps`); `frame_from_record` turns a decoded record back into a `can.Message`.
"""

from __future__ import annotations

import json
from typing import Any, Final

import can

#: Bits of the flag word that travels through the writer's queue with each frame.
EXTENDED: Final = 1
FD: Final = 2
BRS: Final = 4
ESI: Final = 8
ERROR: Final = 16
REMOTE: Final = 32
TX: Final = 64


def _flag_text(flags: int) -> str:
    def b(bit: int) -> str:
        return "true" if flags & bit else "false"

    return (
        f'"extended":{b(EXTENDED)},"fd":{b(FD)},"brs":{b(BRS)},"esi":{b(ESI)},'
        f'"error":{b(ERROR)},"remote":{b(REMOTE)},"dir":"{"tx" if flags & TX else "rx"}"'
    )


_FLAG_TEXT: Final = tuple(_flag_text(f) for f in range(128))


def flags_of(msg: can.Message, rx: bool | None = None) -> int:
    """Flag word of a python-can message; ``rx`` overrides ``msg.is_rx`` when given."""
    is_rx = msg.is_rx if rx is None else rx
    return (
        (EXTENDED if msg.is_extended_id else 0)
        | (FD if msg.is_fd else 0)
        | (BRS if msg.bitrate_switch else 0)
        | (ESI if msg.error_state_indicator else 0)
        | (ERROR if msg.is_error_frame else 0)
        | (REMOTE if msg.is_remote_frame else 0)
        | (0 if is_rx else TX)
    )


def record_prefix(bus: str, channel: str) -> str:
    """The constant start of every record of one (bus, channel) pair."""
    return f'{{"bus":{json.dumps(bus)},"channel":{json.dumps(channel)},"t_ns":'


def frame_json(
    prefix: str, t_ns: int, arbitration_id: int, data: bytes, flags: int, dlc: int
) -> bytes:
    """Serialise one frame to its ``hil.CanFrame`` JSON record.

    Parameters
    ----------
    prefix : str
        `record_prefix` of the frame's bus and channel.
    t_ns : int
        Frame timestamp [ns].
    arbitration_id : int
        Identifier (11 or 29 bits).
    data : bytes
        Payload.
    flags : int
        Flag word (`EXTENDED` | `FD` | ... | `TX`).
    dlc : int
        Data length code.
    """
    payload = ",".join(map(str, data))
    return (
        f'{prefix}{t_ns},"id":{arbitration_id},{_FLAG_TEXT[flags & 127]},'
        f'"dlc":{dlc},"data":[{payload}]}}'
    ).encode()


def frame_template(prefix: str, flags: int, length: int) -> bytes:
    """The `frame_json` record as a ``bytes`` %-template, for a payload of ``length`` bytes.

    ``frame_template(prefix, flags, len(data)) % (t_ns, arbitration_id, dlc, *data)`` is
    ``frame_json(prefix, t_ns, arbitration_id, data, flags, dlc)`` when ``t_ns``,
    ``arbitration_id`` and ``dlc`` are exact ints and ``data`` is bytes (``%d`` of an int is
    its ``str``); one format instead of a join, an f-string and an encode.

    Parameters
    ----------
    prefix : str
        `record_prefix` of the frame's bus and channel.
    flags : int
        Flag word (only its low 7 bits enter the record, as in `frame_json`).
    length : int
        Payload length [bytes].
    """
    payload = ",".join(["%d"] * length)
    text = (
        f'{prefix.replace("%", "%%")}%d,"id":%d,{_FLAG_TEXT[flags & 127]},'
        f'"dlc":%d,"data":[{payload}]}}'
    )
    return text.encode()


def frame_from_record(record: dict[str, Any]) -> can.Message:
    """The `can.Message` of a ``hil.CanFrame`` record (timestamp in seconds, channel = bus).

    Raises
    ------
    KeyError, TypeError, ValueError
        If the record is not a ``hil.CanFrame`` (callers turn this into `LogFileError`).
    """
    return can.Message(
        timestamp=int(record["t_ns"]) / 1e9,
        arbitration_id=int(record["id"]),
        is_extended_id=bool(record.get("extended", False)),
        is_fd=bool(record.get("fd", False)),
        bitrate_switch=bool(record.get("brs", False)),
        error_state_indicator=bool(record.get("esi", False)),
        is_error_frame=bool(record.get("error", False)),
        is_remote_frame=bool(record.get("remote", False)),
        is_rx=record.get("dir", "rx") != "tx",
        dlc=int(record["dlc"]),
        data=bytes(record["data"]),
        channel=record.get("bus"),
        check=False,
    )
