"""Table II evaluations on an engine, with a results store and sweeps (``evaluate search``).

``planner.evaluate`` defines an episode and the table; this module decides where the episodes
run (``missionlog.evaluation.executors``: local processes or Ray), skips those already in a results file,
appends each new one as it finishes, and evaluates every combination of a sweep against the
same targets. The table depends only on the seed and the settings: outcomes are reassembled in
the canonical order (``planner.evaluate.assemble_evaluation``) whatever order they arrive in.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from missionlog.core.errors import InputError, MissionlogError
from missionlog.core.progress import progress_bar
from missionlog.evaluation.executors import BatchExecutor, make_batches
from missionlog.evaluation.executors.base import Shared, auto_batch_size, worker_cache
from missionlog.evaluation.results_store import ResultsStore
from planner.errors import PlannerConfigError
from planner.evaluate import (
    EpisodeId,
    EpisodeOutcome,
    EvaluationSettings,
    RescuerCase,
    SearchEvaluation,
    assemble_evaluation,
    episode_ids,
    mission_seed,
    prepare_episodes,
    run_episodes,
)
from planner.presets import settings_for

Cell = tuple[int, int]


@dataclass(frozen=True)
class Combination:
    """One point of a sweep: the swept ``values`` and the full settings they give (an
    ``EvaluationSettings``, or a fleet evaluation's ``FleetEvaluationSettings``)."""

    values: dict[str, Any]
    settings: Any

    def label(self) -> str:
        """``key=value, ...`` (``base`` without a sweep)."""
        return ", ".join(f"{k}={v}" for k, v in self.values.items()) or "base"


def sweep_combinations(base: EvaluationSettings, sweep: Sequence[tuple[str, Sequence[Any]]]) -> list[Combination]:
    """The Cartesian product of the swept values (keys in the order given) over ``base``.

    Each combination's overrides are ``base.overrides`` plus its values; every one is checked
    with the preset now (InputError naming ``--sweep``, the key and the value).
    """
    if not sweep:
        return [Combination({}, base)]
    keys = [k for k, _ in sweep]
    if len(set(keys)) != len(keys):
        raise InputError("--sweep: a key is swept twice")
    for key in keys:
        if key in base.overrides:
            raise InputError(f"--sweep: {key} is also given with --set; give it in one place")
    out = []
    for combo in itertools.product(*(list(vals) for _, vals in sweep)):
        values = dict(zip(keys, combo, strict=True))
        overrides = {**base.overrides, **values}
        try:
            settings_for(base.preset, overrides)
        except PlannerConfigError as exc:
            shown = ", ".join(f"{k}={v}" for k, v in values.items())
            raise InputError(f"--sweep: {shown}: {exc}") from None
        out.append(Combination(values, base.model_copy(update={"overrides": overrides})))
    return out


@dataclass(frozen=True)
class EpisodeFailure:
    """An episode that did not finish: its id, its combination and why."""

    values: dict[str, Any]
    episode: EpisodeId
    error: str

    def line(self) -> str:
        rescuer, start, run, planner = self.episode
        where = f" [{', '.join(f'{k}={v}' for k, v in self.values.items())}]" if self.values else ""
        return f"episode (rescuer {rescuer}, start {start}, run {run}, planner {planner}){where}: {self.error}"


class EvaluationFailed(MissionlogError):
    """Some episodes failed; the others finished (and are in the results file, if any)."""

    def __init__(self, failures: list[EpisodeFailure]) -> None:
        self.failures = failures
        more = f" (and {len(failures) - 1} more)" if len(failures) > 1 else ""
        super().__init__(f"{failures[0].line()}{more}")


@dataclass
class SearchRun:
    """Every combination's evaluation, and how the work went."""

    combinations: list[Combination]
    evaluations: list[SearchEvaluation]
    ran: int = 0  # episodes run now
    resumed: int = 0  # episodes taken from the results file
    engine: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0


def _episode_item(shared: Mapping[str, Any], cache: dict, key: Hashable, item: EpisodeId) -> EpisodeOutcome:
    """Worker side: one episode of combination ``key`` (its problems and policies cached per worker)."""
    episodes = cache.get(key)
    if episodes is None:
        episodes = cache[key] = prepare_episodes(shared["cases"], shared["starts"], shared["truth"],
                                                 shared["settings"][key])
    return run_episodes(episodes, [item])[0]


def _work_list(runners: list[Any], store: ResultsStore | None, combos: list[Combination]
               ) -> tuple[list[tuple[int, list[EpisodeId]]], dict[int, list[EpisodeOutcome]]]:
    """Episodes still to run, grouped by (planner, combination), POMCP first; and those already done."""
    done: dict[int, list[EpisodeOutcome]] = {i: [] for i in range(len(combos))}
    todo: dict[tuple[str, int], list[EpisodeId]] = {}
    for i, (runner, combo) in enumerate(zip(runners, combos, strict=True)):
        for eid in episode_ids(runner):
            if store is not None and store.has(combo.values, *eid):
                done[i].append(store.get(combo.values, *eid))
            else:
                todo.setdefault((eid[3], i), []).append(eid)
    planners = list(dict.fromkeys(p for p, _ in todo))
    groups = [(i, todo[(p, i)]) for p in planners for i in range(len(combos)) if (p, i) in todo]
    return groups, done


def evaluate_combinations(
    cases: Sequence[RescuerCase],
    starts: Mapping[str, Cell],
    truth: Any,
    combos: list[Combination],
    engine: BatchExecutor,
    *,
    store: ResultsStore | None = None,
    batch_size: int | None = None,
    progress: bool = False,
) -> SearchRun:
    """Run every combination's missing episodes on ``engine``; one progress bar over all of them.

    Raises EvaluationFailed (after the rest finished) when an episode failed.
    """
    runners = [prepare_episodes(cases, starts, truth, c.settings) for c in combos]
    groups, done = _work_list(runners, store, combos)
    n_todo = sum(len(ids) for _, ids in groups)
    n_done = sum(len(v) for v in done.values())
    size = batch_size or auto_batch_size(n_todo, engine.parallelism)
    batches = make_batches(groups, size)
    shared = Shared({"cases": list(cases), "starts": dict(starts), "truth": runners[0].truth,
                     "settings": {i: c.settings for i, c in enumerate(combos)}})
    cache = worker_cache(shared.token)  # this process (and forked workers) reuse the runners built here
    cache.update(dict(enumerate(runners)))
    failures: list[EpisodeFailure] = []
    t0 = time.perf_counter()
    with progress_bar(n_todo + n_done, initial=n_done, enabled=progress) as bar:
        for batch in engine.run(_episode_item, shared, batches):
            combo = combos[int(batch.key)]  # type: ignore[arg-type]
            for res in batch.results:
                if not res.ok:
                    failures.append(EpisodeFailure(combo.values, tuple(res.item), res.error))  # type: ignore[arg-type]
                    continue
                done[int(batch.key)].append(res.value)  # type: ignore[arg-type]
                if store is not None:
                    r, s, run, _ = res.item
                    store.append(res.value, values=combo.values, seed=combo.settings.seed,
                                 mission_seed=mission_seed(combo.settings.seed, r, s, run))
            bar.update(len(batch.results))
    wall = time.perf_counter() - t0
    if failures:
        failures.sort(key=lambda f: (str(f.values), str(f.episode)))
        raise EvaluationFailed(failures)
    info = engine.describe()
    evals = [assemble_evaluation(runner, done[i], wall_s=wall, workers=int(info.get("workers", 1)))
             for i, runner in enumerate(runners)]
    return SearchRun(combos, evals, ran=n_todo, resumed=n_done, engine=info, wall_s=wall)
