"""chunks: the same records as mcap's own writer (chunk bytes aside), every index pointing right."""

from __future__ import annotations

import io
import random
import struct
from collections import defaultdict

import pytest
import zstandard
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Chunk, ChunkIndex, Footer, MessageIndex, SummaryOffset
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from hil.logs.chunks import ChunkedWriter

Content = list[tuple[str, tuple[object, ...]]]


def _content(n: int, seed: int = 3) -> Content:
    """Schemas and channels, then messages on them (times not monotonic), then a metadata."""
    rnd = random.Random(seed)
    ops: Content = [("schema", ("s1", "jsonschema", b'{"type":"object"}'))]
    ops += [("channel", (f"/t{i}", "json", 1)) for i in range(3)]
    for k in range(n):
        t = 1_000 + k * 10 + rnd.randrange(-25, 25)
        ops.append(("message", (1 + k % 3, t, bytes(rnd.randrange(256) for _ in range(k % 40)))))
    ops.append(("metadata", ("m", {"k": "v"})))
    return ops


def _write(ops: Content, ours: bool, chunk_size: int) -> bytes:
    out = io.BytesIO()
    w: ChunkedWriter | Writer
    if ours:
        w = ChunkedWriter(out, chunk_size=chunk_size)
    else:
        w = Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    w.start("hil", "test")
    for op, args in ops:
        if op == "schema":
            w.register_schema(*args)  # type: ignore[arg-type]
        elif op == "channel":
            w.register_channel(*args)  # type: ignore[arg-type]
        elif op == "message":
            cid, t, data = args
            if isinstance(w, ChunkedWriter):
                w.add_message(cid, t, data)  # type: ignore[arg-type]
            else:
                w.add_message(cid, t, data, t)  # type: ignore[arg-type]
        else:
            w.add_metadata(*args)  # type: ignore[arg-type]
    w.finish()
    return out.getvalue()


def _records(data: bytes) -> dict[str, list[object]]:
    """Records by type; chunks opened (CRC checked), file offsets and compressed sizes zeroed."""
    by_type: dict[str, list[object]] = defaultdict(list)
    for r in StreamReader(io.BytesIO(data), emit_chunks=True, validate_crcs=True).records:
        if isinstance(r, Chunk):
            by_type["chunk"].append((r.message_start_time, r.message_end_time, r.compression))
            by_type["in_chunk"].append(breakup_chunk(r, validate_crc=True))
        elif isinstance(r, ChunkIndex):
            r.chunk_start_offset = r.chunk_length = r.compressed_size = 0
            r.message_index_offsets = dict.fromkeys(r.message_index_offsets, 0)
            by_type["chunk_index"].append(r)
        elif not isinstance(r, Footer | SummaryOffset):
            by_type[type(r).__name__].append(r)
    meta_index = by_type.pop("MetadataIndex")
    assert [getattr(m, "name", None) for m in meta_index] == ["m"]
    return by_type


@pytest.mark.parametrize("chunk_size", [1, 300, 256 * 1024])
def test_same_records_as_mcap_writer(chunk_size: int) -> None:
    ops = _content(400)
    ours, theirs = _write(ops, True, chunk_size), _write(ops, False, chunk_size)
    assert _records(ours) == _records(theirs)


def test_readers_see_every_message_in_order() -> None:
    ops = _content(500)
    data = _write(ops, True, 500)
    written = [args for op, args in ops if op == "message"]
    reader = SeekingReader(io.BytesIO(data), validate_crcs=True)
    got = [(c.id, m.log_time, m.data) for _s, c, m in reader.iter_messages()]
    assert got == sorted(written, key=lambda w: w[1])  # type: ignore[arg-type, return-value]
    stream = NonSeekingReader(io.BytesIO(data), validate_crcs=True)
    in_file = [
        (c.id, m.log_time, m.data) for _s, c, m in stream.iter_messages(log_time_order=False)
    ]
    assert in_file == written
    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    stats = summary.statistics
    assert stats.message_count == len(written) == sum(stats.channel_message_counts.values())
    assert stats.message_start_time == min(w[1] for w in written)  # type: ignore[type-var]
    assert stats.message_end_time == max(w[1] for w in written)  # type: ignore[type-var]
    assert stats.chunk_count == len(summary.chunk_indexes) > 1


def _first_record(data: bytes) -> object:
    return next(iter(StreamReader(io.BytesIO(data), skip_magic=True, emit_chunks=True).records))


def test_message_indexes_point_at_their_messages() -> None:
    data = _write(_content(300), True, 700)
    reader = SeekingReader(io.BytesIO(data))
    summary = reader.get_summary()
    assert summary is not None
    checked = 0
    for ci in summary.chunk_indexes:
        chunk = _first_record(data[ci.chunk_start_offset :])
        assert isinstance(chunk, Chunk)
        raw = zstandard.ZstdDecompressor().decompress(chunk.data, chunk.uncompressed_size)
        for cid, offset in ci.message_index_offsets.items():
            index = _first_record(data[offset:])
            assert isinstance(index, MessageIndex) and index.channel_id == cid
            for t, at in index.records:
                opcode, _len, channel, _seq, log_time = struct.unpack_from("<BQHIQ", raw, at)
                assert (opcode, channel, log_time) == (0x05, cid, t)
                checked += 1
    assert checked == 300


def test_empty_log_is_valid() -> None:
    out = io.BytesIO()
    w = ChunkedWriter(out, chunk_size=1000)
    w.start("hil", "test")
    w.register_channel("/x", "json", 0)
    w.finish()
    w.finish()  # idempotent
    reader = SeekingReader(io.BytesIO(out.getvalue()), validate_crcs=True)
    assert list(reader.iter_messages()) == []
    summary = reader.get_summary()
    assert summary is not None and [c.topic for c in summary.channels.values()] == ["/x"]
    assert w.message_count(1) == 0


@pytest.mark.parametrize("chunk_size", [1, 100, 250, 700, 1 << 20])
def test_add_pair_is_two_add_messages(chunk_size: int) -> None:
    """Same file, chunks closing after the first, the second or neither message of a pair."""
    rnd = random.Random(chunk_size)
    pairs = [
        (1000 + rnd.randrange(-30, 300), bytes(rnd.randrange(90)), bytes(rnd.randrange(90)))
        for _ in range(200)
    ]
    files = []
    for paired in (False, True):
        out = io.BytesIO()
        w = ChunkedWriter(out, chunk_size=chunk_size)
        w.start("hil", "test")
        w.register_schema("s", "jsonschema", b"{}")
        for topic in ("/a", "/b", "/c"):
            w.register_channel(topic, "json", 1)
        for k, (t, first, second) in enumerate(pairs):
            cid = 1 + k % 2
            if paired:
                w.add_pair(t, cid, first, 3, second)
            else:
                w.add_message(cid, t, first)
                w.add_message(3, t, second)
        assert [w.message_count(c) for c in (1, 2, 3)] == [100, 100, 200]
        w.finish()
        files.append(out.getvalue())
    assert files[0] == files[1]
