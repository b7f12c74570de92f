"""``hil log export``: JSON topics as CSV files, raw frames as ``candump -L``, ASC or BLF.

CSV: one file per topic (``/decoded/VALVE_CMD_1`` -> ``decoded_VALVE_CMD_1.csv``,
``/controller/state`` -> ``controller_state.csv``), first column ``t_ns``, nested arrays
flattened with 0-based indices (``y_ref[0]`` is leg 1, ``z[0][2]`` its d2y/dt2). Raw-frame
topics are not exported as CSV (use ``--candump``). If the log has raw frames and DBCs but no
decoded topic, the decoded CSVs are made by decoding the frames again.

ASC and BLF (Vector CANalyzer/CANoe) are written by python-can's own `can.ASCWriter` and
`can.BLFWriter`, which know a frame's bus only as an integer channel: each bus gets its own
(`channel_map`), numbered 1, 2, ... in the order of the run's bus table unless given.
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any, Final, Literal

import can

from hil.errors import LogFileError
from hil.logs.dbcs import FrameDecoder
from hil.logs.decode import decode_log
from hil.logs.reader import LogFile, with_progress
from hil.logs.schemas import DECODED_PREFIX, frame_topic_bus

#: CAN_ERR_FLAG of Linux SocketCAN, set on error frames' identifiers in candump output.
CAN_ERR_FLAG: Final = 0x20000000
CANFD_BRS: Final = 0x01
CANFD_ESI: Final = 0x02


def flatten(record: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested dicts (``a.b``) and lists (``a[0][1]``) into one level."""
    out: dict[str, Any] = {}

    def walk(key: str, value: Any) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f"{key}.{k}" if key else str(k), v)
        elif isinstance(value, list):
            for i, v in enumerate(value):
                walk(f"{key}[{i}]", v)
        else:
            out[key] = value

    walk(prefix, record)
    return out


def csv_name(topic: str) -> str:
    """CSV file name of a topic: non-alphanumerics become ``_``."""
    return re.sub(r"[^A-Za-z0-9_.\-]+", "_", topic.strip("/")) + ".csv"


def _rows(
    log: LogFile, decoder: FrameDecoder | None, tick: Callable[[int], None] | None
) -> Iterator[tuple[str, dict[str, Any]]]:
    topics = [t.topic for t in log.topics() if frame_topic_bus(t.topic) is None]
    has_decoded = any(t.startswith(DECODED_PREFIX) for t in topics)
    for topic, t_ns, rec in with_progress(log.messages(topics, log_time_order=False), tick):
        yield topic, {"t_ns": t_ns, **flatten({k: v for k, v in rec.items() if k != "t_ns"})}
    if not has_decoded and decoder:
        for d in decode_log(log, decoder):
            if "signals" in d:
                row = {"t_ns": d["t_ns"], "bus": d["bus"], **d["signals"]}
                yield DECODED_PREFIX + d["message"], row


def export_csv(
    log: LogFile,
    out_dir: str | Path,
    *,
    decoder: FrameDecoder | None = None,
    tick: Callable[[int], None] | None = None,
) -> dict[str, int]:
    """Write one CSV per JSON topic into ``out_dir``; returns rows written per file name.

    Two passes: the first collects every topic's columns (records may differ, e.g.
    multiplexed messages), the second writes; a missing field is an empty cell.
    """
    columns: dict[str, dict[str, None]] = {}
    for topic, row in _rows(log, decoder, None):
        cols = columns.setdefault(topic, {})
        for k in row:
            cols.setdefault(k, None)
    if not columns:
        raise LogFileError(f"{log.path}: no JSON topic to export as CSV")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, IO[str]] = {}
    writers: dict[str, Any] = {}
    counts: dict[str, int] = {}
    try:
        for topic, cols in columns.items():
            name = csv_name(topic)
            f = files[topic] = open(out / name, "w", newline="")  # noqa: SIM115
            writers[topic] = csv.DictWriter(f, fieldnames=list(cols), restval="")
            writers[topic].writeheader()
            counts[name] = 0
        for topic, row in _rows(log, decoder, tick):
            writers[topic].writerow(row)
            counts[csv_name(topic)] += 1
    finally:
        for opened in files.values():
            opened.close()
    return counts


def candump_line(bus: str, msg: can.Message) -> str:
    """One ``candump -L`` line: ``(sec.usec) iface ID#DATA`` (``ID##F`` + data for CAN FD)."""
    t_us = round(msg.timestamp * 1e6)
    sec, usec = divmod(t_us, 1_000_000)
    if msg.is_error_frame:
        ident = f"{CAN_ERR_FLAG | msg.arbitration_id:08X}"
    elif msg.is_extended_id:
        ident = f"{msg.arbitration_id:08X}"
    else:
        ident = f"{msg.arbitration_id:03X}"
    if msg.is_remote_frame:
        body = "R" if msg.dlc == 0 else f"R{msg.dlc}"
    elif msg.is_fd:
        flags = (CANFD_BRS if msg.bitrate_switch else 0) | (
            CANFD_ESI if msg.error_state_indicator else 0
        )
        body = f"#{flags:X}{bytes(msg.data).hex().upper()}"
    else:
        body = bytes(msg.data).hex().upper()
    return f"({sec}.{usec:06d}) {bus} {ident}#{body}"


def export_candump(
    log: LogFile,
    out: str | Path | IO[str],
    *,
    buses: Iterable[str] | None = None,
    tick: Callable[[int], None] | None = None,
) -> int:
    """Write the raw frames (interface name = bus name) in ``candump -L`` format.

    Returns
    -------
    int
        Number of lines written.
    """
    if not log.frame_topics():
        raise LogFileError(f"{log.path}: no raw frames (/can/<bus>/frames) to export")
    n = 0
    dst: IO[str] = open(out, "w") if isinstance(out, str | Path) else out  # noqa: SIM115
    try:
        for bus, msg in with_progress(log.frames(buses), tick):
            dst.write(candump_line(bus, msg) + "\n")
            n += 1
    finally:
        if isinstance(out, str | Path):
            dst.close()
    return n


# ---------------------------------------------------------------- ASC / BLF
#: Highest channel number ``--channel`` accepts (CANalyzer/CANoe count channels from 1).
MAX_CHANNEL: Final = 255
#: The marker each ASC/BLF file starts with, at log time 0, so that the file's times are the
#: log's (python-can's writers otherwise count from the first frame, BLF in whole ms).
TIME_ORIGIN_EVENT: Final = "hil log export: t = 0 s is the log's time origin"

VectorFormat = Literal["asc", "blf"]

_DIGITS: Final = re.compile(r"[0-9]+")


def bus_order(log: LogFile) -> list[str]:
    """The log's buses in a stable order: the run's bus table first, then the others sorted.

    The bus table is the ``buses`` mapping of the node configuration in the ``config``
    metadata record (``node_config``, JSON) that `hil run` and the nodes write; a log without
    it (e.g. from ``python -m can.logger``) gives the buses with frames, sorted by name. Buses
    of the table without frames keep their place, so a bus has the same number in the
    controller's and the emulator's log of one run.
    """
    with_frames = sorted(b for t in log.frame_topics() if (b := frame_topic_bus(t)) is not None)
    table: list[str] = []
    try:
        buses = json.loads(log.metadata().get("config", {}).get("node_config", "{}"))["buses"]
        if isinstance(buses, dict):
            table = [str(b) for b in buses]
    except (ValueError, KeyError, TypeError):
        table = []
    return [*table, *(b for b in with_frames if b not in table)]


def parse_channel_args(specs: Iterable[str]) -> dict[str, int]:
    """``--channel BUS=N`` arguments as ``{bus: N}``.

    Raises
    ------
    LogFileError
        Not ``BUS=N``, ``N`` not ASCII digits (``[0-9]+``: no sign, space or other script's
        digits, which `int` would take) for 1..`MAX_CHANNEL`, a bus given twice or two
        buses given the same channel.
    """
    out: dict[str, int] = {}
    for given in specs:
        spec = given if len(given) <= 60 else given[:57] + "..."  # as the messages show it
        bus, sep, number = given.partition("=")
        if not sep or not bus or not number:
            raise LogFileError(f"--channel {spec}: expected BUS=N, e.g. valves=1")
        n = int(number) if _DIGITS.fullmatch(number) and len(number) <= 3 else 0
        if not 1 <= n <= MAX_CHANNEL:
            raise LogFileError(f"--channel {spec}: N must be an integer 1..{MAX_CHANNEL}")
        if bus in out:
            raise LogFileError(f"--channel {spec}: bus {bus} given twice")
        other = next((b for b, c in out.items() if c == n), None)
        if other is not None:
            raise LogFileError(f"--channel {spec}: channel {n} is already bus {other}'s")
        out[bus] = n
    return out


def channel_map(buses: Sequence[str], given: Mapping[str, int] | None = None) -> dict[str, int]:
    """One channel number (1..`MAX_CHANNEL`) per bus.

    Parameters
    ----------
    buses : sequence of str
        Every bus, in the order of the default numbering (`bus_order`).
    given : mapping of str to int, optional
        Fixed numbers (`parse_channel_args`); the other buses get 1, 2, ... in order,
        skipping the numbers given.

    Raises
    ------
    LogFileError
        A given bus is not in ``buses``, or more buses than channels.
    """
    given = dict(given or {})
    unknown = [b for b in given if b not in buses]
    if unknown:
        raise LogFileError(
            f"--channel: no bus {', '.join(unknown)} in the log (buses: {', '.join(buses)})"
        )
    free = (n for n in range(1, MAX_CHANNEL + 1) if n not in given.values())
    out: dict[str, int] = {}
    for bus in buses:
        n = given.get(bus)
        if n is None:
            n = next(free, None)
            if n is None:
                raise LogFileError(f"more than {MAX_CHANNEL} buses: no channel left for {bus}")
        out[bus] = n
    return out


@dataclass
class VectorExport:
    """What `export_vector` wrote: per bus its channel number and frame count."""

    out: str
    format: VectorFormat
    channels: dict[str, int] = field(default_factory=dict)
    frames: dict[str, int] = field(default_factory=dict)
    #: The file's start (its header date, the log's t = 0) [Unix ms]; None without one.
    start_unix_ms: int | None = None

    @property
    def total(self) -> int:
        """Frames written."""
        return sum(self.frames.values())

    def as_dict(self) -> dict[str, Any]:
        """JSON figures."""
        return {
            "out": self.out,
            "format": self.format,
            "channels": self.channels,
            "frames": self.frames,
            "total": self.total,
            "start_utc": None if self.start_unix_ms is None else utc_text(self.start_unix_ms),
        }


def utc_text(unix_ms: int) -> str:
    """``2026-12-15T08:01:02.345Z`` for a Unix time in ms."""
    seconds, ms = divmod(unix_ms, 1000)
    return datetime.fromtimestamp(seconds, UTC).strftime("%Y-%m-%dT%H:%M:%S") + f".{ms:03d}Z"


class _AscWriter(can.ASCWriter):
    """python-can's ASC writer with its header dated at the run's start, not at export time.

    `can.ASCWriter` dates its ``date`` line at ``datetime.now()`` and its ``Begin
    Triggerblock`` line at the first event's time, which is 0 (1970) for times counted from
    the log's t = 0. Both lines go through ``_format_header_datetime`` (python-can 4.4-4.6;
    tests/hil/logs/test_export_vector.py reads the dates back), given the start here instead.
    Like python-can, the date is local time, the way its `can.ASCReader` reads it.
    """

    def __init__(self, file: str | Path, start_unix_ms: int | None) -> None:
        self._start = None if start_unix_ms is None else datetime.fromtimestamp(start_unix_ms / 1e3)
        super().__init__(file)

    def _format_header_datetime(self, dt: datetime) -> str:
        return super()._format_header_datetime(dt if self._start is None else self._start)


def export_vector(
    log: LogFile,
    out: str | Path,
    fmt: VectorFormat,
    *,
    channels: Mapping[str, int],
    buses: Iterable[str] | None = None,
    tick: Callable[[int], None] | None = None,
) -> VectorExport:
    """Write the raw frames as Vector ASC or BLF, each bus on its own channel.

    Written by python-can's `can.ASCWriter` / `can.BLFWriter`: the direction is the
    record's (``msg.is_rx``), CAN FD and remote frames are kept, error frames become the
    format's error frame (ASC ``ErrorFrame`` without identifier, data or direction; BLF
    ``CAN_ERROR_EXT`` with identifier and data, without direction). Times are the log's [s]
    (the file starts with `TIME_ORIGIN_EVENT` at t = 0), to 1 us in ASC and 1 ns in BLF.
    The header dates t = 0 at the log's `LogFile.opened_unix_ns`, to the ms (ASC: the ``date``
    and ``Begin Triggerblock`` lines, in local time as python-can writes them; BLF: the start
    and stop times), so python-can's readers give Unix times for BLF and for ASC read with
    ``relative_timestamp=False``. A log without that anchor keeps python-can's dates.
    python-can's readers give channel ``N - 1`` for the file's channel ``N``.

    Parameters
    ----------
    log : LogFile
        The log.
    out : str or Path
        Destination file.
    fmt : {"asc", "blf"}
        File format.
    channels : mapping of str to int
        Channel number (1..`MAX_CHANNEL`) of every exported bus (`channel_map`).
    buses : iterable of str, optional
        Only these buses (default all).
    tick : callable, optional
        Progress callback (frames so far).

    Raises
    ------
    LogFileError
        No raw frames, or an exported bus without a channel number.
    """
    if fmt not in ("asc", "blf"):
        raise LogFileError(f"export: unknown format {fmt!r} (asc or blf)")
    if not log.frame_topics():
        raise LogFileError(f"{log.path}: no raw frames (/can/<bus>/frames) to export")
    wanted = None if buses is None else list(buses)
    names = [b for t in log.frame_topics() if (b := frame_topic_bus(t)) is not None]
    exported = [b for b in names if wanted is None or b in wanted]
    missing = [b for b in exported if b not in channels]
    if missing:
        raise LogFileError(f"{fmt}: no channel number for bus {', '.join(missing)}")
    opened_ns = log.opened_unix_ns()
    result = VectorExport(
        str(out),
        fmt,
        channels={b: channels[b] for b in sorted(exported, key=lambda b: channels[b])},
        frames={b: 0 for b in sorted(exported, key=lambda b: channels[b])},
        start_unix_ms=None if opened_ns is None else opened_ns // 1_000_000,
    )
    writer: can.ASCWriter | can.BLFWriter = (
        _AscWriter(out, result.start_unix_ms) if fmt == "asc" else can.BLFWriter(out)
    )
    try:
        writer.log_event(TIME_ORIGIN_EVENT, 0.0)
        for bus, msg in with_progress(log.frames(wanted), tick):
            msg.channel = channels[bus] - 1  # the writers add 1 (0-based interface channels)
            writer.on_message_received(msg)
            result.frames[bus] += 1
    finally:
        if isinstance(writer, can.BLFWriter) and result.start_unix_ms is not None:
            # The objects count ns from t = 0 (exact); the header (to the ms) dates that 0.
            start_s = result.start_unix_ms / 1e3
            writer.stop_timestamp = start_s + (writer.stop_timestamp or 0.0)
            writer.start_timestamp = start_s
        writer.stop()
    return result
