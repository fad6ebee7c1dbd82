"""Reading recordings: ``iter_mission`` yields typed messages in the total order, upcast to today.

A finished file is read through its summary (chunk index, so a time window skips whole
chunks); an unfinished ``.part`` only with ``allow_incomplete=True``, by scanning its complete
chunks (what ``missionlog recover`` keeps). Grids are not decoded until asked for, so reading
stays cheap (see ``missionlog bench``: ``mcap_read_msgs_per_s``).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from missionlog.core.errors import CorruptRecordingError, IntegrityError, RecordingError, one_line
from missionlog.log import _mcap
from missionlog.log.envelope import Envelope
from missionlog.log.integrity import IntegrityChecker
from missionlog.log.raw import read_mcap_bytes  # noqa: E402 - re-exported: readers import it from here
from missionlog.log.schemas import MODELS, MissionOutcome, MissionStart, schema_version
from missionlog.log.schemas.base import LogModel
from missionlog.log.topics import MISSION_OUTCOME, MISSION_START, SIM_TRUTH
from missionlog.log.upcast import UPCASTERS, UpcastRegistry
from missionlog.log.writer import METADATA_NAME

M = TypeVar("M", bound=LogModel)
_Decoder = Callable[[bytes, int], LogModel]


def _load(path: str | Path) -> bytes:
    """The whole file (:func:`read_mcap_bytes`) with a header that parses."""
    buf = read_mcap_bytes(path)
    try:
        _mcap.parse_header(buf)
    except _mcap.McapFormatError as exc:
        raise RecordingError(f"{Path(path)}: not an MCAP file ({exc})") from None
    return buf


def _make_decoder(path: Path, schema: _mcap.SchemaRecord, channel: _mcap.ChannelRecord,
                  upcasters: UpcastRegistry) -> _Decoder:
    """A function bytes -> model for one channel: direct validation when current, else upcast."""
    model = MODELS.get(schema.name)
    if model is None:
        raise RecordingError(f"{path}: {channel.topic}: unknown schema {schema.name!r} (newer missionlog?)")
    if channel.message_encoding != "json":
        raise RecordingError(f"{path}: {channel.topic}: message encoding {channel.message_encoding!r}, not json")
    current = schema_version(model)
    logged = channel.metadata.get("schema_version")
    topic = channel.topic

    def fail(err: Exception, seq: int, data: bytes = b"") -> RecordingError:
        # A payload of a known schema that does not validate (a value out of range, a wrong type,
        # not JSON) is a value read from the recording that cannot be trusted: an integrity failure
        # naming the step when the payload says it, never "bad input".
        return IntegrityError(f"{path}: integrity: {topic} {_where(data, seq)}: {one_line(err)}")

    if current is None or logged == str(current):
        validate_json = model.__pydantic_validator__.validate_json  # model_validate_json minus its wrapper

        def decode(data: bytes, seq: int) -> LogModel:
            try:
                return validate_json(data)
            except ValidationError as err:
                raise fail(err, seq, data) from None

        return decode

    def decode_old(data: bytes, seq: int) -> LogModel:
        try:
            payload: Any = json.loads(data)
        except ValueError as err:
            raise fail(err, seq) from None
        if not isinstance(payload, dict):
            raise IntegrityError(f"{path}: integrity: {topic} message {seq}: payload is not a JSON object")
        try:
            return model.model_validate(upcasters.upcast(schema.name, payload, current))
        except ValidationError as err:
            raise fail(err, seq, data) from None

    return decode_old


def _where(data: bytes, seq: int) -> str:
    """``step K (message SEQ)`` when the bad payload names its step, else ``message SEQ``."""
    try:
        step = json.loads(data).get("step") if data else None
    except (ValueError, AttributeError, RecursionError):
        step = None
    if isinstance(step, int) and not isinstance(step, bool) and 0 <= step < 1 << 63:
        return f"step {step} (message {seq})"
    return f"message {seq}"


@dataclass
class _Scan:
    """State of a pass over a file's records: schemas and channels seen, decoders built."""

    path: Path
    upcasters: UpcastRegistry
    topics: frozenset[str] | None
    schemas: dict[int, _mcap.SchemaRecord] = field(default_factory=dict)
    channels: dict[int, _mcap.ChannelRecord] = field(default_factory=dict)
    decoders: dict[int, _Decoder | None] = field(default_factory=dict)
    verify_crc: bool = False
    topic_of: dict[int, str] = field(default_factory=dict)  # channel id -> topic
    chunks: int = 0  # chunks decoded so far
    check: Callable[[Envelope], None] | None = None  # IntegrityChecker.check, called before each yield
    hidden: str | None = None  # a topic decoded and checked but not yielded (/mission/start, for the grid)

    def decoder(self, channel_id: int) -> _Decoder | None:
        """The channel's decoder, or None when its topic is filtered out."""
        dec = self.decoders.get(channel_id, False)
        if dec is not False:
            return dec  # type: ignore[return-value]
        channel = self.channels.get(channel_id)
        if channel is None:
            raise RecordingError(f"{self.path}: message on unknown channel {channel_id}")
        if self.topics is not None and channel.topic not in self.topics:
            self.decoders[channel_id] = None
            return None
        schema = self.schemas.get(channel.schema_id)
        if schema is None:
            raise RecordingError(f"{self.path}: {channel.topic}: unknown schema id {channel.schema_id}")
        dec = _make_decoder(self.path, schema, channel, self.upcasters)
        self.decoders[channel_id] = dec
        return dec

    def chunk_messages(self, buf: bytes, chunk: _mcap.ChunkRecord, start_ns: int, end_ns: int | None
                       ) -> Iterator[Envelope]:
        """Decode the messages of one chunk that fall in [start_ns, end_ns)."""
        data = _mcap.decompress_chunk(chunk, verify_crc=self.verify_crc)
        self.chunks += 1
        return self.loose_records(data, 0, len(data), start_ns, end_ns)

    def loose_records(self, buf: bytes, pos: int, end: int, start_ns: int, end_ns: int | None
                      ) -> Iterator[Envelope]:
        """Decode Schema/Channel/Message records of ``buf[pos:end]`` (chunk contents).

        The hot loop of reading: record framing and message headers are unpacked inline.
        """
        rec_head = _mcap.REC_HEADER.unpack_from
        msg_head = _mcap.MSG_HEADER.unpack_from
        hsize = _mcap.MESSAGE_HEADER_SIZE
        decoders = self.decoders
        check = self.check
        hidden = self.hidden
        topic_of = self.topic_of
        hi = end_ns if end_ns is not None else 1 << 64
        while pos < end:
            if pos + 9 > end:
                raise _mcap.McapFormatError(f"truncated record header at offset {pos}")
            op, length = rec_head(buf, pos)
            body = pos + 9
            pos = body + length
            if pos > end:
                raise _mcap.McapFormatError(f"truncated record (opcode {op:#x}) at offset {body - 9}")
            if op == _mcap.OP_MESSAGE:
                channel_id, seq, log_time, _ = msg_head(buf, body)
                if log_time < start_ns or log_time >= hi:
                    continue
                dec = decoders.get(channel_id, False)
                if dec is False:
                    dec = self.decoder(channel_id)
                if dec is None:
                    continue
                env = Envelope(topic_of[channel_id], log_time, seq, dec(buf[body + hsize : pos], seq))
                if check is not None:
                    check(env)
                    if env.topic == hidden:
                        continue
                yield env
            elif op == _mcap.OP_SCHEMA:
                rec = _mcap.parse_schema(buf, body, pos)
                self.schemas[rec.id] = rec
            elif op == _mcap.OP_CHANNEL:
                self.add_channel(_mcap.parse_channel(buf, body, pos))

    def add_channel(self, ch: _mcap.ChannelRecord) -> None:
        """Learn (or re-learn) a channel."""
        self.channels[ch.id] = ch
        self.topic_of[ch.id] = ch.topic
        self.decoders.pop(ch.id, None)


def iter_mission(
    path: str | Path,
    topics: Iterable[str] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
    *,
    allow_incomplete: bool = False,
    verify_crc: bool = True,
    checked: bool = True,
    upcasters: UpcastRegistry = UPCASTERS,
) -> Iterator[Envelope]:
    """Yield every message of the recording (only ``topics`` if given, log time in
    [start_ns, end_ns)) as :class:`Envelope` in the total order, upcast to the current schemas.

    RecordingError for a missing, non-MCAP, non-missionlog or (unless ``allow_incomplete``)
    unfinished file, or for a message that does not validate; CorruptRecordingError for a
    chunk whose CRC fails (``verify_crc``) or that cannot be decompressed; IntegrityError for a
    value out of range (``checked``: cells in the grid, steps strictly increasing, see
    :mod:`missionlog.log.integrity`).
    """
    p = Path(path)
    buf = _load(p)
    wanted = frozenset(topics) if topics is not None else None
    if checked and wanted is not None and MISSION_START not in wanted:
        # the grid of /mission/start is needed to range-check cells; it is read, not yielded
        return _iter_mission(p, buf, wanted | {MISSION_START}, start_ns, end_ns, allow_incomplete, verify_crc,
                             upcasters, checked=True, hidden=MISSION_START)
    return _iter_mission(p, buf, wanted, start_ns, end_ns, allow_incomplete, verify_crc, upcasters, checked=checked)


def _iter_mission(p: Path, buf: bytes, wanted: frozenset[str] | None, start_ns: int | None, end_ns: int | None,
                  allow_incomplete: bool, verify_crc: bool, upcasters: UpcastRegistry, *, checked: bool,
                  hidden: str | None = None) -> Iterator[Envelope]:
    """The messages of :func:`iter_mission` (each through an :class:`IntegrityChecker` when ``checked``)."""
    scan = _Scan(p, upcasters, wanted, verify_crc=verify_crc,
                 check=IntegrityChecker(p).check if checked else None, hidden=hidden)
    lo = start_ns if start_ns is not None else 0
    try:
        summary = _mcap.read_summary(buf)
    except _mcap.McapFormatError as exc:
        raise CorruptRecordingError(f"{p}: corrupt MCAP summary ({exc}); `missionlog recover` keeps the intact chunks") from None
    if summary is None:
        if not allow_incomplete:
            raise RecordingError(
                f"{p}: recording is not finished (no summary); run `missionlog recover {p} -o OUT.mcap`"
            )
        return _iter_linear(buf, scan, lo, end_ns)
    _require_missionlog(p, summary.schemas.values())
    scan.schemas.update(summary.schemas)
    for ch in summary.channels.values():
        scan.add_channel(ch)
    return _iter_indexed(buf, scan, summary, lo, end_ns)


def _iter_indexed(buf: bytes, scan: _Scan, summary: _mcap.Summary, lo: int, end_ns: int | None
                  ) -> Iterator[Envelope]:
    """Messages of a finished file, chunk by chunk through the chunk index."""
    rec_head = _mcap.REC_HEADER.unpack_from
    try:
        for idx in summary.chunk_indexes:
            if idx.message_end_time < lo or (end_ns is not None and idx.message_start_time >= end_ns):
                continue
            off = idx.chunk_start_offset
            stop = off + idx.chunk_length
            if stop > len(buf) or idx.chunk_length < 9:
                raise _mcap.McapFormatError(f"chunk index points past the file at offset {off}")
            op, length = rec_head(buf, off)
            if op != _mcap.OP_CHUNK or off + 9 + length != stop:
                raise _mcap.McapFormatError(f"chunk index points to offset {off}, which holds no chunk")
            yield from scan.chunk_messages(buf, _mcap.parse_chunk(buf, off, off + 9, stop), lo, end_ns)
    except _mcap.McapFormatError as exc:
        raise CorruptRecordingError(
            f"{scan.path}: corrupt MCAP ({exc}): the file is damaged, not a planner divergence; "
            f"`missionlog recover {scan.path} -o OUT.mcap` keeps the intact chunks") from None


def _require_missionlog(path: Path, schemas: Iterable[_mcap.SchemaRecord]) -> None:
    if not any(s.name == "missionlog.MissionStart" for s in schemas):
        raise RecordingError(f"{path}: an MCAP file, but not a missionlog recording (no /mission/start)")


def _iter_linear(buf: bytes, scan: _Scan, lo: int, end_ns: int | None) -> Iterator[Envelope]:
    """Messages of every complete chunk from the start, stopping quietly at a cut or bad chunk."""
    _, _, pos = _mcap.parse_header(buf)
    seen_start = False
    try:
        for op, body, stop in _mcap.records(buf, pos, len(buf)):
            if op == _mcap.OP_CHUNK:
                chunk = _mcap.parse_chunk(buf, pos, body, stop)
                envs = list(scan.chunk_messages(buf, chunk, lo, end_ns))
                if not seen_start:
                    _require_missionlog(scan.path, scan.schemas.values())
                    seen_start = True
                yield from envs
            elif op in (_mcap.OP_SCHEMA, _mcap.OP_CHANNEL, _mcap.OP_MESSAGE):
                yield from scan.loose_records(buf, pos, stop, lo, end_ns)
            elif op == _mcap.OP_DATA_END:
                break
            pos = stop
    except _mcap.McapFormatError:
        pass  # truncated or damaged tail: everything before it has been yielded
    if not seen_start:
        if not scan.schemas:
            raise RecordingError(f"{scan.path}: holds no complete chunk (nothing recorded yet)")
        _require_missionlog(scan.path, scan.schemas.values())


def read_messages(path: str | Path, topic: str, model: type[M] | None = None, **kwargs: Any) -> list[M]:
    """All messages of one topic, as models (checked against ``model`` when given)."""
    out: list[M] = []
    for env in iter_mission(path, topics=[topic], **kwargs):
        if model is not None and not isinstance(env.message, model):
            raise RecordingError(f"{path}: {topic} carries {type(env.message).__name__}, not {model.__name__}")
        out.append(env.message)  # type: ignore[arg-type]
    return out


def read_mission_start(path: str | Path, **kwargs: Any) -> MissionStart:
    """The recording's MissionStart (its first message)."""
    for env in iter_mission(path, topics=[MISSION_START], **kwargs):
        assert isinstance(env.message, MissionStart)
        return env.message
    raise RecordingError(f"{path}: no {MISSION_START} message")


def read_outcome(path: str | Path, **kwargs: Any) -> MissionOutcome | None:
    """The recording's MissionOutcome, or None when the mission did not end cleanly."""
    found = read_messages(path, MISSION_OUTCOME, MissionOutcome, **kwargs)
    return found[-1] if found else None


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """The MCAP metadata records (name -> key/values), e.g. ``["missionlog"]["scenario"]``."""
    return read_metadata_checked(path)[0]


def read_metadata_checked(path: str | Path) -> tuple[dict[str, dict[str, str]], str | None]:
    """The metadata records and, for integrity, what is wrong with their bytes (None: nothing).

    missionlog writes each metadata record to the byte (no bytes past its map, as MCAP would let a
    newer writer add) and the records walk cleanly from the header to Data End in a finished
    file; a record's length changed, or bytes added to it, is named here (``replay`` fails on it).
    """
    p = Path(path)
    buf = _load(p)
    out: dict[str, dict[str, str]] = {}
    problem: str | None = None
    _, _, pos = _mcap.parse_header(buf)
    reached_end = False
    try:
        for op, body, stop in _mcap.records(buf, pos, len(buf)):
            if op == _mcap.OP_METADATA:
                name, values, used = _mcap.parse_metadata_exact(buf, body, stop)
                out[name] = values
                if used != stop and problem is None:
                    problem = f"metadata record {name[:40]!r} holds {stop - used} bytes past its map"
            elif op == _mcap.OP_DATA_END:
                reached_end = True
                break
    except _mcap.McapFormatError as exc:
        if (_mcap.read_footer(buf) is not None) and problem is None:
            problem = f"the records do not walk to Data End ({exc})"
    if not reached_end and problem is None and (_mcap.read_footer(buf) is not None):
        problem = "the records do not walk to Data End"
    return out, problem


def topic_message_counts(path: str | Path) -> dict[str, int] | None:
    """Messages per topic from a finished file's statistics; None when it has none (unfinished, or written
    without them) or its summary cannot be read: then only reading the messages can tell."""
    p = Path(path)
    buf = _load(p)
    try:
        summary = _mcap.read_summary(buf)
    except _mcap.McapFormatError:
        return None
    if summary is None or summary.message_count is None:
        return None
    counts: dict[str, int] = {}
    for cid, ch in summary.channels.items():
        counts[ch.topic] = counts.get(ch.topic, 0) + summary.channel_message_counts.get(cid, 0)
    return counts


class TopicInfo(BaseModel):
    """One topic of a recording."""

    model_config = ConfigDict(extra="forbid")
    schema_name: str
    schema_version: int | None
    count: int


class RecordingInfo(BaseModel):
    """What ``missionlog info`` shows: topics, counts, time span, scenario, outcome."""

    model_config = ConfigDict(extra="forbid")
    path: str
    size_bytes: int
    finished: bool  # has its summary; False for a .part or a cut file (run recover)
    message_count: int
    chunk_count: int
    start_ns: int | None
    end_ns: int | None
    duration_s: float | None  # mission-clock span of the log times
    topics: dict[str, TopicInfo]
    mission_start: MissionStart | None
    outcome: MissionOutcome | None
    has_truth: bool


def summarize(path: str | Path) -> RecordingInfo:
    """Topics, counts, time span, mission start and outcome of a (finished or unfinished) recording."""
    p = Path(path)
    buf = _load(p)
    try:
        summary = _mcap.read_summary(buf)
    except _mcap.McapFormatError as exc:
        raise CorruptRecordingError(f"{p}: corrupt MCAP summary ({exc}); `missionlog recover` keeps the intact chunks") from None
    counts: dict[str, int] = {}
    start: MissionStart | None = None
    outcome: MissionOutcome | None = None
    lo: int | None = None
    hi: int | None = None
    if summary is None:  # scan the complete chunks, decoding everything once
        scan = _Scan(p, UPCASTERS, None)
        for env in _iter_linear(buf, scan, 0, None):
            counts[env.topic] = counts.get(env.topic, 0) + 1
            lo = env.log_time_ns if lo is None else lo
            hi = env.log_time_ns
            if isinstance(env.message, MissionStart) and start is None:
                start = env.message
            elif isinstance(env.message, MissionOutcome):
                outcome = env.message
        channels, schemas, n_chunks = scan.channels, scan.schemas, scan.chunks
    else:
        channels, schemas = summary.channels, summary.schemas
        for cid, n in summary.channel_message_counts.items():
            if cid in channels:
                counts[channels[cid].topic] = n
        n_chunks = summary.chunk_count if summary.chunk_count is not None else len(summary.chunk_indexes)
        if summary.message_count:
            lo, hi = summary.message_start_time, summary.message_end_time
        for env in iter_mission(p, topics=[MISSION_START, MISSION_OUTCOME]):
            if isinstance(env.message, MissionStart) and start is None:
                start = env.message
            elif isinstance(env.message, MissionOutcome):
                outcome = env.message
    topics: dict[str, TopicInfo] = {}
    for ch in channels.values():
        schema = schemas.get(ch.schema_id)
        version = ch.metadata.get("schema_version", "")
        topics[ch.topic] = TopicInfo(
            schema_name=schema.name if schema else "",
            schema_version=int(version) if version.isdigit() else None,
            count=counts.get(ch.topic, 0),
        )
    return RecordingInfo(
        path=str(p),
        size_bytes=len(buf),
        finished=summary is not None,
        message_count=sum(counts.values()),
        chunk_count=n_chunks,
        start_ns=lo,
        end_ns=hi,
        duration_s=None if lo is None or hi is None else (hi - lo) / 1e9,
        topics=dict(sorted(topics.items())),
        mission_start=start,
        outcome=outcome,
        has_truth=counts.get(SIM_TRUTH, 0) > 0,
    )


__all__ = [
    "METADATA_NAME",
    "RecordingInfo",
    "TopicInfo",
    "summarize",
    "iter_mission",
    "read_messages",
    "read_metadata",
    "read_mission_start",
    "read_outcome",
    "topic_message_counts",
]
