"""sink: time range check before any byte is written, NaN -> null; `Sink.handle_many` writes
the same bytes as `Sink.handle` item by item, bad items included."""

from __future__ import annotations

import io
import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.logs.chunks import ChunkedWriter
from hil.logs.dbcs import FrameDecoder, load_dbc, load_dbc_text
from hil.logs.schemas import LOG_SCHEMA, decoded_topic
from hil.logs.sink import DECODER, EVENT, FRAME, JSON, REGISTER, Sink, check_time, finite

from .conftest import VALVES_DBC
from .test_fastdecode import UNSUPPORTED_DBC


def test_check_time() -> None:
    assert check_time(0) == 0 and check_time(2**64 - 1) == 2**64 - 1
    for bad in (-1, 2**64):
        with pytest.raises(ValueError, match="t_ns"):
            check_time(bad)
    with pytest.raises(TypeError):
        check_time(1.5)  # type: ignore[arg-type]


def test_finite() -> None:
    assert finite({"a": [1.0, math.nan, (math.inf, 2)], "b": "s"}) == {
        "a": [1.0, None, [None, 2]],
        "b": "s",
    }


_DB = load_dbc(VALVES_DBC)
_ODD = load_dbc_text("odd", UNSUPPORTED_DBC)  # a float signal, a multiplexed message: cantools
_DECODED_IDS = {msg.name: 10 + k for k, msg in enumerate([*_DB.messages, *_ODD.messages])}
_SETUP: list[tuple[Any, ...]] = [
    (REGISTER, 1, "/events", LOG_SCHEMA),
    (REGISTER, 2, "/x", {"title": "x", "type": "object"}),
    *((REGISTER, i, decoded_topic(name), {"title": name}) for name, i in _DECODED_IDS.items()),
    (DECODER, "valves", FrameDecoder([("valves", _DB)])),
    (DECODER, "sensors", FrameDecoder([("sensors", _ODD)])),
]

_frames = st.tuples(
    st.just(FRAME),
    st.sampled_from(["valves", "valves", "sensors", 'a"b%c']),
    st.sampled_from(["", "vcan0"]),
    st.integers(0, 2**64 - 1) | st.sampled_from([-1, 2**64, 1.5, True]),
    st.sampled_from([256, 384, 32, 33, 257, 0x1FFFFFFF]) | st.sampled_from([256.0, True, [256]]),
    st.sampled_from([4, 2]).flatmap(lambda n: st.binary(min_size=n, max_size=n))
    | st.binary(max_size=8)
    | st.binary(max_size=4).map(bytearray),
    st.sampled_from([0, 64, 1, 65, 16, 32]) | st.integers(0, 255) | st.sampled_from([True, 1.5]),
    st.integers(0, 15) | st.sampled_from([None, 2.0]),
)
_items = st.lists(
    st.one_of(
        _frames,
        _frames,
        st.tuples(
            st.just(JSON),
            st.sampled_from([2, 99]),
            st.integers(0, 2**64 - 1) | st.just(-5),
            st.dictionaries(st.sampled_from(["a", "t_ns"]), st.floats() | st.text(max_size=2)),
        ),
        st.tuples(
            st.just(EVENT),
            st.integers(0, 2**40),
            st.just(2),
            st.just("n"),
            st.text(),
            st.just("info"),
        ),
        st.sampled_from([(FRAME, "valves"), (JSON, 2)]),  # malformed: too short
    ),
    max_size=30,
)


def _write(items: list[tuple[Any, ...]], many: bool) -> tuple[bytes, int, int]:
    out = io.BytesIO()
    mcap = ChunkedWriter(out, chunk_size=512)  # small chunks: the size check runs too
    mcap.start("p", "l")
    sink = Sink(mcap, 1, _DECODED_IDS)
    if many:
        i = 0
        while i < len(items):
            i = sink.handle_many(items, i)
            if i < len(items):
                sink.handle(items[i])
                i += 1
    else:
        for item in items:
            sink.handle(item)
    mcap.finish()
    return out.getvalue(), sink.errors, sink.last_t_ns


@settings(max_examples=150, deadline=None)
@given(_items)
def test_handle_many_writes_what_handle_writes(items: list[tuple[Any, ...]]) -> None:
    stream = _SETUP + items
    assert _write(stream, many=True) == _write(stream, many=False)


def test_handle_many_stops_at_other_tags() -> None:
    mcap = ChunkedWriter(io.BytesIO(), chunk_size=1 << 20)
    mcap.start("p", "l")
    sink = Sink(mcap, 1, _DECODED_IDS)
    for item in _SETUP:
        sink.handle(item)
    frame = (FRAME, "valves", "", 5, 256, b"\x01\x00\xe8\x03", 0, 4)
    items = [frame, frame, (EVENT, 6, 2, "n", "m", "info"), frame]
    assert sink.handle_many(items) == 2 and sink.handle_many(items, 3) == 4
    assert sink.written == {"/can/valves/frames": 3, "/decoded/VALVE_CMD": 3}


def test_handle_many_on_every_flag_and_message() -> None:
    """Each flag word on each message of the DBC, twice (the cached template the second time)."""
    items: list[tuple[Any, ...]] = []
    frames = [
        ("valves", 256, b"\x01\x00\xe8\x03"),
        ("valves", 384, b"\x02\x00"),
        ("valves", 256, b"\x01\x00"),  # another length: the compiled function declines
        ("sensors", 32, b"\x00\x00\x80\x3f"),  # float signal: cantools
        ("sensors", 33, b"\x01\x07"),  # multiplexed: cantools
        ("sensors", 33, b"\x01"),  # too short for cantools: an error, once per topic
    ]
    for t_ns, (bus, ident, data) in enumerate(frames * 2):
        for flags in (0, 1, 16, 32, 64, 65, 127):
            items.append((FRAME, bus, "vcan0", 10 * t_ns + flags, ident, data, flags, 8))
    items.append((JSON, 99, 1000, {}))  # unknown topic: its fault event takes the last time
    stream = _SETUP + items
    assert _write(stream, many=True) == _write(stream, many=False)


def test_handle_many_decodes_once_the_decoder_arrives() -> None:
    frame = (FRAME, "valves", "", 5, 256, b"\x01\x00\xe8\x03", 0, 4)
    stream = [*_SETUP[:-2], frame, frame, _SETUP[-2], frame, frame]  # DBC after two frames
    assert _write(stream, many=True) == _write(stream, many=False)
    mcap = ChunkedWriter(io.BytesIO(), chunk_size=1 << 20)
    mcap.start("p", "l")
    sink = Sink(mcap, 1, _DECODED_IDS)
    i = 0
    while i < len(stream):
        i = sink.handle_many(stream, i)
        if i < len(stream):
            sink.handle(stream[i])
            i += 1
    assert sink.written["/decoded/VALVE_CMD"] == 2
