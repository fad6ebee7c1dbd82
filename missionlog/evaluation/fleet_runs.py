"""Fleet episodes (``evaluate search --aircraft``) on an engine: local processes or Ray.

``planner.fleet.evaluate`` defines a fleet episode and its table and knows nothing of engines; it
takes a runner (the ids to fly -> their outcomes). This one cuts the ids into batches for a
:class:`~missionlog.evaluation.executors.BatchExecutor`, ships the cases, starts, truth and
settings to each worker once (a worker builds its problems and policies once, and a forked local
worker inherits the parent's), and yields each outcome as its batch finishes. An episode that
fails is reported with its id after the others finished (:class:`EvaluationFailed`): those are
in the results file, and a rerun flies only what is missing.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterator, Mapping, Sequence
from typing import Any

from missionlog.evaluation.executors import BatchExecutor, make_batches
from missionlog.evaluation.executors.base import Shared, auto_batch_size, worker_cache
from missionlog.evaluation.runs import EpisodeFailure, EvaluationFailed
from planner.fleet.evaluate import FleetEpisodeId, FleetEpisodes, FleetOutcome

_KEY = "fleet"


def _fleet_item(shared: Mapping[str, Any], cache: dict, key: Hashable, item: FleetEpisodeId) -> FleetOutcome:
    """Worker side: one fleet episode (the worker's problems and policies built once, then cached)."""
    episodes = cache.get(_KEY)
    if episodes is None:
        episodes = cache[_KEY] = FleetEpisodes(shared["cases"], shared["starts"], shared["truth"], shared["settings"])
    return episodes.run(*item)


class EngineFleetRunner:
    """A fleet runner (``planner.fleet.evaluate.FleetRunner``) on ``engine``, ``batch_size`` episodes a
    batch (default: a few batches a worker)."""

    def __init__(self, engine: BatchExecutor, batch_size: int | None = None) -> None:
        self.engine, self.batch_size = engine, batch_size

    def __call__(self, episodes: FleetEpisodes, ids: Sequence[FleetEpisodeId]) -> Iterator[FleetOutcome]:
        """The outcomes of ``ids`` as their batches finish; EvaluationFailed after the rest if any failed."""
        shared = Shared({"cases": episodes.cases, "starts": episodes.starts, "truth": episodes.truth,
                         "settings": episodes.settings})
        worker_cache(shared.token)[_KEY] = episodes  # this process, and forked workers, reuse what it built
        size = self.batch_size or auto_batch_size(len(ids), self.engine.parallelism)
        failures: list[EpisodeFailure] = []
        for batch in self.engine.run(_fleet_item, shared, make_batches([(_KEY, list(ids))], size)):
            for res in batch.results:
                if res.ok:
                    yield res.value
                else:
                    r, s, run, planner, k = res.item
                    failures.append(EpisodeFailure({"aircraft": k}, (r, s, run, planner), res.error))
        if failures:
            failures.sort(key=lambda f: (str(f.values), str(f.episode)))
            raise EvaluationFailed(failures)
