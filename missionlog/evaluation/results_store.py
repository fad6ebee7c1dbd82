"""``--results FILE.jsonl``: every finished episode appended as one JSON line; reruns resume from it.

Line 1 is a header naming the settings that decide an episode's outcome (scenario and its
content hash, fused features, preset, base overrides, sweep keys, seed, lawnmower mode, step cap,
missionlog version); a file with other settings is refused (InputError, exit 2). Each further line
is one episode: rescuer, start, run, planner, seed, outcome, steps, reward, plus what the table
needs to be rebuilt exactly (reward per step, baseline score, target, the sweep values ``set``).
The selection (rescuers, starts, runs, planners) may differ between runs: more runs extend a file.

Lines are written whole with one ``write`` on an ``O_APPEND`` descriptor and flushed, so a
process killed at any point leaves at most one partial last line; it is skipped with a warning
(and a newline is written before the next line, so nothing already in the file is overwritten).
Every other line is validated as strictly as a new result (:class:`ResultLine`: exact JSON types,
finite numbers, no negative count, the outcome agreeing with ``found``, the file's sweep keys) and
no episode may appear twice; a line that fails is refused naming its number (InputError, exit 2),
never used and never silently replaced.
The file is locked (``flock``) while an evaluation uses it: two runs never append at once. The lock's
descriptor is never inherited: ``O_CLOEXEC`` for programs started from here, and closed in every
forked child (``os.register_at_fork``), so a worker process can never keep the lock alive.
"""

from __future__ import annotations

import fcntl
import json
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from missionlog.core.errors import InputError, validation_message
from missionlog.core.outputs import naming
from planner.evaluate import EpisodeOutcome
from planner.fleet.evaluate import FleetOutcome

FORMAT = "missionlog.results"
VERSION = 1
EpisodeKey = tuple[str, int, str, int, str]  # (set as canonical JSON, rescuer, start, run, planner)
_LOCK_FDS: set[int] = set()  # descriptors of the results files open (and locked) in this process


def _close_inherited_locks() -> None:
    """In a forked child: close the parent's results-file descriptors (the lock stays the parent's)."""
    for fd in list(_LOCK_FDS):
        try:
            os.close(fd)
        except OSError:
            pass
    _LOCK_FDS.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_inherited_locks)


def canonical(obj: Any) -> str:
    """Canonical JSON (sorted keys, no spaces): how settings and sweep values are compared."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def outcome_record(outcome: EpisodeOutcome, *, values: Mapping[str, Any], seed: int, mission_seed: int) -> dict:
    """The JSON line of one episode (the issue's fields first, then what rebuilding needs)."""
    return {
        "rescuer": outcome.rescuer,
        "start": outcome.start,
        "run": outcome.run,
        "planner": outcome.planner,
        "seed": seed,
        "outcome": outcome.end_reason or ("found" if outcome.found else "not_found"),
        "steps": outcome.steps,
        "reward": outcome.discounted_reward,
        "found": outcome.found,
        "reward_per_step": outcome.reward_per_step,
        "baseline_score_per_step": outcome.baseline_score_per_step,
        "target": list(outcome.target),
        "mission_seed": mission_seed,
        "wall_s": outcome.wall_s,
        "set": dict(values),
        "pos_curve": list(outcome.pos_curve),  # cumulative POS every planner.evaluate.POS_EVERY steps
        **({"fleet": {"aircraft": outcome.aircraft, "found_by": outcome.found_by, "flown_steps": list(outcome.flown_steps),
                      "sorties": list(outcome.sorties)}} if isinstance(outcome, FleetOutcome) else {}),
    }


_REMOVE_LINE = "not a result as missionlog writes it: remove the line to run that episode again, or use another file"
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
Probability = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
Count = Annotated[int, Field(ge=0)]


class FleetFields(BaseModel):
    """A fleet episode's own fields (``evaluate search --aircraft``): its fleet size, who found, per aircraft
    the steps flown and the sorties launched."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)

    aircraft: Annotated[int, Field(ge=1, le=16)]
    found_by: Annotated[str, Field(min_length=1)] | None
    flown_steps: tuple[Count, ...]
    sorties: tuple[Count, ...]

    @model_validator(mode="after")
    def _one_entry_an_aircraft(self) -> FleetFields:
        for name in ("flown_steps", "sorties"):
            if len(getattr(self, name)) != self.aircraft:
                raise ValueError(f"{name}: {len(getattr(self, name))} entries for {self.aircraft} aircraft")
        return self


class ResultLine(BaseModel):
    """One episode line, validated as strictly as a new result (JSON types exact: no "5" for 5, no 1
    for true, no NaN; counts not negative; the outcome agreeing with ``found``)."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)

    rescuer: Count
    start: Annotated[str, Field(min_length=1)]
    run: Count
    planner: Annotated[str, Field(min_length=1)]
    seed: Count
    outcome: Literal["found", "battery", "max_steps", "not_found"]
    steps: Count
    reward: FiniteFloat
    found: bool
    reward_per_step: FiniteFloat
    baseline_score_per_step: FiniteFloat
    target: tuple[Count, Count]
    mission_seed: Count
    wall_s: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    set: dict[str, Any]
    pos_curve: tuple[Probability, ...] = ()
    fleet: FleetFields | None = None

    @model_validator(mode="after")
    def _found_is_the_outcome(self) -> ResultLine:
        if self.found != (self.outcome == "found"):
            raise ValueError(f"found is {str(self.found).lower()} but the outcome is {self.outcome!r}")
        if self.fleet is not None and "aircraft" in self.set and self.set["aircraft"] != self.fleet.aircraft:
            raise ValueError(f"set: aircraft {self.set['aircraft']!r} is not fleet.aircraft {self.fleet.aircraft}")
        if self.fleet is not None and (self.fleet.found_by is not None) != self.found:
            raise ValueError(f"fleet.found_by is {self.fleet.found_by!r} but found is {str(self.found).lower()}")
        return self

    def episode(self) -> EpisodeOutcome:
        """The EpisodeOutcome this line holds."""
        return outcome_of(self.model_dump())


def outcome_of(rec: Mapping[str, Any]) -> EpisodeOutcome:
    """The EpisodeOutcome of a line (exact floats: JSON keeps Python floats' shortest repr); a
    FleetOutcome for a fleet episode's line."""
    fleet = rec.get("fleet")
    cls, extra = EpisodeOutcome, {}
    if fleet is not None:
        cls, extra = FleetOutcome, {"aircraft": int(fleet["aircraft"]), "found_by": fleet["found_by"],
                                    "flown_steps": tuple(int(x) for x in fleet["flown_steps"]),
                                    "sorties": tuple(int(x) for x in fleet["sorties"])}
    return cls(
        rescuer=int(rec["rescuer"]),
        start=str(rec["start"]),
        run=int(rec["run"]),
        planner=str(rec["planner"]),
        target=(int(rec["target"][0]), int(rec["target"][1])),
        found=bool(rec["found"]),
        steps=int(rec["steps"]),
        discounted_reward=float(rec["reward"]),
        reward_per_step=float(rec["reward_per_step"]),
        baseline_score_per_step=float(rec["baseline_score_per_step"]),
        wall_s=float(rec["wall_s"]),
        end_reason=str(rec["outcome"]),
        pos_curve=tuple(float(x) for x in rec.get("pos_curve", ())),
        **extra,
    )


def episode_key(values: Mapping[str, Any], outcome: EpisodeOutcome) -> EpisodeKey:
    return (canonical(dict(values)), outcome.rescuer, outcome.start, outcome.run, outcome.planner)


def _first_difference(theirs: Mapping[str, Any], ours: Mapping[str, Any]) -> str:
    for key in sorted(set(theirs) | set(ours)):
        if canonical(theirs.get(key)) != canonical(ours.get(key)):
            return f"{key} is {canonical(theirs.get(key))} there, {canonical(ours.get(key))} here"
    return "the header differs"


@dataclass
class ResultsStore:
    """An open results file: the episodes already in it, and an append handle (locked)."""

    path: Path
    settings: dict[str, Any]
    done: dict[EpisodeKey, EpisodeOutcome] = field(default_factory=dict)
    damaged_lines: int = 0
    _fd: int = -1

    @classmethod
    def open(cls, path: str | Path, settings: Mapping[str, Any]) -> ResultsStore:
        """Create ``path`` with a header, or read and check an existing one (InputError on mismatch)."""
        path = Path(path)
        if path.suffix != ".jsonl":
            raise InputError(f"--results: {str(path)!r} must end in .jsonl")
        if path.exists() and not path.is_file():
            raise InputError(f"--results: {str(path)!r} is not a regular file")
        settings = json.loads(canonical(dict(settings)))
        store = cls(path=path, settings=settings)
        try:
            fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
                         | getattr(os, "O_CLOEXEC", 0), 0o666)
        except OSError as exc:
            raise InputError(f"--results: cannot open {str(path)!r}: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise InputError(f"--results: {str(path)!r} is in use by another evaluation") from None
        store._fd = fd
        _LOCK_FDS.add(fd)
        try:
            store._load()
        except BaseException:
            store.close()
            raise
        return store

    def _load(self) -> None:
        """Read the header (or write it to an empty file) and every whole episode line."""
        with open(self._fd, "rb", closefd=False) as fh:
            fh.seek(0)
            data = fh.read()
        if not data:
            self._write({"format": FORMAT, "version": VERSION, "settings": self.settings})
            return
        lines = data.split(b"\n")
        if not data.endswith(b"\n"):
            self.damaged_lines += 1  # a partial last line (a killed writer): skipped, kept
            lines, data_tail = lines[:-1], True
        else:
            lines, data_tail = lines[:-1], False
        self._check_header(lines[0] if lines else b"")
        first_line: dict[EpisodeKey, int] = {}
        for number, raw in enumerate(lines[1:], start=2):
            line = self._parse_line(number, raw)
            if line is None:
                continue
            outcome = line.episode()
            key = episode_key(line.set, outcome)
            if key in first_line:
                raise InputError(f"--results: {str(self.path)!r} line {number}: episode (rescuer {outcome.rescuer}, "
                                 f"start {outcome.start!r}, run {outcome.run}, planner {outcome.planner!r}, set "
                                 f"{key[0]}) is already on line {first_line[key]}; {_REMOVE_LINE}")
            first_line[key] = number
            self.done[key] = outcome
        if data_tail:
            print(f"missionlog: warning: {self.path}: the last line is incomplete; skipped", file=sys.stderr)
            os.write(self._fd, b"\n")

    def _parse_line(self, number: int, raw: bytes) -> ResultLine | None:
        """Line ``number`` validated as strictly as a new result; None (skipped, with a warning) for a
        line cut short by a killed writer (not JSON); InputError naming the line for anything else."""
        try:
            line = ResultLine.model_validate_json(raw)
        except ValidationError as exc:
            if any(e.get("type") == "json_invalid" for e in exc.errors()):
                self.damaged_lines += 1
                print(f"missionlog: warning: {self.path}: line {number} is incomplete (a killed run); skipped",
                      file=sys.stderr)
                return None
            raise InputError(f"--results: {str(self.path)!r} line {number}: {validation_message(exc)}; "
                             f"{_REMOVE_LINE}") from None
        if (self.settings.get("fleet") is not None) != (line.fleet is not None):
            what = "missing in a fleet evaluation's file" if line.fleet is None else "only in a fleet evaluation's file"
            raise InputError(f"--results: {str(self.path)!r} line {number}: fleet: {what}; {_REMOVE_LINE}")
        keys = self.settings.get("sweep_keys")
        if isinstance(keys, list) and sorted(line.set) != sorted(keys):
            raise InputError(f"--results: {str(self.path)!r} line {number}: set: keys {sorted(line.set)} are not "
                             f"the file's sweep keys {sorted(keys)}; {_REMOVE_LINE}")
        return line

    def _check_header(self, raw: bytes) -> None:
        try:
            head = json.loads(raw)
        except ValueError:
            head = None
        if not isinstance(head, dict) or head.get("format") != FORMAT:
            raise InputError(f"--results: {str(self.path)!r} is not a missionlog results file")
        if head.get("version") != VERSION:
            raise InputError(f"--results: {str(self.path)!r} has version {head.get('version')!r}; "
                             f"this missionlog reads version {VERSION}")
        theirs = head.get("settings") or {}
        if canonical(theirs) != canonical(self.settings):
            raise InputError(f"--results: {str(self.path)!r} was written with other settings "
                             f"({_first_difference(theirs, self.settings)}); use another file")

    def _write(self, obj: Mapping[str, Any]) -> None:
        data = memoryview((canonical(obj) + "\n").encode("utf-8"))
        try:
            while data:  # a short write (a size limit reached mid-line) is continued, so it raises
                data = data[os.write(self._fd, data):]
        except OSError as exc:  # a full disk names the results file (exit 1)
            raise naming(exc, self.path) from None

    def has(self, values: Mapping[str, Any], rescuer: int, start: str, run: int, planner: str) -> bool:
        return (canonical(dict(values)), rescuer, start, run, planner) in self.done

    def get(self, values: Mapping[str, Any], rescuer: int, start: str, run: int, planner: str) -> EpisodeOutcome:
        return self.done[(canonical(dict(values)), rescuer, start, run, planner)]

    def append(self, outcome: EpisodeOutcome, *, values: Mapping[str, Any], seed: int, mission_seed: int) -> None:
        """Append one finished episode (one write: whole line or, if killed mid-call, a partial one)."""
        self._write(outcome_record(outcome, values=values, seed=seed, mission_seed=mission_seed))
        self.done[episode_key(values, outcome)] = outcome

    def close(self) -> None:
        if self._fd >= 0:
            try:
                os.fsync(self._fd)
            except OSError:
                pass
            _LOCK_FDS.discard(self._fd)
            os.close(self._fd)  # releases the lock
            self._fd = -1

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
