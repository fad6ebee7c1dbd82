"""The observation sources of a live mission, by name: each one module and one registration.

A source (:class:`ObservationSourceType`) brings what ``missionlog live`` needs of it: its name
(a ``--sensor`` choice), its settings section (a pydantic model, recorded under
``/mission/start`` ``settings.live``), the CLI flags that fill it (:meth:`~ObservationSourceType.add_arguments`,
:meth:`~ObservationSourceType.settings_from_args`), the planner's sensor model it implies
(``planner_overrides``, unless ``--set`` gives one), what it records and how it is opened for a
flight (:meth:`~ObservationSourceType.open`, before the recording exists) and built into the
engine's :class:`planner.engine.ObservationSource` once the mission starts.

What a source records decides how replay reads it back: a source whose ``records_reports`` is
true logs each step's reports on ``/uas/observation`` (``source`` = its name, ``reports`` =
:class:`~missionlog.log.schemas.vehicle.DetectionRecord` list), and replay re-judges the step's
observation from them with :func:`missionlog.mission.sensing.combine`; a source that records no
reports is trusted as logged (replay follows the logged observations); ``simulated`` sources
are the mission's simulated sensor against the target drawn and logged on ``/sim/truth``.

Sources, in this order: the built-ins (:data:`BUILTIN_SOURCES`: ``sim``, ``detections``), the
entry-point group ``missionlog.observation_sources`` of installed packages (the object is the
source), and :func:`register_source` at run time. Unknown or clashing names raise
:class:`~missionlog.core.errors.InputError` with one line naming the flag.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import re
from collections.abc import Callable, Iterator, Mapping
from contextlib import ExitStack
from dataclasses import dataclass, field
from importlib import metadata
from typing import IO, Any, ClassVar

from pydantic import BaseModel, ConfigDict, ValidationError

from missionlog.core.errors import InputError, validation_error_to_input_error
from missionlog.log.schemas.vehicle import DetectionRecord
from planner.engine import ObservationSource

ENTRY_POINT_GROUP = "missionlog.observation_sources"

# name -> "module:attribute" of the source (imported on first use)
BUILTIN_SOURCES: dict[str, str] = {
    "sim": "missionlog.live.sensors.sim:SOURCE",
    "detections": "missionlog.live.sensors.detections:SOURCE",
}

_NAME = re.compile(r"^[a-z][a-z0-9_-]{0,63}$")
_RUNTIME: dict[str, ObservationSourceType] = {}


class NoSettings(BaseModel):
    """The settings section of a source that has none (recorded as nothing)."""

    model_config = ConfigDict(extra="forbid", frozen=True)


@dataclass(frozen=True)
class SensorContext:
    """What a source may use to open itself for one flight (before the recording exists).

    ``stack`` closes what it opens (in reverse order, after the mission); ``stdin`` is the lines of
    standard input (when a flag of the source says ``stdin``; None: there is none, as in the console); ``foxglove`` is true when a Foxglove
    viewer is served, whose ``/uas/detection`` publishes go to :attr:`OpenedSensor.push`.
    """

    stack: ExitStack
    stdin: IO[str] | Iterator[str] | None = None
    foxglove: bool = False


@dataclass(frozen=True)
class SensorRun:
    """What a source's engine part may use during the mission.

    ``beliefs`` has ``.belief``, the engine's belief before the step's update
    (:class:`missionlog.live.parts.BeliefTracker`); ``stop`` the mission's stop flag (``is_set()``);
    ``on_report(step, record)`` is told of each report taken (the CLI prints rejections) or None.
    """

    beliefs: Any
    stop: Any
    on_report: Callable[[int, DetectionRecord], None] | None = None


@dataclass
class OpenedSensor:
    """A source opened for one flight: how to build its engine part, what it records, what it tells.

    ``build(run)`` gives the engine's observation source (None: the mission's simulated sensor
    against the ``/sim/truth`` target); ``reports`` is filled per step with the reports taken, what
    ``/uas/observation`` records (None: the source records none); ``urls`` are the addresses it
    bound (printed when everything is open); ``push`` takes a report line published in Foxglove on
    ``/uas/detection`` (None: such publishes are refused).
    """

    build: Callable[[SensorRun], ObservationSource | None]
    reports: dict[int, list[DetectionRecord]] | None = None
    urls: dict[str, str] = field(default_factory=dict)
    push: Callable[[str], None] | None = None


class ObservationSourceType:
    """An observation source of ``missionlog live`` (see the module docstring); subclass and register it."""

    name: ClassVar[str] = ""
    help: ClassVar[str] = ""  # one line for ``--sensor``'s help
    settings_model: ClassVar[type[BaseModel]] = NoSettings
    planner_overrides: ClassVar[Mapping[str, float]] = {}  # the planner's sensor model unless --set gives one
    records_reports: ClassVar[bool] = False  # /uas/observation carries its reports: replay re-judges them
    simulated: ClassVar[bool] = False  # the simulated sensor against /sim/truth

    def add_arguments(self, group: Any) -> None:
        """Add this source's flags to ``missionlog live``'s "sensor and inputs" argument group."""

    def settings_from_args(self, args: argparse.Namespace) -> BaseModel:
        """This source's settings from the parsed flags (InputError naming the flag when bad)."""
        return self.settings_model()

    def settings_from_options(self, opts: Any) -> BaseModel:
        """The settings when a caller of ``fly_live`` gave none (``LiveOptions.sensor_settings`` None)."""
        return self.settings_model()

    def check(self, settings: BaseModel, opts: Any) -> None:
        """InputError naming the flag when ``settings`` conflict with the other live options."""

    def settings_json(self, settings: BaseModel) -> dict[str, Any]:
        """What ``/mission/start`` records of ``settings`` (under ``settings.live``, beside ``sensor``)."""
        return settings.model_dump(mode="json")

    def open(self, settings: BaseModel, ctx: SensorContext) -> OpenedSensor:
        """Open the source for one flight (its feeds, before the recording exists); InputError when it cannot."""
        raise NotImplementedError(f"observation source {self.name!r} has no open()")


def build_part(source: ObservationSourceType, opened: OpenedSensor, run: SensorRun) -> ObservationSource | None:
    """``opened.build(run)``, checked against what ``source`` says of itself (InputError naming it when not):
    a ``simulated`` source builds no part, any other one does; ``records_reports`` has ``opened.reports``."""
    part = opened.build(run)
    where = f"observation source {source.name!r}"
    if source.simulated != (part is None):
        raise InputError(f"{where}: " + ("is simulated but built an observation source" if source.simulated
                                          else "built no observation source (only a simulated one may not)"))
    if source.records_reports != (opened.reports is not None):
        raise InputError(f"{where}: records_reports is {source.records_reports} but its opened reports are "
                         f"{'None' if opened.reports is None else 'a dict'}")
    if part is not None and not callable(getattr(part, "observe", None)):
        raise InputError(f"{where}: {type(part).__name__} has no observe(step, state, problem)")
    return part


def _check_name(name: Any, where: str) -> None:
    if not isinstance(name, str) or not _NAME.match(name):
        raise InputError(f"{where}: observation source name {name!r} must be lower-case letters, digits, '_' or '-' "
                         "(a letter first)")


def _load(target: str, where: str) -> ObservationSourceType:
    """The source object at ``module:attribute`` (InputError naming ``where`` when it cannot be loaded)."""
    module, _, attr = target.partition(":")
    try:
        obj = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise InputError(f"{where}: cannot load {target!r} ({exc})") from None
    return _checked_source(obj, where)


def _checked_source(obj: Any, where: str) -> ObservationSourceType:
    """``obj`` when it is a source (an instance of :class:`ObservationSourceType`, or such a class: instantiated)."""
    if isinstance(obj, type) and issubclass(obj, ObservationSourceType):
        obj = obj()
    if not isinstance(obj, ObservationSourceType):
        raise InputError(f"{where}: {obj!r} is not an ObservationSourceType")
    _check_name(obj.name, where)
    if not (isinstance(obj.settings_model, type) and issubclass(obj.settings_model, BaseModel)):
        raise InputError(f"{where}: settings_model of {obj.name!r} must be a pydantic model class")
    return obj


@functools.cache
def _entry_points() -> dict[str, str]:
    """The ``missionlog.observation_sources`` entry points of the installed packages: name -> target."""
    found: dict[str, str] = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        where = f"entry point {ep.name!r} ({ENTRY_POINT_GROUP})"
        _check_name(ep.name, where)
        if ep.name in BUILTIN_SOURCES:
            raise InputError(f"{where}: {ep.name!r} is a built-in observation source; choose another name")
        found[ep.name] = ep.value
    return found


def register_source(source: ObservationSourceType | type[ObservationSourceType], *, replace: bool = False
                    ) -> ObservationSourceType:
    """Register ``source`` at run time under its ``name`` (InputError on a clash unless ``replace``)."""
    src = _checked_source(source, "register_source")
    if src.name in BUILTIN_SOURCES or src.name in _entry_points():
        raise InputError(f"register_source: {src.name!r} is already an observation source; choose another name")
    if src.name in _RUNTIME and not replace:
        raise InputError(f"register_source: {src.name!r} is already registered (replace=True to replace it)")
    _RUNTIME[src.name] = src
    return src


def unregister_source(name: str) -> None:
    """Forget a source registered at run time (the built-ins and entry points stay)."""
    _RUNTIME.pop(name, None)


def source_names() -> tuple[str, ...]:
    """Every observation source's name: the built-ins, the entry points, the runtime registrations."""
    return (*BUILTIN_SOURCES, *sorted(set(_entry_points()) - set(BUILTIN_SOURCES)), *sorted(_RUNTIME))


@functools.cache
def _builtin(name: str) -> ObservationSourceType:
    return _load(BUILTIN_SOURCES[name], f"observation source {name!r}")


@functools.cache
def _from_entry_point(name: str) -> ObservationSourceType:
    where = f"entry point {name!r} ({ENTRY_POINT_GROUP})"
    src = _load(_entry_points()[name], where)
    if src.name != name:
        raise InputError(f"{where}: the source it names is called {src.name!r}; the entry point's name must be its name")
    return src


def refresh_entry_points() -> None:
    """Read the installed packages' entry points again (they are read once a process)."""
    _entry_points.cache_clear()
    _from_entry_point.cache_clear()


def get_source(name: str, where: str = "--sensor") -> ObservationSourceType:
    """The source called ``name`` (InputError naming ``where`` when there is none)."""
    if name in BUILTIN_SOURCES:
        return _builtin(name)
    if name in _RUNTIME:
        return _RUNTIME[name]
    if name in _entry_points():
        return _from_entry_point(name)
    raise InputError(f"{where}: unknown observation source {name!r} (known: {', '.join(source_names())})")


def source_dests(source: ObservationSourceType) -> frozenset[str]:
    """The argparse destinations of the flags ``source`` adds (what a caller of its flags may accept)."""
    probe = argparse.ArgumentParser(add_help=False)
    source.add_arguments(probe.add_argument_group(source.name))
    return frozenset(vars(probe.parse_args([])))


def source_settings(name: str, section: Mapping[str, Any] | None, where: str = "sensor_settings",
                    name_where: str = "sensor") -> BaseModel:
    """Source ``name``'s settings from a JSON section (its defaults when None); InputError naming the field
    (``name_where`` for an unknown source, ``where`` and the field path for a bad section)."""
    model = get_source(name, name_where).settings_model
    try:
        return model.model_validate(dict(section or {}))
    except ValidationError as err:
        raise validation_error_to_input_error(err, where) from None


def settings_of_flags(model: type[BaseModel], values: Mapping[str, Any], flags: Mapping[str, str]) -> BaseModel:
    """``model(**values)``; a bad value is an InputError naming its flag (``flags``: field -> flag)."""
    try:
        return model(**values)
    except ValidationError as err:
        first = err.errors()[0] if err.errors() else {}
        loc = first.get("loc", ())
        field_name = str(loc[0]) if loc else ""
        prefix = flags.get(field_name, field_name)
        rest = ".".join(str(p) for p in loc[1:])
        msg = str(first.get("msg", "invalid")).removeprefix("Value error, ")
        raise InputError(f"{prefix}: {rest + ': ' if rest else ''}{msg}") from None
