"""The writer thread's half of `hil.logs.writer.LogWriter`: queue items to MCAP records.

Queue items are tuples whose first element is one of the tags below. Frames are serialised
with `hil.logs.frames.frame_json` and, on a bus with a DBC, decoded by `hil.logs.fastdecode`;
JSON records get ``t_ns`` first; events become `foxglove.Log`; all go to a
`hil.logs.chunks.ChunkedWriter`. Nothing here is thread-safe: only the writer thread calls it
(`Sink.written` excepted).
"""

from __future__ import annotations

import json
import math
import operator
import time
from collections.abc import Mapping
from typing import Any, Final

from hil.logs import frames
from hil.logs.chunks import ChunkedWriter
from hil.logs.dbcs import FrameDecoder
from hil.logs.fastdecode import RecordFn, compile_message
from hil.logs.schemas import (
    EVENTS_TOPIC,
    FRAME_SCHEMA,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    EventKind,
    LogLevel,
    bus_name,
    frame_topic,
)

# Queue item tags (first element of each tuple).
FRAME: Final = 0  # (FRAME, bus, channel, t_ns, id, data, flags, dlc)
JSON: Final = 1  # (JSON, our topic id, t_ns, mapping)
EVENT: Final = 2  # (EVENT, t_ns, level, name, message, kind)
REGISTER: Final = 3  # (REGISTER, our topic id, topic, schema dict)
METADATA: Final = 4  # (METADATA, name, dict)
ATTACHMENT: Final = 5  # (ATTACHMENT, name, media type, bytes)
DECODER: Final = 6  # (DECODER, bus, FrameDecoder)

_T_END: Final = 1 << 64
_T_HEAD: Final = '{"t_ns":%d'
_ENCODE: Final = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode
_UNSEEN: Final[Any] = object()
_NOT_DECODED: Final = frames.ERROR | frames.REMOTE

_Fast = tuple[int, bytes, int, RecordFn | None]
"""`Sink.handle_many`'s cache per (bus, channel, identifier, flags, payload length): MCAP
channel, `hil.logs.frames.frame_template`, the ``/decoded`` channel (0: none) and the compiled
record function (None: the cantools path if that channel is not 0)."""

_Bus = tuple[str, int, str, FrameDecoder | None]
"""Per (bus, channel): record prefix, MCAP channel, bus name, decoder or None."""


class Sink:
    """Serialises queue items into an MCAP writer; used by the writer thread only.

    Parameters
    ----------
    mcap : ChunkedWriter
        Started writer.
    events_id : int
        Our id of the ``/events`` topic (registered by the first queue item).
    decoded_ids : mapping
        Message name -> our id of its ``/decoded/<MESSAGE>`` topic (shared, grows).

    Notes
    -----
    Frames of a bus with a decoder get their ``/decoded/<MESSAGE>`` record from
    `hil.logs.fastdecode` (compiled per message on its first frame); a payload of another
    length than the DBC's, or a message it cannot compile, takes the cantools path
    (`FrameDecoder.decode`), whose errors are counted like any bad item.
    """

    def __init__(self, mcap: ChunkedWriter, events_id: int, decoded_ids: Mapping[str, int]) -> None:
        self.mcap = mcap
        self.events_id = events_id
        self.decoded_ids = decoded_ids
        #: Items that could not be written (bad time, not JSON, ...).
        self.errors = 0
        self.channels: dict[int, tuple[int, str]] = {}  # our id -> (mcap channel id, topic)
        self.topics: dict[int, str] = {}  # mcap channel id -> topic
        self.frame_channels: dict[str, int] = {}
        self.buses: dict[tuple[str, str], _Bus] = {}
        self.decoders: dict[str, FrameDecoder] = {}
        self.compiled: dict[tuple[str, int, int], tuple[int, RecordFn | None, Any] | None] = {}
        self.fast: dict[tuple[str, str, int, int, int], _Fast] = {}  # see `handle_many`
        self.frame_schema = 0
        self.last_t_ns = 0
        self.dropped_reported = 0
        self.failed_topics: set[str] = set()

    @property
    def written(self) -> dict[str, int]:
        """Items written, per topic (topics with none are left out); safe from any thread."""
        counts = {t: self.mcap.message_count(c) for c, t in list(self.topics.items())}
        return {t: n for t, n in counts.items() if n}

    def handle(self, item: tuple[Any, ...]) -> None:
        """Write one queue item; a bad item is counted and reported once per topic."""
        tag = item[0]
        try:
            if tag == FRAME:
                self.frame(*item[1:])
            elif tag == JSON:
                self.json_message(item[1], item[2], item[3])
            elif tag == EVENT:
                self.event(*item[1:])
            elif tag == REGISTER:
                schema = item[3]
                sid = self.mcap.register_schema(
                    str(schema.get("title", item[2])), SCHEMA_ENCODING, json.dumps(schema).encode()
                )
                cid = self.mcap.register_channel(item[2], MESSAGE_ENCODING, sid)
                self.channels[item[1]] = (cid, item[2])
                self.topics[cid] = item[2]
            elif tag == METADATA:
                self.mcap.add_metadata(item[1], item[2])
            elif tag == ATTACHMENT:
                self.mcap.add_attachment(time.time_ns(), self.last_t_ns, item[1], item[2], item[3])
            elif tag == DECODER:
                self.decoders[item[1]] = item[2]
                self.buses.clear()  # cached per bus: whether it decodes, and how
                self.compiled.clear()
                self.fast.clear()
        except OSError:
            raise
        except Exception as err:  # one bad item must not stop the log
            self.failed(item, f"{type(err).__name__}: {err}")

    def handle_many(self, items: list[tuple[Any, ...]], start: int = 0) -> int:
        """`handle` the ``FRAME`` and ``JSON`` items from ``items[start]`` on, up to the first
        item of another tag; returns its index (``len(items)`` if none).

        The same records, in the same order, and the same error handling as `handle` item by
        item (a bad item is counted and reported once per topic, the log goes on). A frame
        whose fields have the types the loop queues (int time, identifier, flags and DLC,
        bytes payload) and whose bus and message `frame` has seen is written here inline,
        from one cache entry per (bus, channel, identifier, flags, length) (`_fast_entry`):
        its record from a `hil.logs.frames.frame_template`, its ``/decoded`` record from the
        compiled function, both in one `ChunkedWriter.add_pair`; anything else (the first
        frame of a bus or message, a bad item) goes through `handle`, the cantools path
        through the decoding tail of `frame`, unchanged.
        """
        fast_get = self.fast.get
        add = self.mcap.add_message
        pair = self.mcap.add_pair
        handle = self.handle
        for i in range(start, len(items)):
            item = items[i]
            tag = item[0]
            if tag != FRAME:
                if tag == JSON:
                    handle(item)
                    continue
                return i
            if len(item) != 8:
                handle(item)
                continue
            _tag, bus, channel, t_ns, ident, data, flags, dlc = item
            entry = None
            if (
                type(t_ns) is int
                and 0 <= t_ns < _T_END
                and type(ident) is int
                and type(flags) is int
                and type(dlc) is int
                and type(data) is bytes
            ):
                key = (bus, channel, ident, flags, len(data))
                try:
                    entry = fast_get(key)
                    if entry is None:
                        entry = self._fast_entry(key)
                except TypeError:  # unhashable: `handle` reports it as before
                    entry = None
            if entry is None:
                handle(item)
                continue
            cid, template, decoded, record_fn = entry
            try:
                text = template % (t_ns, ident, dlc, *data)
                if record_fn is not None:
                    try:  # both records in one call, the frame's first if this fails
                        record = record_fn(t_ns, data)
                    except Exception:
                        add(cid, t_ns, text)
                        self.last_t_ns = t_ns
                        raise
                    if record is not None:
                        pair(t_ns, cid, text, decoded, record)
                        self.last_t_ns = t_ns
                        continue
                add(cid, t_ns, text)
                self.last_t_ns = t_ns
                if decoded:  # the cantools path
                    safe, decoder = self.buses[(bus, channel)][2:4]
                    assert decoder is not None
                    self._decode(safe, t_ns, ident, data, flags, decoder)
            except OSError:
                raise
            except Exception as err:  # as in `handle`
                self.failed(item, f"{type(err).__name__}: {err}")
        return len(items)

    def _fast_entry(self, key: tuple[str, str, int, int, int]) -> _Fast | None:
        """`handle_many`'s entry for frames of one (bus, channel, identifier, flags, length),
        or None while `frame` has not seen its bus or message yet (that frame takes `handle`).
        """
        bus, channel, ident, flags, length = key
        cached = self.buses.get((bus, channel))
        if cached is None:
            return None
        prefix, cid, safe, decoder = cached
        template = frames.frame_template(prefix, flags, length)
        entry: _Fast = (cid, template, 0, None)  # no decoder, or a frame it does not decode
        if decoder is not None and not flags & _NOT_DECODED:
            compiled = self.compiled.get((safe, ident, flags & frames.EXTENDED), _UNSEEN)
            if compiled is _UNSEEN:
                return None
            if compiled is not None:
                decoded_cid, record_fn, _msg = compiled
                entry = (cid, template, decoded_cid, record_fn)
        self.fast[key] = entry
        return entry

    def failed(self, item: tuple[Any, ...], why: str) -> None:
        """Count an item that cannot be written; the first of its topic gets a ``fault``."""
        self.errors += 1
        topic = self._topic_of(item)
        if topic not in self.failed_topics:
            self.failed_topics.add(topic)
            self.event(
                self.last_t_ns,
                LogLevel.ERROR,
                "hil.log",
                f"could not write an item ({topic}): {why}",
                EventKind.FAULT,
            )

    def _topic_of(self, item: tuple[Any, ...]) -> str:
        if item[0] == JSON and item[1] in self.channels:
            return str(self.channels[item[1]][1])
        if item[0] == FRAME:
            return frame_topic(str(item[1]))
        return EVENTS_TOPIC if item[0] == EVENT else f"setup item {item[1]!r}"

    def frame(
        self, bus: str, channel: str, t_ns: int, ident: int, data: bytes, flags: int, dlc: int
    ) -> None:
        if type(t_ns) is not int or not 0 <= t_ns < _T_END:
            t_ns = check_time(t_ns)
        cached = self.buses.get((bus, channel))
        if cached is None:
            cached = self._new_bus(bus, channel)
        prefix, cid, safe, decoder = cached
        self.mcap.add_message(cid, t_ns, frames.frame_json(prefix, t_ns, ident, data, flags, dlc))
        self.last_t_ns = t_ns
        if decoder is None or flags & _NOT_DECODED:
            return
        self._decode(safe, t_ns, ident, data, flags, decoder)

    def _decode(
        self, safe: str, t_ns: int, ident: int, data: bytes, flags: int, decoder: FrameDecoder
    ) -> None:
        """The ``/decoded`` record of a frame written on bus ``safe`` (if its DBC has it)."""
        key = (safe, ident, flags & frames.EXTENDED)
        compiled = self.compiled.get(key, _UNSEEN)
        if compiled is _UNSEEN:
            compiled = self._compile(key, decoder)
        if compiled is None:
            return  # not a message of the bus's DBCs
        decoded_cid, record_fn, _msg = compiled
        record = record_fn(t_ns, data) if record_fn is not None else None
        if record is not None:
            self.mcap.add_message(decoded_cid, t_ns, record)
            return
        decoded = decoder.decode(safe, ident, bool(flags & frames.EXTENDED), data)
        if decoded is not None:
            values = {"bus": safe, **decoded.signals}
            self.json_message(self.decoded_ids[decoded.message], t_ns, values)

    def _compile(
        self, key: tuple[str, int, int], decoder: FrameDecoder
    ) -> tuple[int, RecordFn | None, Any] | None:
        safe, ident, extended = key
        msg = decoder.message_for(safe, ident, bool(extended))
        compiled = None
        if msg is not None:
            cid = self.channels[self.decoded_ids[msg.name]][0]
            compiled = (cid, compile_message(msg, safe), msg)
        self.compiled[key] = compiled
        return compiled

    def _new_bus(self, bus: str, channel: str) -> _Bus:
        safe = bus_name(bus)
        topic = frame_topic(safe)
        cid = self.frame_channels.get(safe)
        if cid is None:
            if not self.frame_schema:
                self.frame_schema = self.mcap.register_schema(
                    "hil.CanFrame", SCHEMA_ENCODING, json.dumps(FRAME_SCHEMA).encode()
                )
            cid = self.mcap.register_channel(topic, MESSAGE_ENCODING, self.frame_schema)
            self.frame_channels[safe] = cid
            self.topics[cid] = topic
        cached: _Bus = (frames.record_prefix(safe, channel), cid, safe, self.decoders.get(safe))
        self.buses[(bus, channel)] = cached
        return cached

    def json_message(self, our_id: int, t_ns: int, data: Mapping[str, Any]) -> None:
        if type(t_ns) is not int or not 0 <= t_ns < _T_END:
            t_ns = check_time(t_ns)
        cid, _topic = self.channels[our_id]
        if type(data) is dict and "t_ns" not in data:
            # {"t_ns": t, **data} without copying the dict: its text after the brace
            try:
                text = _ENCODE(data)
            except ValueError:  # NaN/inf are not JSON: write them as null
                text = _ENCODE(finite(data))
            head = _T_HEAD % t_ns
            text = head + "," + text[1:] if len(text) > 2 else head + "}"
        else:
            body = {"t_ns": t_ns, **data}
            try:
                text = _ENCODE(body)
            except ValueError:
                text = _ENCODE(finite(body))
        self.mcap.add_message(cid, t_ns, text.encode())
        self.last_t_ns = t_ns

    def event(self, t_ns: int, level: int, name: str, message: str, kind: str) -> None:
        t_ns = check_time(t_ns)
        cid, _topic = self.channels[self.events_id]
        sec, nsec = divmod(t_ns, 1_000_000_000)
        body = {
            "timestamp": {"sec": sec, "nsec": nsec},
            "level": level,
            "message": message,
            "name": name,
            "file": "",
            "line": 0,
            "kind": kind,
        }
        self.mcap.add_message(cid, t_ns, json.dumps(body).encode())
        self.last_t_ns = t_ns

    def report_drops(self, total: int, bound: int) -> None:
        """Write a ``drop`` event for the items dropped since the last report."""
        self.event(
            self.last_t_ns,
            LogLevel.WARNING,
            "hil.log",
            f"dropped {total - self.dropped_reported} items (queue full, bound "
            f"{bound}); {total} in total",
            EventKind.DROP,
        )
        self.dropped_reported = total


def check_time(t_ns: int) -> int:
    """``t_ns`` as an int in MCAP's range (checked before any byte reaches the chunk)."""
    t = operator.index(t_ns)
    if not 0 <= t < 1 << 64:
        raise ValueError(f"t_ns must be in [0, 2**64), got {t}")
    return t


def finite(value: Any) -> Any:
    """``value`` with NaN and infinities replaced by None (JSON has neither)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value
