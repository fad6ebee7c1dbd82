"""missionlog.log._mcap_write.McapWriter: the same bytes as the ``mcap`` library's writer, read back by it."""

from __future__ import annotations

import io
import random
import zlib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.writer import CompressionType, IndexType, Writer

from missionlog.log._mcap_write import McapWriter

_MCAP_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}

# One operation of a writing session: (kind, payload size or metadata size, time step).
_op = st.tuples(st.sampled_from(["msg", "msg", "msg", "msg2", "flush", "schema", "meta"]),
                st.integers(0, 400), st.integers(0, 3))


def _drive(w: object, ops: list[tuple[str, int, int]], seed: int) -> None:
    """Apply ``ops`` to a writer with mcap's Writer API (keyword arguments as mcap spells them)."""
    rnd = random.Random(seed)
    w.start(profile="prof", library="missionlog-test")  # type: ignore[attr-defined]
    w.add_metadata("missionlog", {"k": "v", "ü": "ß"})  # type: ignore[attr-defined]
    s1 = w.register_schema(name="missionlog.A", encoding="jsonschema", data=b'{"type":"object"}')  # type: ignore[attr-defined]
    channels = [w.register_channel(topic="/a", message_encoding="json", schema_id=s1,  # type: ignore[attr-defined]
                                   metadata={"schema_version": "1"})]
    t, seq = 10, 0
    for kind, size, dt in ops:
        t += dt
        if kind in ("msg", "msg2"):
            cid = channels[-1] if kind == "msg2" else channels[0]
            w.add_message(channel_id=cid, log_time=t, data=rnd.randbytes(size), publish_time=t + 1,  # type: ignore[attr-defined]
                          sequence=seq)
            seq += 1
        elif kind == "flush":
            w.flush()  # type: ignore[attr-defined]
        elif kind == "schema":
            sid = w.register_schema(name=f"missionlog.S{size}", encoding="jsonschema", data=b"{}")  # type: ignore[attr-defined]
            channels.append(w.register_channel(topic=f"/c{len(channels)}", message_encoding="json",  # type: ignore[attr-defined]
                                               schema_id=sid, metadata={}))
        else:
            w.add_metadata(f"m{size}", {str(i): "x" * i for i in range(size % 4)})  # type: ignore[attr-defined]
    w.finish()  # type: ignore[attr-defined]


def _reference(ops: list[tuple[str, int, int]], seed: int, compression: str, chunk_size: int) -> bytes:
    buf = io.BytesIO()
    ref = Writer(buf, chunk_size=chunk_size, compression=_MCAP_COMPRESSION[compression],
                 index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True, use_chunking=True,
                 use_statistics=True, use_summary_offsets=True, enable_crcs=True, enable_data_crcs=True)
    _drive(ref, ops, seed)
    return buf.getvalue()


def _ours(ops: list[tuple[str, int, int]], seed: int, compression: str, chunk_size: int, **kw: object) -> bytes:
    buf = io.BytesIO()
    _drive(McapWriter(buf, compression=compression, chunk_size=chunk_size, **kw), ops, seed)  # type: ignore[arg-type]
    return buf.getvalue()


@settings(max_examples=60, deadline=None)
@given(ops=st.lists(_op, max_size=60), seed=st.integers(0, 2**16),
       compression=st.sampled_from(["zstd", "lz4", "none"]), chunk_size=st.sampled_from([300, 4096, 1 << 26]))
def test_same_bytes_as_the_mcap_library(ops: list[tuple[str, int, int]], seed: int, compression: str,
                                        chunk_size: int) -> None:
    """With mcap's level-3 zstd, every byte equals what ``mcap.writer.Writer`` writes for the same calls."""
    ours = _ours(ops, seed, compression, chunk_size, zstd_level=3)
    assert ours == _reference(ops, seed, compression, chunk_size)


@settings(max_examples=30, deadline=None)
@given(ops=st.lists(_op, max_size=60), seed=st.integers(0, 2**16), chunk_size=st.sampled_from([300, 1 << 26]))
def test_default_zstd_is_read_back_by_both_mcap_readers(ops: list[tuple[str, int, int]], seed: int,
                                                        chunk_size: int) -> None:
    """The default (small-window) zstd chunks: both mcap readers see exactly the messages written."""
    data = _ours(ops, seed, "zstd", chunk_size)
    expected = _reference(ops, seed, "none", chunk_size)  # same records, uncompressed
    for reader_cls in (SeekingReader, NonSeekingReader):
        got = [(c.topic, m.sequence, m.log_time, m.data) for _, c, m in
               reader_cls(io.BytesIO(data), validate_crcs=True).iter_messages(log_time_order=False)]
        want = [(c.topic, m.sequence, m.log_time, m.data) for _, c, m in
                reader_cls(io.BytesIO(expected), validate_crcs=True).iter_messages(log_time_order=False)]
        assert got == want
    summary = SeekingReader(io.BytesIO(data)).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == sum(1 for k, _, _ in ops if k in ("msg", "msg2"))


def test_data_section_crc_covers_magic_to_last_data_record() -> None:
    """Data End holds crc32 of every byte before it (MCAP spec), so corruption is detectable."""
    data = _ours([("msg", 50, 1), ("flush", 0, 0), ("msg", 10, 1)], 1, "none", 1 << 20)
    summary = SeekingReader(io.BytesIO(data)).get_summary()
    assert summary is not None
    # The Data End record (opcode 0x0F, length 4) sits just before the summary.
    footer_start = len(data) - 8 - (1 + 8 + 20)
    summary_start = int.from_bytes(data[footer_start + 9: footer_start + 17], "little")
    data_end = summary_start - (1 + 8 + 4)
    assert data[data_end] == 0x0F
    crc = int.from_bytes(data[data_end + 9: data_end + 13], "little")
    assert crc == zlib.crc32(data[:data_end]) != 0


def test_writes_reach_the_file_only_on_flush(tmp_path: Path) -> None:
    """Nothing is written between flushes, so a crash leaves the file on a record boundary."""
    path = tmp_path / "x.mcap"
    with open(path, "wb", buffering=0) as stream:
        w = McapWriter(stream, compression="zstd")
        w.start(library="t")
        sid = w.register_schema("s", "jsonschema", b"{}")
        cid = w.register_channel("/a", "json", sid)
        w.flush()
        after_start = path.stat().st_size
        w.add_message(cid, 5, b"x" * 1000, 5, 0)
        assert path.stat().st_size == after_start  # still pending
        w.flush()
        assert path.stat().st_size > after_start
        w.finish()
    messages = list(NonSeekingReader(path.open("rb")).iter_messages())
    assert [m.data for _, _, m in messages] == [b"x" * 1000]


def test_small_zstd_window_still_decodes_large_chunks() -> None:
    """The small-window compressor handles chunks far larger than its window (streamed back intact)."""
    payload = random.Random(3).randbytes(1000) * 512  # 512 kB in one message, repeats 1 kB apart
    buf = io.BytesIO()
    w = McapWriter(buf, compression="zstd")
    w.start()
    sid = w.register_schema("s", "jsonschema", b"{}")
    cid = w.register_channel("/a", "json", sid)
    w.add_message(cid, 1, payload, 1, 0)
    w.finish()
    (_, _, m), = SeekingReader(io.BytesIO(buf.getvalue()), validate_crcs=True).iter_messages()
    assert m.data == payload
    assert len(buf.getvalue()) < len(payload) // 50  # the window still finds the repeats


def test_bad_compression_is_rejected() -> None:
    with pytest.raises(ValueError, match="compression"):
        McapWriter(io.BytesIO(), compression="gzip")  # type: ignore[arg-type]
