"""Recover a crashed recording: every message of every complete chunk into a valid, indexed MCAP.

A recording killed mid-mission (SIGKILL, power loss) is a ``.part`` with the header, the
metadata and the chunks flushed after each step, then perhaps a cut-off chunk. ``recover``
scans it from the start, keeps each chunk that is whole and passes its CRC (skipping damaged
ones whose length is intact), stops at the cut, and writes the kept records, chunk for chunk,
with a summary and indexes. Recovering a finished recording reproduces it byte for byte.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from missionlog.errors import InputError, RecordingError
from missionlog.log import _mcap
from missionlog.log._mcap_write import Compression, McapWriter
from missionlog.log.writer import LIBRARY

_BY_NAME: dict[str, Compression] = {"zstd": "zstd", "lz4": "lz4", "": "none"}


@dataclass
class RecoverReport:
    """What ``recover`` kept and dropped."""

    messages: int = 0  # messages written to the output
    chunks: int = 0  # complete chunks kept
    damaged_chunks: int = 0  # whole chunks dropped (bad CRC, cannot decompress)
    bytes_read: int = 0  # size of the input
    bytes_discarded: int = 0  # trailing bytes after the last complete record
    input_finished: bool = False  # the input already had its summary (DataEnd reached)
    topic_counts: dict[str, int] = field(default_factory=dict)

    def summary_line(self) -> str:
        """One line for the CLI."""
        state = "a finished" if self.input_finished else "an unfinished"
        return (
            f"recovered {self.messages} messages in {self.chunks} chunks from {state} recording"
            f" ({self.damaged_chunks} damaged chunks dropped, {self.bytes_discarded} trailing bytes discarded)"
        )


class _Copier:
    """Re-emits schemas, channels and messages into an McapWriter, mapping ids."""

    def __init__(self, writer: McapWriter, report: RecoverReport) -> None:
        self.writer = writer
        self.report = report
        self.schemas: dict[int, int] = {}
        self.channels: dict[int, int] = {}
        self.topics: dict[int, str] = {}
        self.pending_schemas: dict[int, _mcap.SchemaRecord] = {}

    def records(self, buf: bytes, pos: int, end: int) -> None:
        """Copy the records of ``buf[pos:end]``; checks them all before writing any."""
        items: list[tuple[int, object]] = []
        channels = set(self.channels)
        schemas = set(self.schemas)
        for op, body, stop in _mcap.records(buf, pos, end):
            if op == _mcap.OP_SCHEMA:
                rec = _mcap.parse_schema(buf, body, stop)
                schemas.add(rec.id)
                items.append((op, rec))
            elif op == _mcap.OP_CHANNEL:
                ch = _mcap.parse_channel(buf, body, stop)
                if ch.schema_id and ch.schema_id not in schemas:
                    raise _mcap.McapFormatError(f"channel {ch.topic} refers to unseen schema {ch.schema_id}")
                channels.add(ch.id)
                items.append((op, ch))
            elif op == _mcap.OP_MESSAGE:
                head = _mcap.parse_message_header(buf, body)
                if head[0] not in channels:
                    raise _mcap.McapFormatError(f"message on unseen channel {head[0]}")
                items.append((op, (head, buf[body + _mcap.MESSAGE_HEADER_SIZE : stop])))
        for op, item in items:
            if op == _mcap.OP_SCHEMA:
                assert isinstance(item, _mcap.SchemaRecord)
                if item.id not in self.schemas:
                    self.schemas[item.id] = self.writer.register_schema(item.name, item.encoding, item.data)
            elif op == _mcap.OP_CHANNEL:
                assert isinstance(item, _mcap.ChannelRecord)
                if item.id not in self.channels:
                    self.channels[item.id] = self.writer.register_channel(
                        item.topic, item.message_encoding, self.schemas.get(item.schema_id, 0), item.metadata
                    )
                    self.topics[item.id] = item.topic
            else:
                (cid, seq, log_time, publish_time), data = item  # type: ignore[misc]
                self.writer.add_message(self.channels[cid], log_time, data, publish_time, seq)
                self.report.messages += 1
                topic = self.topics[cid]
                self.report.topic_counts[topic] = self.report.topic_counts.get(topic, 0) + 1


def _chunk_records(chunk: _mcap.ChunkRecord) -> bytes | None:
    """The chunk's records when it is intact and well-formed, else None."""
    try:
        data = _mcap.decompress_chunk(chunk)
        for _ in _mcap.records(data, 0, len(data)):
            pass
    except _mcap.McapFormatError:
        return None
    return data


def _copy_attachment(writer: McapWriter, att: tuple[bytes, bytes]) -> None:
    """Re-write an Attachment record (the recording's scenario) read from the damaged file."""
    import struct

    from missionlog.scenario_archive import parse_attachment

    body = att[1]
    log_time, create_time = struct.unpack_from("<QQ", body, 0)
    name, data = parse_attachment(body)
    (n,) = struct.unpack_from("<I", body, 16)
    (m,) = struct.unpack_from("<I", body, 20 + n)
    media = body[24 + n: 24 + n + m].decode()
    writer.add_attachment(name, media, data, log_time=log_time, create_time=create_time)


def recover(in_path: str | Path, out_path: str | Path) -> RecoverReport:
    """Write every message of every complete chunk of ``in_path`` to ``out_path`` (finished MCAP)."""
    src, dst = Path(in_path), Path(out_path)
    if src.resolve() == dst.resolve():
        raise InputError(f"-o: output {dst} must differ from the input")
    try:
        buf = src.read_bytes()
    except FileNotFoundError:
        raise RecordingError(f"{src}: no such recording") from None
    except OSError as exc:
        raise RecordingError(f"{src}: cannot read ({exc.strerror})") from None
    try:
        profile, _library, pos = _mcap.parse_header(buf)
    except _mcap.McapFormatError as exc:
        raise RecordingError(f"{src}: not an MCAP file ({exc}); nothing to recover") from None

    report = RecoverReport(bytes_read=len(buf))
    compression: Compression | None = None
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(dst.name + ".recovering")
    try:
        with open(tmp, "wb") as stream:
            writer: McapWriter | None = None
            copier: _Copier | None = None
            metadata: list[tuple[str, dict[str, str]]] = []
            attachments: list[tuple[bytes, bytes]] = []  # (head fields, record body) kept as written

            def ensure_writer(comp: Compression) -> _Copier:
                nonlocal writer, copier
                if writer is None:
                    writer = McapWriter(stream, chunk_size=1 << 62, compression=comp)
                    writer.start(profile=profile, library=LIBRARY)
                    for name, values in metadata:
                        writer.add_metadata(name, values)
                    for att in attachments:
                        _copy_attachment(writer, att)
                    copier = _Copier(writer, report)
                assert copier is not None
                return copier

            good_end = pos
            try:
                for op, body, stop in _mcap.records(buf, pos, len(buf)):
                    if op == _mcap.OP_CHUNK:
                        chunk = _mcap.parse_chunk(buf, good_end, body, stop)
                        data = _chunk_records(chunk)
                        if data is None:
                            report.damaged_chunks += 1
                        else:
                            if compression is None:
                                compression = _BY_NAME.get(chunk.compression, "zstd")
                            cp = ensure_writer(compression)
                            cp.records(data, 0, len(data))
                            assert writer is not None
                            writer.flush()
                            report.chunks += 1
                    elif op == _mcap.OP_METADATA:
                        item = _mcap.parse_metadata(buf, body, stop)
                        if writer is None:
                            metadata.append(item)
                        else:
                            writer.add_metadata(*item)
                    elif op == _mcap.OP_ATTACHMENT:
                        att = (b"", bytes(buf[body:stop]))
                        if writer is None:
                            attachments.append(att)
                        else:
                            _copy_attachment(writer, att)
                    elif op in (_mcap.OP_SCHEMA, _mcap.OP_CHANNEL, _mcap.OP_MESSAGE):
                        ensure_writer(compression or "zstd").records(buf, good_end, stop)
                    elif op == _mcap.OP_DATA_END:
                        report.input_finished = True
                        good_end = stop
                        break
                    good_end = stop
            except _mcap.McapFormatError:
                pass  # the cut: nothing after it is trusted
            report.bytes_discarded = 0 if report.input_finished else len(buf) - good_end
            ensure_writer(compression or "zstd")
            assert writer is not None
            writer.finish()
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, dst)
    finally:
        if tmp.exists():
            tmp.unlink()
    return report
