"""`ChunkedWriter`: an MCAP writer whose per-message cost is one ``struct.pack`` and two appends.

`mcap.writer.Writer` builds a ``Message`` dataclass per message, writes it field by field
through a ``BytesIO`` and keeps its message index as a list of tuples, which is some 30 us of
Python per message: most of the log writer's time. This writer produces the same file layout
(zstd chunks with schemas and channels inside, one message index per channel and chunk, chunk,
attachment and metadata indexes, statistics, summary offsets, footer CRC; MCAP spec
https://mcap.dev/spec) but appends each message record to the open chunk as one
``struct.pack`` header plus the payload, and its index entry to an ``array``. The records of
everything else (header, schemas, chunks, indexes, summary) are `mcap.records` classes.

Like `mcap.writer.Writer` it is not thread-safe; only the log writer thread calls it.
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array
from typing import IO, Final

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC: Final = b"\x89MCAP0\r\n"

_MESSAGE_HEAD: Final = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, times
_PACK_MESSAGE_HEAD: Final = _MESSAGE_HEAD.pack
_MESSAGE_OPCODE: Final = int(Opcode.MESSAGE)  # a plain int: an enum member costs a lookup
_MESSAGE_FIXED: Final = 2 + 4 + 8 + 8
_INDEX_HEAD: Final = struct.Struct("<BQHI")  # opcode, length, channel, entries length
_LITTLE: Final = sys.byteorder == "little"


class ChunkedWriter:
    """Writes an indexed, zstd-chunked MCAP file; `add_message` is the hot path.

    Parameters
    ----------
    stream : binary file
        Destination (written sequentially; not closed here).
    chunk_size : int
        Uncompressed size at which a chunk is closed [bytes].
    zstd_level : int
        zstd compression level of the chunks (1 is fastest; mcap's writer uses 3).

    Notes
    -----
    Message ``sequence`` is 0 and ``publish_time`` equals ``log_time`` (what the log writer
    always wrote). A chunk holding only schemas and channels is kept open until it has a
    message, as `mcap.writer.Writer` does.
    """

    def __init__(self, stream: IO[bytes], *, chunk_size: int, zstd_level: int = 1) -> None:
        self._stream = stream
        try:
            self._pos = stream.tell()
        except (OSError, AttributeError):
            self._pos = 0
        self._chunk_size = chunk_size
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self._chunk = bytearray()
        self._index: dict[int, array[int]] = {}  # channel -> (log_time, offset) pairs
        self._chunk_start = 1 << 64
        self._chunk_end = 0
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._counts: dict[int, int] = {}  # messages per channel in finished chunks
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._start = 1 << 64
        self._end = 0
        self._chunks = 0
        self._finished = False

    # ------------------------------------------------------------------ records
    def _write(self, data: bytes | bytearray) -> None:
        self._stream.write(data)
        self._pos += len(data)

    def _write_record(self, record: McapRecord) -> int:
        """Write one record outside any chunk; returns its length [bytes]."""
        rb = RecordBuilder()
        record.write(rb)
        data = rb.end()
        self._write(data)
        return len(data)

    def _chunk_record(self, record: McapRecord) -> None:
        rb = RecordBuilder()
        record.write(rb)
        self._chunk += rb.end()

    def start(self, profile: str, library: str) -> None:
        """Magic and header record."""
        self._write(MAGIC)
        self._write_record(Header(profile=profile, library=library))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Declare a schema (in the open chunk and the summary); returns its id (from 1)."""
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._chunk_record(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        """Declare a channel (in the open chunk and the summary); returns its id (from 1)."""
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata={},
        )
        self._channels.append(channel)
        self._counts[channel.id] = 0
        self._chunk_record(channel)
        return channel.id

    def add_message(self, channel_id: int, t_ns: int, data: bytes) -> None:
        """Append one message (log and publish time ``t_ns`` [ns]) to the open chunk."""
        chunk = self._chunk
        index = self._index.get(channel_id)
        if index is None:
            index = self._index[channel_id] = array("Q")
        index.append(t_ns)
        index.append(len(chunk))
        chunk += _PACK_MESSAGE_HEAD(
            _MESSAGE_OPCODE, _MESSAGE_FIXED + len(data), channel_id, 0, t_ns, t_ns
        )
        chunk += data
        if t_ns < self._chunk_start:
            self._chunk_start = t_ns
        if t_ns > self._chunk_end:
            self._chunk_end = t_ns
        if len(chunk) > self._chunk_size:
            self._finish_chunk()

    def add_pair(
        self, t_ns: int, channel_id: int, data: bytes, channel_id2: int, data2: bytes
    ) -> None:
        """`add_message` of ``data`` then of ``data2``, both at ``t_ns`` [ns] (a frame and its
        decoded record)."""
        self.add_message(channel_id, t_ns, data)
        self.add_message(channel_id2, t_ns, data2)

    def message_count(self, channel_id: int) -> int:
        """Messages written on a channel so far (finished chunks and the open one)."""
        index = self._index.get(channel_id)
        return self._counts.get(channel_id, 0) + (len(index) // 2 if index is not None else 0)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (after closing the open chunk, as mcap's writer does)."""
        self._finish_chunk()
        offset = self._pos
        length = self._write_record(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        """An attachment record (times [ns])."""
        self._finish_chunk()
        offset = self._pos
        record = Attachment(
            create_time=create_time,
            log_time=log_time,
            name=name,
            media_type=media_type,
            data=data,
        )
        length = self._write_record(record)
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=offset,
                length=length,
                create_time=create_time,
                log_time=log_time,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )

    # ------------------------------------------------------------------ chunks
    def _finish_chunk(self) -> None:
        if not self._index:
            return  # no message yet: schemas/channels stay in the open chunk
        data = self._chunk  # (a new one is opened below: no copy)
        compressed = self._zstd.compress(data)
        start, end = self._chunk_start, self._chunk_end
        chunk_offset = self._pos
        chunk_length = self._write_record(
            Chunk(
                compression="zstd",
                data=compressed,
                message_start_time=start,
                message_end_time=end,
                uncompressed_crc=zlib.crc32(data),
                uncompressed_size=len(data),
            )
        )
        offsets: dict[int, int] = {}
        index_start = self._pos
        parts = []
        pos = index_start
        for cid, entries in self._index.items():
            if not _LITTLE:
                entries.byteswap()
            body = entries.tobytes()
            offsets[cid] = pos
            record = _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(body), cid, len(body))
            parts.append(record + body)
            pos += len(record) + len(body)
            self._counts[cid] = self._counts.get(cid, 0) + len(entries) // 2
        self._write(b"".join(parts))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=chunk_offset,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=pos - index_start,
                compression="zstd",
                compressed_size=len(compressed),
                uncompressed_size=len(data),
            )
        )
        self._start = min(self._start, start)
        self._end = max(self._end, end)
        self._chunks += 1
        self._chunk = bytearray()
        self._index = {}
        self._chunk_start, self._chunk_end = 1 << 64, 0

    def flush(self) -> None:
        """Close the open chunk (if it has messages) and flush the stream to the OS."""
        self._finish_chunk()
        self._stream.flush()

    def finish(self) -> None:
        """Close the last chunk and write data end, summary, summary offsets, footer, magic."""
        if self._finished:
            return
        self._finish_chunk()
        self._write_record(DataEnd(data_section_crc=0))
        summary_start = self._pos
        rb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list[McapRecord]) -> None:
            start = rb.count
            for r in records:
                r.write(rb)
            offsets.append(SummaryOffset(opcode, summary_start + start, rb.count - start))

        stats = Statistics(
            message_count=sum(self._counts.values()),
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes),
            chunk_count=self._chunks,
            message_start_time=self._start if self._chunks else 0,
            message_end_time=self._end,
            channel_message_counts={c: n for c, n in self._counts.items() if n},
        )
        group(Opcode.SCHEMA, list(self._schemas))
        group(Opcode.CHANNEL, list(self._channels))
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, list(self._chunk_indexes))
        group(Opcode.ATTACHMENT_INDEX, list(self._attachment_indexes))
        group(Opcode.METADATA_INDEX, list(self._metadata_indexes))
        summary_offset_start = summary_start + rb.count
        for o in offsets:
            o.write(rb)
        summary = rb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start),
            crc,
        )
        self._write(summary)
        self._write_record(
            Footer(
                summary_start=summary_start,
                summary_offset_start=summary_offset_start,
                summary_crc=crc,
            )
        )
        self._write(MAGIC)
        self._finished = True
