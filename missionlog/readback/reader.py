"""The one reader of a recording: every consumer outside the log reads a recording through :class:`Recording`.

``Recording(path, allow_incomplete=)`` opens nothing until asked; each question is one pass over the
topics it needs, through :func:`missionlog.log.iter_mission` (so the
:class:`~missionlog.log.integrity.IntegrityChecker` sees every message and every schema version the
log reads is upcast to today's). What it answers, typed:

- ``start`` (``/mission/start``, read once), ``inputs()`` (``/operator/input`` by index, accepted and
  rejected: ``accepted_inputs()``), ``revisions()`` (``/fusion/map`` by revision) and
  ``map_in_force(maps, step)`` (:func:`planner.engine.revision_in_force`), ``outcome()``;
- ``steps()``: a lazily iterated stream of :class:`LoggedStep` (planner step, observation, belief,
  POS and the location fix of each step), one step in memory at a time;
- ``messages(topics)``: the envelopes of a topic selection in log order, streamed (the Rerun export);
  ``read(topics)``: one pass grouped into :class:`Contents` (topic -> typed list, so a fleet's
  per-aircraft topics are one more key);
- ``truth()`` and ``/sim/truth`` in a selection only when asked (``truth=True``): replay never asks.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from missionlog.core.errors import RecordingError
from missionlog.log import iter_mission, topics
from missionlog.log.envelope import Envelope
from missionlog.log.reader import topic_message_counts
from missionlog.log.schemas import (
    FusionMap,
    LocationFix,
    MissionOutcome,
    MissionStart,
    OperatorInputMsg,
    PlannerBelief,
    PlannerStep,
    SearchPos,
    SimTruth,
    UasObservation,
)
from missionlog.log.schemas.base import LogModel
from planner.engine import revision_in_force

# The per-step topics :meth:`Recording.steps` groups, in the order a step logs them.
STEP_TOPICS: tuple[str, ...] = (topics.SEARCH_POS, topics.PLANNER_STEP, topics.UAS_OBSERVATION,
                                topics.PLANNER_BELIEF, topics.UAS_LOCATION)


class TruthNotAsked(ValueError):
    """A selection names ``/sim/truth`` without ``truth=True`` (a programming error, not bad input)."""


@dataclass
class LoggedStep:
    """What one planner step logged (a part is None when the selection left it out or the step lacks it)."""

    step: int
    planner: PlannerStep | None = None
    observation: UasObservation | None = None
    belief: PlannerBelief | None = None
    pos: SearchPos | None = None
    location: LocationFix | None = None  # the fix logged after the step's observation (it names no step)


@dataclass
class Contents:
    """One pass over a topic selection: ``/mission/start`` and each topic's messages in log order."""

    path: Path
    start: MissionStart
    by_topic: dict[str, list[LogModel]] = field(default_factory=dict)

    def of(self, topic: str) -> list[LogModel]:
        """The messages of ``topic`` in log order (empty when none was logged or it was not selected)."""
        return self.by_topic.get(topic, [])


def map_in_force(maps: Sequence[FusionMap], step: int) -> FusionMap | None:
    """The fused map revision in force at ``step`` (:func:`planner.engine.revision_in_force`), None before any."""
    ordered = sorted(maps, key=lambda m: (m.applies_from_step, m.revision))
    i = revision_in_force([m.applies_from_step for m in ordered], max(step, 0))
    return ordered[i] if i >= 0 else None


class Recording:
    """A recording on disk, read on demand (see the module docstring); RecordingError when it is not one."""

    def __init__(self, path: str | Path, *, allow_incomplete: bool = False) -> None:
        self.path = Path(path)
        self.allow_incomplete = allow_incomplete
        self._start: MissionStart | None = None

    # --- the stream every other question is built on ---------------------------------------------
    def messages(self, selection: Iterable[str] | None, *, truth: bool = False) -> Iterator[Envelope]:
        """The envelopes of the ``selection`` topics (None: every topic, ``/sim/truth`` only with ``truth``)
        in log order, each integrity-checked, streamed."""
        if selection is None:
            every = iter_mission(self.path, allow_incomplete=self.allow_incomplete)
            return every if truth else (env for env in every if env.topic != topics.SIM_TRUTH)
        wanted = _selection(selection)
        if topics.SIM_TRUTH in wanted and not truth:
            raise TruthNotAsked(f"{self.path}: {topics.SIM_TRUTH} is read only when asked (truth=True)")
        return iter_mission(self.path, topics=wanted, allow_incomplete=self.allow_incomplete)

    def read(self, selection: Iterable[str], *, truth: bool = False) -> Contents:
        """One pass over ``selection`` (``/mission/start`` always), grouped by topic in log order."""
        wanted = tuple(dict.fromkeys((topics.MISSION_START, *_selection(selection))))
        contents: Contents | None = None
        for env in self.messages(wanted, truth=truth):
            if contents is None:
                if not isinstance(env.message, MissionStart):
                    raise RecordingError(f"{self.path}: first message is {env.topic}, not {topics.MISSION_START}")
                self._start = env.message
                contents = Contents(self.path, env.message)
                continue
            contents.by_topic.setdefault(env.topic, []).append(env.message)
        if contents is None:
            raise RecordingError(f"{self.path}: no {topics.MISSION_START} message")
        return contents

    # --- typed questions -------------------------------------------------------------------------
    @property
    def start(self) -> MissionStart:
        """``/mission/start`` (read once, from the first chunk)."""
        if self._start is None:
            for env in self.messages([topics.MISSION_START]):
                assert isinstance(env.message, MissionStart)
                self._start = env.message
                break
            else:
                raise RecordingError(f"{self.path}: no {topics.MISSION_START} message")
        return self._start

    def inputs(self) -> list[OperatorInputMsg]:
        """Every ``/operator/input`` by ``input_index``, accepted and rejected (``accepted``, ``rejection_reason``)."""
        found = [m for m in self._topic(topics.OPERATOR_INPUT) if isinstance(m, OperatorInputMsg)]
        return sorted(found, key=lambda m: m.input_index)

    def accepted_inputs(self) -> list[OperatorInputMsg]:
        """The accepted operator inputs, by index."""
        return [m for m in self.inputs() if m.accepted]

    def revisions(self) -> list[FusionMap]:
        """Every fused map revision (``/fusion/map``), by revision."""
        found = [m for m in self._topic(topics.FUSION_MAP) if isinstance(m, FusionMap)]
        return sorted(found, key=lambda m: m.revision)

    def outcome(self) -> MissionOutcome | None:
        """The mission's outcome, or None when it did not end cleanly."""
        found = [m for m in self._topic(topics.MISSION_OUTCOME) if isinstance(m, MissionOutcome)]
        return found[-1] if found else None

    def truth(self) -> SimTruth | None:
        """The simulated target (``/sim/truth``), None for a real mission; only callers that may know it ask."""
        for env in self.messages([topics.SIM_TRUTH], truth=True):
            if isinstance(env.message, SimTruth):
                return env.message
        return None

    def has_truth(self) -> bool:
        """Whether the recording holds ``/sim/truth``."""
        for _ in self.messages([topics.SIM_TRUTH], truth=True):
            return True
        return False

    def has_topic(self, topic: str) -> bool:
        """Whether ``topic`` has messages, by the file's statistics (True when they cannot tell)."""
        try:
            counts = topic_message_counts(self.path)
        except RecordingError:
            return True
        return True if counts is None else counts.get(topic, 0) > 0

    def steps(self, parts: Iterable[str] = STEP_TOPICS) -> Iterator[LoggedStep]:
        """The logged steps in order, lazily: one :class:`LoggedStep` a step, with the ``parts`` topics."""
        asked = set(parts)
        if not asked <= set(STEP_TOPICS):
            raise ValueError(f"parts: {sorted(asked - set(STEP_TOPICS))} are not step topics {STEP_TOPICS}")
        wanted = tuple(p for p in STEP_TOPICS if p in asked)
        current: LoggedStep | None = None
        for env in self.messages(wanted):
            msg = env.message
            if isinstance(msg, LocationFix):
                if current is not None:
                    current.location = msg
                continue
            step = int(msg.step)  # type: ignore[attr-defined]
            if current is not None and step != current.step:
                yield current
                current = None
            if current is None:
                current = LoggedStep(step)
            _put(current, msg)
        if current is not None:
            yield current

    def _topic(self, topic: str) -> list[LogModel]:
        """The messages of one topic, in log order."""
        return [env.message for env in self.messages([topic])]


def _selection(selection: Iterable[str]) -> tuple[str, ...]:
    """The topics of a selection (a lone string is a mistake: it would select its characters)."""
    if isinstance(selection, str):
        raise ValueError(f"topics: a list of topics, not the string {selection!r}")
    return tuple(selection)


def _put(step: LoggedStep, msg: LogModel) -> None:
    """File ``msg`` under its part of ``step``."""
    if isinstance(msg, PlannerStep):
        step.planner = msg
    elif isinstance(msg, UasObservation):
        step.observation = msg
    elif isinstance(msg, PlannerBelief):
        step.belief = msg
    elif isinstance(msg, SearchPos):
        step.pos = msg


def open_recording(path: str | Path, *, allow_incomplete: bool = False) -> Recording:
    """A :class:`Recording` of ``path`` (nothing is read until asked)."""
    return Recording(path, allow_incomplete=allow_incomplete)


__all__ = ["STEP_TOPICS", "Contents", "LoggedStep", "Recording", "TruthNotAsked", "map_in_force",
           "open_recording"]
