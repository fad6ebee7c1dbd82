"""A lean MCAP writer: chunked, indexed, with statistics and summary offsets, cheap per flush.

Private to ``missionlog.log``. :class:`McapWriter` writes exactly the bytes that ``mcap``'s own
``Writer(stream, compression=..., index_types=IndexType.ALL, repeat_channels=True,
repeat_schemas=True, use_chunking=True, use_statistics=True, use_summary_offsets=True,
enable_crcs=True, enable_data_crcs=True)`` writes for the same calls (with ``zstd_level=3``,
mcap's; a test checks this byte for byte), at a fraction of the cost: a recording closes one chunk per planner step, and the
library's record objects made that close cost more than the compression itself. Records are
packed with precompiled ``struct`` formats into one ``bytearray`` per chunk; :meth:`flush` closes
the chunk and hands everything pending to the OS in a single write.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Callable, Mapping
from typing import BinaryIO, Literal

from missionlog.log._mcap import (
    MAGIC,
    OP_ATTACHMENT,
    OP_ATTACHMENT_INDEX,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
)

Compression = Literal["zstd", "lz4", "none"]

_REC = struct.Struct("<BQ")  # opcode, body length
_MSG = struct.Struct("<BQHIQQ")  # record head + channel id, sequence, log time, publish time
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<BQQQQI")  # record head + start/end time, uncompressed size, crc
_INDEX_HEAD = struct.Struct("<BQHI")  # record head + channel id, byte length of the entries
_FOOTER = struct.Struct("<BQQQ")  # record head + summary start, summary offset start
_SUMMARY_OFFSET = struct.Struct("<BQBQQ")


def _string(value: str) -> bytes:
    raw = value.encode()
    return _U32.pack(len(raw)) + raw


def _string_map(values: Mapping[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in values.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _REC.pack(opcode, len(body)) + body


# zstd for one step's chunk (tens of kB): level 1's strategy with a 128 kB window and 16 kB hash
# and chain tables instead of level 3's ~1 MB of tables, which every compress call sweeps through
# and so evicts the planner's working set from the CPU caches between steps. Level 1 instead of 3
# (since 0.4): half the time a chunk (a 104-step POMCP mission: 5.7 ms against 11.2 ms) for 0.7%
# more bytes.
_ZSTD_SMALL = {"window_log": 17, "hash_log": 12, "chain_log": 12}


def _compressor(compression: Compression, zstd_level: int | None = None) -> tuple[str, Callable[[bytes], bytes]]:
    """(the chunk's compression string, the function that compresses a chunk's records).

    ``zstd_level`` None: the small-table level-1 parameters above; an int: that zstd level with its
    standard parameters (3 is what the ``mcap`` library writes).
    """
    if compression == "zstd":
        import zstandard

        if zstd_level is not None:
            return "zstd", zstandard.ZstdCompressor(level=zstd_level).compress
        params = zstandard.ZstdCompressionParameters.from_level(1, **_ZSTD_SMALL)
        return "zstd", zstandard.ZstdCompressor(compression_params=params).compress
    if compression == "lz4":
        import lz4.frame

        return "lz4", lz4.frame.compress
    if compression == "none":
        return "", bytes
    raise ValueError(f"compression: {compression!r} is not one of ['lz4', 'none', 'zstd']")


class McapWriter:
    """Writes one MCAP file to a binary stream: ``start``, ``register_*``/``add_*``, ``flush``, ``finish``.

    Schema and channel records go into the open chunk (and are repeated in the summary);
    metadata goes straight into the data section; messages go into the open chunk, which
    :meth:`flush` closes (when it holds a message) before writing all pending bytes.
    A chunk whose records exceed ``chunk_size`` is closed at once (its bytes wait for the next
    :meth:`flush`). Nothing reaches the stream except through :meth:`flush` and :meth:`finish`,
    so the stream only ever ends on a record boundary.
    """

    def __init__(self, stream: BinaryIO, *, compression: Compression = "zstd",
                 chunk_size: int = 1024 * 1024, zstd_level: int | None = None) -> None:
        self._stream = stream
        self._fd: int | None = None
        try:
            if getattr(stream, "raw", None) is None and hasattr(stream, "fileno"):
                self._fd = stream.fileno()  # unbuffered file: write through os.write
        except (OSError, ValueError):
            self._fd = None
        self._compression, self._compress = _compressor(compression, zstd_level)
        self._compression_field = _string(self._compression)
        self._chunk_size = chunk_size
        self._pending = bytearray()  # data-section bytes not yet handed to the stream
        self._position = 0  # bytes handed to the stream so far
        self._data_crc = 0
        # the open chunk
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._chunk_start = 0
        self._chunk_end = 0
        self._chunk_index: dict[int, list[int]] = {}  # channel -> [log_time, offset, ...]
        # the summary
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._attachment_indexes: list[bytes] = []
        self._channel_counts: dict[int, int] = {}
        self._message_count = 0
        self._metadata_count = 0
        self._chunk_count = 0
        self._start_time = 0
        self._end_time = 0
        self._finished = False

    # --- the data section --------------------------------------------------------------------
    def start(self, profile: str = "", library: str = "") -> None:
        """Magic and Header record."""
        self._pending += MAGIC
        self._pending += _record(OP_HEADER, _string(profile) + _string(library))

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """A Metadata record in the data section, indexed in the summary."""
        offset = self._position + len(self._pending)
        record = _record(OP_METADATA, _string(name) + _string_map(data))
        self._pending += record
        self._metadata_count += 1
        self._metadata_indexes.append(_record(OP_METADATA_INDEX, _U64.pack(offset) + _U64.pack(len(record))
                                              + _string(name)))

    def add_attachment(self, name: str, media_type: str, data: bytes, *, log_time: int, create_time: int) -> None:
        """An Attachment record in the data section (outside chunks), indexed in the summary."""
        offset = self._position + len(self._pending)
        head = (_U64.pack(log_time) + _U64.pack(create_time) + _string(name) + _string(media_type)
                + _U64.pack(len(data)))
        body = head + data
        body += _U32.pack(zlib.crc32(data, zlib.crc32(head)))
        record = _record(OP_ATTACHMENT, body)
        self._pending += record
        self._attachment_indexes.append(_record(
            OP_ATTACHMENT_INDEX, _U64.pack(offset) + _U64.pack(len(record)) + _U64.pack(log_time)
            + _U64.pack(create_time) + _U64.pack(len(data)) + _string(name) + _string(media_type)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A Schema record (ids from 1), in the open chunk and the summary."""
        schema_id = len(self._schemas) + 1
        record = _record(OP_SCHEMA, _U16.pack(schema_id) + _string(name) + _string(encoding)
                         + _U32.pack(len(data)) + data)
        self._schemas.append(record)
        self._chunk += record
        self._maybe_close_chunk()
        return schema_id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Mapping[str, str] | None = None) -> int:
        """A Channel record (ids from 1), in the open chunk and the summary."""
        channel_id = len(self._channels) + 1
        record = _record(OP_CHANNEL, _U16.pack(channel_id) + _U16.pack(schema_id) + _string(topic)
                         + _string(message_encoding) + _string_map(metadata or {}))
        self._channels.append(record)
        self._chunk += record
        self._maybe_close_chunk()
        return channel_id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        """A Message record in the open chunk (indexed by channel in the chunk's message indexes)."""
        chunk = self._chunk
        first_in_chunk, first_in_file = self._chunk_messages == 0, self._message_count == 0
        self._chunk_start = log_time if first_in_chunk else min(self._chunk_start, log_time)
        self._chunk_end = log_time if first_in_chunk else max(self._chunk_end, log_time)
        self._start_time = log_time if first_in_file else min(self._start_time, log_time)
        self._end_time = log_time if first_in_file else max(self._end_time, log_time)
        index = self._chunk_index.get(channel_id)
        if index is None:
            index = self._chunk_index[channel_id] = []
        index.append(log_time)
        index.append(len(chunk))
        self._channel_counts[channel_id] = self._channel_counts.get(channel_id, 0) + 1
        self._message_count += 1
        self._chunk_messages += 1
        chunk += _MSG.pack(OP_MESSAGE, 22 + len(data), channel_id, sequence, log_time, publish_time)
        chunk += data
        if len(chunk) > self._chunk_size:
            self._close_chunk()

    def flush(self) -> None:
        """Close the open chunk (if it holds a message) and write everything pending to the stream."""
        self._close_chunk()
        self._write_pending()
        if self._fd is None:
            self._stream.flush()

    # --- the summary -------------------------------------------------------------------------
    def finish(self) -> None:
        """Close the chunk, write Data End, the summary, the footer and the closing magic."""
        if self._finished:
            return
        self._close_chunk()
        self._data_crc = zlib.crc32(self._pending, self._data_crc)  # magic .. last data record
        self._pending += _record(OP_DATA_END, _U32.pack(self._data_crc))
        summary_start = self._position + len(self._pending)
        summary = bytearray()
        offsets = bytearray()

        def group(opcode: int, records: list[bytes]) -> None:
            start = len(summary)
            for rec in records:
                summary.extend(rec)
            offsets.extend(_SUMMARY_OFFSET.pack(OP_SUMMARY_OFFSET, 17, opcode, summary_start + start,
                                                len(summary) - start))

        group(OP_SCHEMA, self._schemas)
        group(OP_CHANNEL, self._channels)
        counts = b"".join(_U16.pack(c) + _U64.pack(n) for c, n in self._channel_counts.items())
        statistics = struct.pack("<QHIIIIQQI", self._message_count, len(self._schemas), len(self._channels),
                                 len(self._attachment_indexes), self._metadata_count, self._chunk_count, self._start_time,
                                 self._end_time, len(counts)) + counts
        group(OP_STATISTICS, [_record(OP_STATISTICS, statistics)])
        group(OP_CHUNK_INDEX, self._chunk_indexes)
        group(OP_ATTACHMENT_INDEX, self._attachment_indexes)
        group(OP_METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        footer_head = _FOOTER.pack(OP_FOOTER, 20, summary_start if summary else 0, summary_offset_start)
        summary_crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._write(self._pending)
        self._pending = bytearray()
        self._write(bytes(summary) + footer_head + _U32.pack(summary_crc) + MAGIC)
        if self._fd is None:
            self._stream.flush()
        self._finished = True

    # --- internals ---------------------------------------------------------------------------
    def _maybe_close_chunk(self) -> None:
        if len(self._chunk) > self._chunk_size:
            self._close_chunk()

    def _close_chunk(self) -> None:
        """Append the Chunk record and its Message Index records to the pending bytes."""
        if self._chunk_messages == 0:
            return  # like mcap's writer: schema/channel records wait for the first message
        records = self._chunk
        compressed = self._compress(records)  # zstd and lz4 read the bytearray in place
        comp = self._compression_field
        chunk_offset = self._position + len(self._pending)
        body_length = 8 + 8 + 8 + 4 + len(comp) + 8 + len(compressed)
        pending = self._pending
        pending += _CHUNK_HEAD.pack(OP_CHUNK, body_length, self._chunk_start, self._chunk_end, len(records),
                                    zlib.crc32(records))
        pending += comp
        pending += _U64.pack(len(compressed))
        pending += compressed
        chunk_length = 9 + body_length
        index_start = chunk_offset + chunk_length
        offsets = bytearray()
        at = index_start
        for channel_id, entries in self._chunk_index.items():
            offsets += _U16.pack(channel_id) + _U64.pack(at)
            n = len(entries)
            pending += _INDEX_HEAD.pack(OP_MESSAGE_INDEX, 6 + 8 * n, channel_id, 8 * n)
            pending += struct.pack(f"<{n}Q", *entries)
            at += 15 + 8 * n
        index_length = at - index_start
        self._chunk_indexes.append(_record(
            OP_CHUNK_INDEX,
            struct.pack("<QQQQI", self._chunk_start, self._chunk_end, chunk_offset, chunk_length, len(offsets))
            + bytes(offsets) + _U64.pack(index_length) + comp + _U64.pack(len(compressed))
            + _U64.pack(len(records)),
        ))
        self._chunk_count += 1
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._chunk_index = {}

    def _write_pending(self) -> None:
        if not self._pending:
            return
        self._data_crc = zlib.crc32(self._pending, self._data_crc)
        self._write(self._pending)
        self._pending = bytearray()

    def _write(self, data: bytes | bytearray) -> None:
        view = memoryview(data)
        if self._fd is not None:
            while view:
                view = view[os.write(self._fd, view):]
        else:
            self._stream.write(view)
        self._position += len(data)
