"""`LogFile`: read one of our MCAP logs; every failure of the file becomes `LogFileError`.

A file without a footer and summary (the writer was killed) is refused with a hint to run
``hil log recover``; a file that is not MCAP, or whose records do not parse, is refused with
what was found. Messages come back as ``(topic, log_time_ns, record)`` with the JSON record
decoded; raw frames can be had as `can.Message` (`LogFile.frames`).
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, TypeVar

import can
import zstandard
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Header, Message
from mcap.summary import Summary

from hil.errors import HilError, LogFileError
from hil.logs.frames import frame_from_record
from hil.logs.schemas import MESSAGE_ENCODING, frame_topic_bus

_T = TypeVar("_T")

#: Unix times [ns] taken as a real wall-clock anchor: 1990-01-01 .. 2200-01-01 UTC.
_PLAUSIBLE_UNIX_NS = (631_152_000 * 10**9, 7_258_118_400 * 10**9)

#: Errors the mcap/zstd/json stack raises on bad bytes.
_FILE_ERRORS = (
    McapError,
    struct.error,
    zstandard.ZstdError,
    EOFError,
    ValueError,
    KeyError,
    IndexError,
    TypeError,
    UnicodeDecodeError,
    MemoryError,
)


@contextmanager
def _wrapped(path: str, what: str) -> Iterator[None]:
    try:
        yield
    except HilError:
        raise
    except _FILE_ERRORS as err:
        detail = " ".join(str(err).split()) or type(err).__name__
        raise LogFileError(f"{path}: corrupt MCAP log ({what}: {detail})") from err


@dataclass(frozen=True)
class TopicInfo:
    """One channel of the file."""

    topic: str
    schema: str
    encoding: str
    count: int


class LogFile:
    """An MCAP log opened for review (a context manager).

    Parameters
    ----------
    path : str or Path
        The file.

    Raises
    ------
    LogFileError
        Not an MCAP file, truncated (no summary: run ``hil log recover``) or corrupt.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)
        self._file: IO[bytes] = open(path, "rb")  # noqa: SIM115 - closed by close()
        try:
            self._open()
        except BaseException:
            self._file.close()
            raise

    def _open(self) -> None:
        head = self._file.read(8)
        self._file.seek(0)
        if head != b"\x89MCAP0\r\n":
            raise LogFileError(f"{self.path}: not an MCAP file (magic {head[:8]!r})")
        size = self._file.seek(0, 2)
        self._file.seek(0)
        tail = b""
        if size >= 16:
            self._file.seek(size - 8)
            tail = self._file.read(8)
            self._file.seek(0)
        if tail != b"\x89MCAP0\r\n":
            raise LogFileError(
                f"{self.path}: truncated MCAP log (no end magic: the writer did not finish); "
                f"rebuild it with: hil log recover {self.path} OUT.mcap"
            )
        with _wrapped(self.path, "header/summary"):
            self._reader = SeekingReader(self._file)
            self.header: Header = self._reader.get_header()
            summary = self._reader.get_summary()
        if summary is None or summary.statistics is None:
            raise LogFileError(
                f"{self.path}: MCAP log without summary/statistics; "
                f"rebuild it with: hil log recover {self.path} OUT.mcap"
            )
        self.summary: Summary = summary

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    def __enter__(self) -> LogFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- summary
    @property
    def start_ns(self) -> int:
        """Log time of the first message [ns] (0 if empty)."""
        assert self.summary.statistics is not None
        return int(self.summary.statistics.message_start_time)

    @property
    def end_ns(self) -> int:
        """Log time of the last message [ns] (0 if empty)."""
        assert self.summary.statistics is not None
        return int(self.summary.statistics.message_end_time)

    @property
    def message_count(self) -> int:
        """Number of messages in the file."""
        assert self.summary.statistics is not None
        return int(self.summary.statistics.message_count)

    def topics(self) -> list[TopicInfo]:
        """Every channel with its schema name and message count, sorted by topic."""
        assert self.summary.statistics is not None
        counts = self.summary.statistics.channel_message_counts
        out = []
        for ch in self.summary.channels.values():
            schema = self.summary.schemas.get(ch.schema_id)
            name = schema.name if schema is not None else ""
            out.append(TopicInfo(ch.topic, name, ch.message_encoding, int(counts.get(ch.id, 0))))
        return sorted(out, key=lambda t: t.topic)

    def frame_topics(self) -> list[str]:
        """Topics of raw frames (``/can/<bus>/frames``)."""
        return [t.topic for t in self.topics() if frame_topic_bus(t.topic) is not None]

    def count(self, topics: Iterable[str] | None = None) -> int:
        """Number of messages on ``topics`` (all if None)."""
        wanted = None if topics is None else set(topics)
        return sum(t.count for t in self.topics() if wanted is None or t.topic in wanted)

    def metadata(self) -> dict[str, dict[str, str]]:
        """Metadata records by name (a later record of the same name wins)."""
        with _wrapped(self.path, "metadata"):
            return {m.name: dict(m.metadata) for m in self._reader.iter_metadata()}

    def opened_unix_ns(self) -> int | None:
        """The run's wall-clock anchor: ``opened_unix_ns`` of the ``run`` metadata [ns].

        The Unix time at which the node opened its log, next to the records' ``t_ns`` that
        start at the loop's 0 (`hil.session.open_recorder`). None for a log without it, or
        with a value that is not a plausible time (before 1990 or after 2200).
        """
        text = self.metadata().get("run", {}).get("opened_unix_ns", "")
        if not (text.isascii() and text.isdigit() and len(text) <= 20):
            return None
        value = int(text)
        return value if _PLAUSIBLE_UNIX_NS[0] <= value <= _PLAUSIBLE_UNIX_NS[1] else None

    def attachments(self) -> list[tuple[str, str, bytes]]:
        """Attachments as ``(name, media_type, data)``."""
        with _wrapped(self.path, "attachments"):
            return [(a.name, a.media_type, a.data) for a in self._reader.iter_attachments()]

    # ---------------------------------------------------------------- messages
    def raw_messages(
        self, topics: Iterable[str] | None = None, *, log_time_order: bool = True
    ) -> Iterator[tuple[Channel, Message]]:
        """MCAP channel and message records, in log-time order by default."""
        wanted = None if topics is None else list(topics)
        if wanted is not None and not wanted:
            return
        it = self._reader.iter_messages(topics=wanted, log_time_order=log_time_order)
        yield from _guard(self.path, "messages", ((ch, m) for _s, ch, m in it))

    def messages(
        self, topics: Iterable[str] | None = None, *, log_time_order: bool = True
    ) -> Iterator[tuple[str, int, dict[str, Any]]]:
        """JSON messages as ``(topic, log_time_ns, record)``; non-JSON channels are skipped."""
        for ch, m in self.raw_messages(topics, log_time_order=log_time_order):
            if ch.message_encoding != MESSAGE_ENCODING:
                continue
            with _wrapped(self.path, f"message on {ch.topic}"):
                record = json.loads(m.data)
                if not isinstance(record, dict):
                    raise ValueError(f"expected a JSON object, got {type(record).__name__}")
            yield ch.topic, int(m.log_time), record

    def frames(self, buses: Iterable[str] | None = None) -> Iterator[tuple[str, can.Message]]:
        """Raw frames as ``(bus, can.Message)`` in log-time order (timestamps in seconds)."""
        topics = self.frame_topics()
        if buses is not None:
            wanted = set(buses)
            topics = [t for t in topics if frame_topic_bus(t) in wanted]
        for topic, _t, record in self.messages(topics):
            with _wrapped(self.path, f"frame on {topic}"):
                msg = frame_from_record(record)
            bus = frame_topic_bus(topic) or ""
            msg.channel = bus
            yield bus, msg


def _guard(path: str, what: str, it: Iterator[_T]) -> Iterator[_T]:
    """Re-raise the file errors of an iterator as `LogFileError`."""
    while True:
        with _wrapped(path, what):
            try:
                item = next(it)
            except StopIteration:
                return
        yield item


def open_log(path: str | Path) -> LogFile:
    """Open a log for review (see `LogFile`); OSError for a missing/unreadable file."""
    try:
        return LogFile(path)
    except IsADirectoryError as err:
        raise LogFileError(f"{path}: is a directory, not an MCAP log") from err


def with_progress(
    items: Iterable[_T], tick: Callable[[int], None] | None, every: int = 4096
) -> Iterator[_T]:
    """Yield ``items`` calling ``tick(n_so_far)`` every ``every`` items (if given)."""
    if tick is None:
        yield from items
        return
    n = 0
    for item in items:
        n += 1
        if n % every == 0:
            tick(n)
        yield item
    tick(n)
