"""DBC files for offline decoding: from paths, from a log's attachments, one decoder per bus.

`attached_dbcs` and `extract_dbcs` give back the DBC files a log carries (``hil log dbc``).

Decoding here is for review (and for the writer's optional background decoding); it uses
cantools directly with ``strict=True`` and ``decode_choices=False``.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cantools

from hil.errors import DbcError, LogFileError
from hil.logs.schemas import DBC_MEDIA_TYPE, bus_name


def load_dbc(path: str | Path) -> Any:
    """Load one DBC file strictly (`cantools.database.load_file`); errors -> `DbcError`."""
    try:
        return cantools.database.load_file(str(path), database_format="dbc", strict=True)
    except OSError:
        raise
    except Exception as err:
        raise DbcError(f"{path}: cannot load DBC: {_one_line(err)}") from err


def load_dbc_text(name: str, text: str) -> Any:
    """Load a DBC from its text (e.g. an attachment); errors -> `DbcError` naming ``name``."""
    try:
        return cantools.database.load_string(text, database_format="dbc", strict=True)
    except Exception as err:
        raise DbcError(f"{name}: cannot load DBC: {_one_line(err)}") from err


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def attachment_name(bus: str | None, path: str | Path) -> str:
    """Attachment name of a DBC: ``dbc/<bus>/<file name>`` (``dbc/<file name>`` for all buses)."""
    return f"dbc/{bus}/{Path(path).name}" if bus else f"dbc/{Path(path).name}"


def bus_of_attachment(name: str) -> str | None:
    """The bus encoded in a DBC attachment name, or None if it applies to every bus."""
    parts = name.split("/")
    return parts[1] if len(parts) == 3 and parts[0] == "dbc" else None


def is_dbc_attachment(name: str, media_type: str) -> bool:
    """Whether an attachment is a DBC file."""
    return media_type == DBC_MEDIA_TYPE or name.lower().endswith(".dbc")


@dataclass(frozen=True)
class DecodedFrame:
    """Physical signal values of one frame."""

    message: str
    bus: str
    signals: dict[str, float | int]


class FrameDecoder:
    """Decodes frames by (bus, identifier) with one or more DBC databases per bus.

    Parameters
    ----------
    dbcs : iterable of (bus or None, cantools database)
        ``None`` as the bus applies that database to every bus; a bus-specific database wins
        over a bus-less one for the same identifier.

    Raises
    ------
    DbcError
        If two databases for the same bus define the same identifier, or two messages of the
        same name have different identifiers (decoded topics are named by message).
    """

    def __init__(self, dbcs: Iterable[tuple[str | None, Any]]) -> None:
        self._by_key: dict[tuple[str | None, int, bool], Any] = {}
        self.messages: dict[str, tuple[str | None, Any]] = {}
        for bus, db in dbcs:
            for msg in db.messages:
                key = (bus, msg.frame_id, bool(msg.is_extended_frame))
                if key in self._by_key:
                    raise DbcError(
                        f"frame 0x{msg.frame_id:X} defined twice for bus {bus or '*'}: "
                        f"{self._by_key[key].name} and {msg.name}"
                    )
                other = self.messages.get(msg.name)
                if other is not None and other[1].frame_id != msg.frame_id:
                    raise DbcError(
                        f"message {msg.name} defined twice with different ids: "
                        f"0x{other[1].frame_id:X} and 0x{msg.frame_id:X}"
                    )
                self._by_key[key] = msg
                self.messages[msg.name] = (bus, msg)

    def __bool__(self) -> bool:
        return bool(self._by_key)

    def message_for(self, bus: str, arbitration_id: int, extended: bool) -> Any | None:
        """The cantools message of a frame, or None if no database defines it."""
        msg = self._by_key.get((bus, arbitration_id, extended))
        if msg is None:
            msg = self._by_key.get((None, arbitration_id, extended))
        return msg

    def decode(
        self, bus: str, arbitration_id: int, extended: bool, data: bytes
    ) -> DecodedFrame | None:
        """Decode one frame; None if unknown. A payload that does not fit raises `DbcError`."""
        msg = self.message_for(bus, arbitration_id, extended)
        if msg is None:
            return None
        try:
            values = msg.decode(bytes(data), decode_choices=False, scaling=True)
        except Exception as err:
            raise DbcError(
                f"frame 0x{arbitration_id:X} on bus {bus} does not decode as {msg.name}: "
                f"{_one_line(err)}"
            ) from err
        return DecodedFrame(msg.name, bus, {k: _plain(v) for k, v in values.items()})


def _plain(value: Any) -> float | int:
    return value if isinstance(value, int) else float(value)


def decoder_from_attachments(attachments: Iterable[tuple[str, str, bytes]]) -> FrameDecoder:
    """A `FrameDecoder` from a log's DBC attachments ``(name, media_type, data)``."""
    dbcs = [
        (bus_of_attachment(name), load_dbc_text(name, data.decode("utf-8", "replace")))
        for name, media_type, data in attachments
        if is_dbc_attachment(name, media_type)
    ]
    return FrameDecoder(dbcs)


def parse_dbc_args(specs: Iterable[str]) -> FrameDecoder:
    """A `FrameDecoder` from CLI arguments ``PATH`` (every bus) or ``BUS=PATH``."""
    dbcs: list[tuple[str | None, Any]] = []
    for spec in specs:
        bus, sep, path = spec.partition("=")
        if not sep:
            bus, path = "", spec
        dbcs.append((bus or None, load_dbc(path)))
    return FrameDecoder(dbcs)


def overlay_dbc_args(
    specs: Iterable[str], attachments: Iterable[tuple[str, str, bytes]], buses: Iterable[str]
) -> FrameDecoder:
    """The log's attached DBCs with ``--dbc`` arguments over them.

    ``BUS=PATH`` replaces the attached DBC(s) of that bus only (the other buses keep theirs);
    a ``PATH`` without a bus replaces every attached DBC. ``BUS`` must be one of ``buses``
    (the log's).

    Raises
    ------
    DbcError
        An unknown bus name, or a DBC that does not load.
    """
    specs = list(specs)
    known = sorted(set(buses))
    given: list[tuple[str | None, Any]] = []
    for spec in specs:
        bus, sep, path = spec.partition("=")
        if not sep:
            bus, path = "", spec
        if bus and bus not in known:
            raise DbcError(f"--dbc {spec}: the log has no bus {bus!r} (buses: {', '.join(known)})")
        given.append((bus or None, load_dbc(path)))
    if any(bus is None for bus, _ in given):
        return FrameDecoder(given)
    replaced = {bus for bus, _ in given}
    kept = [
        (bus_of_attachment(name), load_dbc_text(name, data.decode("utf-8", "replace")))
        for name, media_type, data in attachments
        if is_dbc_attachment(name, media_type) and bus_of_attachment(name) not in replaced
    ]
    return FrameDecoder([*kept, *given])


def message_periods_s(decoder: FrameDecoder) -> Mapping[str, float | None]:
    """DBC cycle time of every message, in seconds (None if the DBC gives none)."""
    return {
        name: (msg.cycle_time / 1000.0 if msg.cycle_time else None)
        for name, (_bus, msg) in decoder.messages.items()
    }


# ---------------------------------------------------------------- the files a log carries
@dataclass(frozen=True)
class AttachedDbc:
    """One DBC attachment of a log and the file name it is extracted to.

    ``file`` is ``<bus>.dbc`` for the one DBC of a bus, ``<bus>-<stem>.dbc`` when a bus has
    several, and the attachment's own file name for a DBC of every bus (``dbc/<file>``).
    """

    bus: str | None
    name: str
    data: bytes
    file: str

    @property
    def size(self) -> int:
        """Size [bytes]."""
        return len(self.data)

    @property
    def sha256(self) -> str:
        """SHA-256 of the bytes, hex."""
        return hashlib.sha256(self.data).hexdigest()

    def as_dict(self) -> dict[str, Any]:
        """JSON figures."""
        return {
            "bus": self.bus,
            "name": self.name,
            "file": self.file,
            "size": self.size,
            "sha256": self.sha256,
        }


def attached_dbcs(attachments: Iterable[tuple[str, str, bytes]]) -> list[AttachedDbc]:
    """The DBC attachments ``(name, media_type, data)`` of a log, in the log's order.

    Raises
    ------
    LogFileError
        Two attachments would be extracted to the same file name.
    """
    found = [
        (bus_of_attachment(name), name, data)
        for name, media_type, data in attachments
        if is_dbc_attachment(name, media_type)
    ]
    per_bus: dict[str | None, int] = {}
    for bus, _name, _data in found:
        per_bus[bus] = per_bus.get(bus, 0) + 1
    out: list[AttachedDbc] = []
    taken: dict[str, str] = {}
    for bus, name, data in found:
        stem = bus_name(Path(name).stem)
        if bus is None:
            file = f"{stem}.dbc"
        elif per_bus[bus] == 1:
            file = f"{bus_name(bus)}.dbc"
        else:
            file = f"{bus_name(bus)}-{stem}.dbc"
        if file in taken:
            raise LogFileError(
                f"DBC attachments {taken[file]} and {name} would both be extracted as {file}"
            )
        taken[file] = name
        out.append(AttachedDbc(bus, name, data, file))
    return out


def extract_dbcs(
    dbcs: Iterable[AttachedDbc], out_dir: str | Path, *, force: bool = False
) -> list[Path]:
    """Write each DBC as ``out_dir/<file>`` (`AttachedDbc.file`), byte for byte.

    Every target is checked before any is written: with ``force`` False an existing file is
    an error and nothing is written. ``out_dir`` is created if missing.

    Returns
    -------
    list of Path
        The files written, in the order of ``dbcs``.

    Raises
    ------
    LogFileError
        No DBC, or a target exists (without ``force``) or is a directory.
    """
    dbcs = list(dbcs)
    if not dbcs:
        raise LogFileError("no DBC attached to the log")
    out = Path(out_dir)
    targets = [out / d.file for d in dbcs]
    for path in targets:
        if path.is_dir():
            raise LogFileError(f"--out: {path} is a directory")
        if path.exists() and not force:
            raise LogFileError(f"--out: {path} exists; give --force to overwrite it")
    out.mkdir(parents=True, exist_ok=True)
    for path, d in zip(targets, dbcs, strict=True):
        path.write_bytes(d.data)
    return targets
