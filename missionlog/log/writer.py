"""``MissionWriter``: record a mission as an MCAP file, crash-safely and byte-for-byte reproducibly.

The file is written to ``<path>.part``; :meth:`MissionWriter.flush_step` closes the chunk in
progress and flushes it to the OS after every planner step, so a SIGKILL loses at most the step
in flight (``missionlog recover`` turns the .part into a valid file); :meth:`finish` writes the
summary and renames the .part onto ``path``. Log times come from the mission clock
(``start_ns + step * step_seconds * 1e9``), bumped by 1 ns per message within a step, so that
they strictly increase; nothing in the file depends on wall time.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from types import TracebackType
from typing import Literal

from missionlog import __version__
from missionlog.core.errors import InputError, OutputPathError, RecordingError
from missionlog.core.outputs import create_exclusive, naming, replace_onto
from missionlog.log._mcap_write import McapWriter
from missionlog.log.attachments import SCENARIO_ATTACHMENT, ZIP_MEDIA_TYPE
from missionlog.log.envelope import Envelope
from missionlog.log.schemas import MODELS, MissionStart, schema_bytes, schema_name, schema_version
from missionlog.log.schemas.base import LogModel
from missionlog.log.topics import MISSION_START, expected_model

LIBRARY = f"missionlog {__version__}"  # MCAP header library string: names the writing version
METADATA_NAME = "missionlog"  # MCAP metadata record holding the mission start
PART_SUFFIX = ".part"
_COMPRESSION = ("lz4", "none", "zstd")


def part_path(path: str | Path) -> Path:
    """Where a recording of ``path`` is written until it is finished."""
    p = Path(path)
    return p.with_name(p.name + PART_SUFFIX)


def mission_metadata(start: MissionStart) -> dict[str, str]:
    """The ``missionlog`` MCAP metadata of a recording (string values, sorted keys)."""
    meta = {
        "mission_start": start.model_dump_json(),
        "planner": start.planner,
        "preset": start.preset,
        "scenario": start.scenario_name,
        "scenario_hash": start.scenario_hash,
        "software_version": start.software_version,
    }
    if start.source_recording_hash:
        meta["source_recording_hash"] = start.source_recording_hash
    return dict(sorted(meta.items()))


_N, _I, _MINUS = ord("N"), ord("I"), ord("-")


class FiniteJson(bytes):
    """JSON bytes whose encoder checked every number in them finite: the writer skips its scan for NaN.

    For the per-step encoders (``missionlog.mission.step_json``, ``missionlog.mission.pos``), which
    know each float they format and mark their bytes so only when all of them are finite; plain
    ``bytes`` are scanned as always. Anything that takes bytes takes these (a subclass)."""

    __slots__ = ()


def _may_hold_non_finite(data: bytes) -> bool:
    """True when compact JSON ``data`` may hold a bare NaN/Infinity/-Infinity (confirm by parsing).

    Such a token always follows ``:``, ``,`` or ``[``; those bytes are found with memchr, while
    a plain search for "NaN" crawls through base64 grids (13 us for one 44 x 59 grid). Text dense
    in separators (an input's vertices, a revision's GeoJSON: 1.5 ms for 3000 commas this way) is
    searched for "NaN" and "Infinity" instead (70 us there): every bare token holds one of them."""
    if data.count(b",") * 32 > len(data):
        return b"NaN" in data or b"Infinity" in data
    end = len(data) - 1
    for sep in b":,[":
        i = data.find(sep)
        while i != -1 and i < end:
            c = data[i + 1]
            if c == _N or c == _I or (c == _MINUS and data[i + 2: i + 3] == b"I"):
                return True
            i = data.find(sep, i + 1)
    return False


def step_time_ns(start_ns: int, step_seconds: float, step: int) -> int:
    """Mission-clock time of the start of ``step``: ``start_ns + step * step_seconds * 1e9`` (rounded)."""
    return int(start_ns) + round(step * (step_seconds * 1e9))


def _reject_non_finite(topic: str, data: bytes) -> None:
    """InputError when the JSON holds a bare NaN/Infinity (text that merely says so is fine)."""

    def bad(constant: str) -> float:
        raise InputError(f"message: {topic} message holds a non-finite number ({constant})")

    json.loads(data, parse_constant=bad)


class MissionWriter:
    """Writes one mission: ``start(MissionStart)``, ``write(topic, msg, step=k)``..., ``finish()``.

    As a context manager a clean exit finishes the file; an exception leaves the ``.part``
    (complete chunks only, recoverable) and propagates.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        compression: Literal["zstd", "lz4", "none"] = "zstd",
        fsync: bool = False,
        chunk_size: int = 64 * 1024 * 1024,
        force: bool = False,
    ) -> None:
        if compression not in _COMPRESSION:
            raise InputError(f"compression: {compression!r} is not one of {list(_COMPRESSION)}")
        self.path = Path(path)
        self.part_path = part_path(self.path)
        self._compression: Literal["zstd", "lz4", "none"] = compression
        self._fsync = fsync
        self._force = force  # discard a .part left by an earlier run (else refuse: recover it)
        self._chunk_size = chunk_size  # large: chunks close at flush_step, not mid-step
        self._stream = None
        self._writer: McapWriter | None = None
        self._channels: dict[str, tuple[int, type[LogModel]]] = {}
        self._schemas: dict[type[LogModel], int] = {}
        self._sequence = 0
        self._last_ns = -1
        self._last_step = 0
        self._start_ns = 0
        self._step_seconds = 1.0
        self._state: Literal["new", "open", "finished", "aborted"] = "new"

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self, mission_start: MissionStart, *, scenario_zip: bytes | None = None) -> Envelope:
        """Open ``<path>.part``, write the header, the metadata, the scenario attachment (the zip
        :func:`missionlog.area.archive.pack_scenario` made, when given) and ``/mission/start`` (step 0)."""
        if self._state != "new":
            raise RecordingError(f"{self.path}: start() called twice")
        if not isinstance(mission_start, MissionStart):
            raise InputError(f"mission_start: expected MissionStart, got {type(mission_start).__name__}")
        try:
            self.part_path.parent.mkdir(parents=True, exist_ok=True)
            if self._force and os.path.lexists(self.part_path) and not os.path.isdir(self.part_path):
                os.unlink(self.part_path)  # the name only: a symlink's target is never touched
            # A new file, never an existing one or a link (O_EXCL | O_NOFOLLOW): a .part left by
            # a crash holds a mission only `recover` can save.
            fd = create_exclusive(self.part_path)
        except FileExistsError:
            raise OutputPathError(
                f"-o: {str(self.part_path)!r} exists (a crashed or interrupted recording); save it with "
                f"`missionlog recover {self.part_path} -o OTHER.mcap`, or pass --force to discard it") from None
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot write ({exc.strerror})") from None
        # Unbuffered: the writer hands each step's bytes to the OS in one write.
        self._stream = os.fdopen(fd, "wb", buffering=0)  # noqa: SIM115 - closed in finish/abort
        self._writer = McapWriter(self._stream, compression=self._compression, chunk_size=self._chunk_size)
        self._writer.start(profile="", library=LIBRARY)
        meta = mission_metadata(mission_start)
        if scenario_zip is not None:
            meta["scenario_attachment"] = SCENARIO_ATTACHMENT  # its content hash is scenario_hash
        self._writer.add_metadata(METADATA_NAME, dict(sorted(meta.items())))
        if scenario_zip is not None:
            self._writer.add_attachment(SCENARIO_ATTACHMENT, ZIP_MEDIA_TYPE, scenario_zip,
                                        log_time=mission_start.start_ns, create_time=mission_start.start_ns)
        self._start_ns = mission_start.start_ns
        self._step_seconds = mission_start.step_seconds
        self._state = "open"
        env = self.write(MISSION_START, mission_start, step=0)
        self.flush_step()
        return env

    def finish(self) -> Path:
        """Close the last chunk, write the summary, rename ``.part`` onto ``path``; returns ``path``."""
        if self._state == "finished":
            return self.path
        self._require_open()
        assert self._writer is not None and self._stream is not None
        try:
            self._writer.finish()
            os.fsync(self._stream.fileno())
        except OSError as exc:
            raise naming(exc, self.part_path) from None
        self._stream.close()
        try:
            replace_onto(self.part_path, self.path)  # never over a symlink or device that appeared meanwhile
        except OutputPathError as exc:
            self._state = "aborted"
            raise OutputPathError(f"-o: {exc}; the recording is kept as {str(self.part_path)!r}") from None
        self._state = "finished"
        return self.path

    def abort(self) -> None:
        """Stop without finishing: drop the chunk in flight, keep the ``.part`` as it is on disk."""
        if self._state != "open":
            return
        assert self._stream is not None
        self._stream.close()  # unbuffered: only what flush_step wrote is on disk
        self._state = "aborted"

    def __enter__(self) -> MissionWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None and self._state == "open":
            self.finish()
        else:
            self.abort()

    # --- writing ---------------------------------------------------------------------------
    @property
    def sequence(self) -> int:
        """Sequence number the next message will get."""
        return self._sequence

    @property
    def last_log_time_ns(self) -> int:
        """Log time of the last message written (-1 before any)."""
        return self._last_ns

    def step_time_ns(self, step: int) -> int:
        """Mission-clock time of the start of ``step``: ``start_ns + step * step_seconds * 1e9``."""
        return step_time_ns(self._start_ns, self._step_seconds, step)

    def write(
        self,
        topic: str,
        message: LogModel,
        *,
        step: int | None = None,
        log_time_ns: int | None = None,
    ) -> Envelope:
        """Append ``message`` on ``topic`` at the mission clock of ``step`` (or at ``log_time_ns``).

        With neither, the message goes 1 ns after the previous one. Times are bumped by 1 ns as
        needed to strictly increase; a step earlier than the last one, or an explicit time not
        after the last one, is an InputError.
        """
        self._require_open()
        t, last_step = self._next_time(step, log_time_ns)
        data = message.__pydantic_serializer__.to_json(message)  # = model_dump_json().encode(), one copy less
        seq = self._append(topic, type(message), data, t, last_step)
        return Envelope(topic, t, seq, message)

    def write_json(self, topic: str, model: type[LogModel], data: bytes, *, step: int) -> None:
        """Append ``data``, the JSON of one ``model`` message, on ``topic`` at the clock of ``step``.

        For encoders that produce exactly the model's JSON without building it
        (:class:`missionlog.mission.step_json.StepEncoder`); the same checks as :meth:`write` apply to
        the topic, the time and non-finite numbers.
        """
        self._require_open()
        t, last_step = self._next_time(step, None)
        self._append(topic, model, data, t, last_step)

    def _next_time(self, step: int | None, log_time_ns: int | None) -> tuple[int, int]:
        """(log time of the next message, the step it belongs to); InputError on a step or time going back."""
        last_step = self._last_step
        if log_time_ns is not None:
            if step is not None:
                raise InputError("log_time_ns: give step or log_time_ns, not both")
            t = int(log_time_ns)
            if t <= self._last_ns:
                raise InputError(f"log_time_ns: {t} is not after the previous message ({self._last_ns})")
        elif step is not None:
            if step < self._last_step:
                raise InputError(f"step: {step} is before the last step written ({self._last_step})")
            last_step = step
            t = max(self.step_time_ns(step), self._last_ns + 1)
        else:
            t = self._last_ns + 1
        if t < 0:
            raise InputError(f"log_time_ns: {t} is negative")
        return t, last_step

    def _append(self, topic: str, model: type[LogModel], data: bytes, t: int, last_step: int) -> int:
        """Check ``data`` for non-finite numbers, add it to the chunk; returns its sequence number."""
        assert self._writer is not None
        if type(data) is not FiniteJson and _may_hold_non_finite(data):
            _reject_non_finite(topic, data)
        channel_id = self._channel(topic, model)
        seq = self._sequence
        self._writer.add_message(channel_id=channel_id, log_time=t, data=data, publish_time=t, sequence=seq)
        self._sequence += 1
        self._last_ns = t
        self._last_step = last_step
        return seq

    def flush_step(self) -> None:
        """Close the chunk in progress and hand it to the OS (fsync too when asked): call per step."""
        self._require_open()
        assert self._writer is not None and self._stream is not None
        try:
            self._writer.flush()
            if self._fsync:
                os.fsync(self._stream.fileno())
        except OSError as exc:  # a full disk names the recording's .part (exit 1; recover it)
            raise naming(exc, self.part_path) from None

    # --- internals -------------------------------------------------------------------------
    def _require_open(self) -> None:
        if self._state != "open":
            raise RecordingError(f"{self.path}: writer is {self._state}, not open (call start() first)")

    def _channel(self, topic: str, model: type[LogModel]) -> int:
        """Channel id of ``topic`` (carrying ``model``), registering schema and channel on first use."""
        known = self._channels.get(topic)
        if known is not None:
            if known[1] is not model:
                raise InputError(f"topic: {topic} carries {known[1].__name__}, not {model.__name__}")
            return known[0]
        expected = expected_model(topic)
        if expected is not None and model is not expected:
            raise InputError(f"topic: {topic} must carry {expected.__name__}, not {model.__name__}")
        name = schema_name(model)
        if MODELS.get(name) is not model:
            raise InputError(f"message: {model.__name__} is not a registered missionlog message model")
        if not topic.startswith("/"):
            raise InputError(f"topic: {topic!r} must start with '/'")
        assert self._writer is not None
        schema_id = self._schemas.get(model)
        if schema_id is None:
            schema_id = self._writer.register_schema(name=name, encoding="jsonschema", data=schema_bytes(model))
            self._schemas[model] = schema_id
        version = schema_version(model)
        metadata = {"schema_version": str(version)} if version is not None else {}
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding="json", schema_id=schema_id, metadata=metadata
        )
        self._channels[topic] = (channel_id, model)
        return channel_id

