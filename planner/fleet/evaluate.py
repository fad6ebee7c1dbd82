"""Table II per fleet size: the same episodes (targets, mission seeds) flown by K = 1, 2, 4 ... aircraft.

An episode is one (rescuer, start, run) as in :mod:`planner.evaluate` (the same target and mission
seed for every planner and every fleet size: the comparisons are paired), flown by K identical
aircraft launched from the start with ``endurance_steps`` of battery each, ``swap_steps`` on the
ground between sorties and ``sorties`` batteries (None: as many as the mission clock allows).
Per fleet size the table is :func:`planner.evaluate.summarize`'s (localization, reward per step,
mean steps to find, POS at fixed steps, p-values against the reference), plus minutes
(``step_minutes`` per step). Across sizes: the scaling efficiency eta_K = T_1 / (K * T_K) of the
mean steps to find, per planner, per rescuer and on the average row; and coordinated against
independent planning on time to find (a paired Wilcoxon signed-rank test, an unfound target
counting as the step limit + 1).

Two planners that fly the same single-aircraft planner with one aircraft (``fleet_pomcp`` and
``independent`` are both ``pomcp``: :data:`planner.fleet.registry.ONE_AIRCRAFT`) fly their K = 1
episodes once; the second's are the first's, copied (``settings.one_aircraft_copies``).
"""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator
from scipy import stats

from planner.config import PlannerSettings, validation_message
from planner.errors import PlannerConfigError
from planner.evaluate import (
    POS_EVERY,
    POS_STEPS,
    EpisodeOutcome,
    EvaluationSettings,
    RescuerCase,
    SearchEvaluation,
    draw_run_target,
    mission_seed,
    summarize,
)
from planner.fleet.episode import fleet_problems, run_fleet_episode
from planner.fleet.registry import build_fleet_policy, check_fleet_planner, one_aircraft_planner
from planner.fleet.spec import identical_fleet
from planner.presets import settings_for
from planner.registry import PlannerContext
from planner.search_theory import look_window

Cell = tuple[int, int]
COORDINATED, INDEPENDENT = "fleet_pomcp", "independent"
# the coordinated fleet planners, each tested against independent planning and against those before it
COORDINATED_PLANNERS: tuple[str, ...] = (COORDINATED, "fleet_wedges")


class FleetEvaluationSettings(BaseModel):
    """A Table II run per fleet size: planners, fleet sizes, batteries, runs, preset, seed."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    runs_per_start: int = Field(ge=1)
    planners: tuple[str, ...] = Field(min_length=1)
    aircraft: tuple[int, ...] = Field((1,), min_length=1, description="fleet sizes, e.g. (1, 2, 4)")
    reference: str | None = Field(None, description="None: fleet_lawnmower when run")
    preset: str = "default"
    overrides: dict[str, Any] = Field(default_factory=dict)
    seed: int = Field(0, ge=0)
    max_steps: int | None = Field(None, ge=1, description="the mission clock's step limit (default: config)")
    endurance_steps: int | None = Field(None, ge=1, description="battery of a sortie (default: battery_max)")
    swap_steps: int = Field(0, ge=0)
    sorties: int | None = Field(1, ge=1, description="batteries per aircraft (None: unlimited)")
    step_minutes: float | None = Field(None, gt=0, description="minutes of one step, for the minutes columns")

    @field_validator("planners")
    @classmethod
    def _known(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        if len(set(v)) != len(v):
            raise ValueError("planner names must be unique")
        for name in v:
            check_fleet_planner(name, "planners")
        return v

    @field_validator("aircraft")
    @classmethod
    def _sizes(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if len(set(v)) != len(v) or any(k < 1 or k > 16 for k in v):
            raise ValueError("fleet sizes must be distinct integers in 1..16")
        return tuple(sorted(v))

    @property
    def reference_planner(self) -> str | None:
        """The planner the others are compared with."""
        if self.reference is not None:
            return self.reference
        return "fleet_lawnmower" if "fleet_lawnmower" in self.planners else None

    def planner_settings(self) -> PlannerSettings:
        return settings_for(self.preset, self.overrides)

    def table_settings(self) -> EvaluationSettings:
        """The single-fleet-size settings :func:`planner.evaluate.summarize` reads (names not re-checked)."""
        return EvaluationSettings.model_construct(
            runs_per_start=self.runs_per_start, planners=self.planners, reference=self.reference_planner,
            preset=self.preset, overrides=dict(self.overrides), seed=self.seed, lawnmower_sketch_mode=None,
            max_steps=self.max_steps)


def fleet_settings_from(data: Mapping[str, Any]) -> FleetEvaluationSettings:
    """Validated settings; PlannerConfigError naming the field."""
    try:
        s = FleetEvaluationSettings.model_validate(dict(data))
    except PlannerConfigError:
        raise
    except ValidationError as err:
        raise PlannerConfigError(validation_message(err)) from None
    if s.reference is not None and s.reference not in s.planners:
        raise PlannerConfigError(f"reference: {s.reference!r} is not among the planners {list(s.planners)}")
    return s


@dataclass(frozen=True)
class FleetOutcome(EpisodeOutcome):
    """An episode outcome with its fleet size and how many steps each aircraft flew."""

    aircraft: int = 1
    found_by: str | None = None
    flown_steps: tuple[int, ...] = ()
    sorties: tuple[int, ...] = ()


def fleet_pos(config: Any, prior: np.ndarray, looks: Sequence[Sequence[Cell]], horizon: int) -> np.ndarray:
    """(horizon + 1,) cumulative POS after each step's looks (``looks[t]``: the cells seen at step t)."""
    miss = np.ones(prior.shape, dtype=np.float64)
    out = np.zeros(horizon + 1, dtype=np.float64)
    pos = 0.0
    for t in range(1, horizon + 1):
        for cell in looks[t - 1] if t - 1 < len(looks) else ():
            r, c, p = look_window(config, cell, prior.shape)
            m = miss[r, c]
            pos += float(np.sum(prior[r, c] * m * p))
            miss[r, c] = m * (1.0 - p)
        out[t] = min(pos, 1.0)
    return out


class FleetEpisodes:
    """Builds problems and fleet policies lazily (per process) and runs one fleet episode."""

    def __init__(self, cases: Mapping[int, RescuerCase], starts: Mapping[str, Cell], truth: np.ndarray,
                 settings: FleetEvaluationSettings) -> None:
        self.cases, self.starts, self.truth, self.settings = dict(cases), dict(starts), truth, settings
        self.planner_settings = settings.planner_settings()
        self._built: dict[tuple[int, str, str, int], Any] = {}

    def fleet(self, start: str, k: int) -> Any:
        s, cfg = self.settings, self.planner_settings.search
        return identical_fleet(k, self.starts[start], s.endurance_steps or cfg.battery_max,
                               swap_steps=s.swap_steps, sorties=s.sorties)

    def built(self, rescuer: int, start: str, planner: str, k: int) -> tuple[Any, list[Any], Any]:
        key = (rescuer, start, planner, k)
        if key not in self._built:
            case, fleet = self.cases[rescuer], self.fleet(start, k)
            problems = fleet_problems(case.reward, fleet, self.planner_settings.search)
            ctxs = [PlannerContext.of(p, visit_cells=case.visit_cells, sketch_polygons=case.sketch_polygons,
                                      reward_sd=case.reward_sd) for p in problems]
            self._built[key] = (fleet, problems, build_fleet_policy(planner, problems, self.planner_settings, ctxs))
        return self._built[key]

    def check_planners(self) -> None:
        """Build every planner once (first rescuer, start and fleet size): PlannerConfigError naming a bad
        setting (a plug-in section is checked only by its factory) before any episode is flown."""
        first_r, first_s = next(iter(self.cases)), next(iter(self.starts))
        for p in self.settings.planners:
            self.built(first_r, first_s, p, self.settings.aircraft[0])

    def run(self, rescuer: int, start: str, run: int, planner: str, k: int) -> FleetOutcome:
        """One episode of ``planner`` with ``k`` aircraft."""
        from planner import make_updater

        s = self.settings
        t0 = time.perf_counter()
        fleet, problems, policy = self.built(rescuer, start, planner, k)
        target = draw_run_target(self.truth, s.seed, rescuer, start, run)
        res = run_fleet_episode(problems, policy, make_updater(settings=self.planner_settings), fleet, target,
                                seed=mission_seed(s.seed, rescuer, start, run), max_steps=s.max_steps)
        cfg = problems[0].config
        looks: list[list[Cell]] = [[] for _ in range(res.steps)]
        for tr in res.tracks:
            for step, cell in zip(tr.steps, tr.cells, strict=True):
                looks[step].append(cell)
        horizon = max(s.max_steps or cfg.max_steps, max(POS_STEPS))
        pos = fleet_pos(cfg, self.truth, looks, horizon)
        if res.found:
            pos[res.steps:] = 1.0
        op = np.asarray(problems[0].op_reward)
        return FleetOutcome(
            rescuer=rescuer, start=start, run=run, planner=planner, target=(int(target[0]), int(target[1])),
            found=bool(res.found), steps=int(res.steps), discounted_reward=float(res.discounted_reward),
            reward_per_step=res.discounted_reward / res.steps if res.steps else 0.0,
            baseline_score_per_step=_baseline_score(op, [tr.launch for tr in res.tracks], looks, cfg.discount)
            / res.steps if res.steps else 0.0,
            wall_s=time.perf_counter() - t0, end_reason=str(res.reason),
            pos_curve=tuple(float(x) for x in pos[::POS_EVERY]), aircraft=k, found_by=res.found_by,
            flown_steps=tuple(len(tr.steps) for tr in res.tracks), sorties=tuple(len(tr.sorties) for tr in res.tracks))


def _baseline_score(op: np.ndarray, launches: Sequence[Cell], looks: Sequence[Sequence[Cell]], gamma: float) -> float:
    """The discounted operator reward of the cells first entered by any aircraft (the paper's baseline score)."""
    seen = np.zeros(op.shape, dtype=bool)
    for cell in launches:
        seen[cell] = True
    total, disc = 0.0, 1.0
    for cells in looks:
        for cell in cells:
            if not seen[cell]:
                seen[cell] = True
                total += disc * float(op[cell])
        disc *= gamma
    return total


FleetEpisodeId = tuple[int, str, int, str, int]  # (rescuer, start, run, planner, aircraft)


def fleet_episode_ids(settings: FleetEvaluationSettings, rescuers: Iterable[int],
                      starts: Iterable[str]) -> list[FleetEpisodeId]:
    """Every (rescuer, start, run, planner, K), run by run: a run stopped part way (resumed from a
    results file) has the same runs of every planner, fleet size, rescuer and start."""
    rescuers, starts = list(rescuers), list(starts)
    return [(r, st, run, p, k) for run in range(settings.runs_per_start) for k in settings.aircraft
            for p in settings.planners for r in rescuers for st in starts]


def fleet_episode_id(o: FleetOutcome) -> FleetEpisodeId:
    """The id of an outcome: (rescuer, start, run, planner, K)."""
    return (o.rescuer, o.start, o.run, o.planner, o.aircraft)


_WORKER: FleetEpisodes | None = None


def _init(episodes: FleetEpisodes) -> None:
    global _WORKER
    _WORKER = episodes


def _task(task: FleetEpisodeId) -> FleetOutcome:
    assert _WORKER is not None
    return _WORKER.run(*task)


# where the episodes run: (the episodes, the ids to fly) -> their outcomes as they finish, any order
FleetRunner = Callable[["FleetEpisodes", Sequence[FleetEpisodeId]], Iterable[FleetOutcome]]


def evaluate_fleet(cases: Sequence[RescuerCase], starts: Mapping[str, Cell], truth: np.ndarray,
                   settings: FleetEvaluationSettings, *, workers: int = 1,
                   done: Mapping[FleetEpisodeId, FleetOutcome] | None = None,
                   on_outcome: Callable[[FleetOutcome], None] | None = None,
                   runner: FleetRunner | None = None) -> dict[str, Any]:
    """Run every fleet episode not in ``done`` (``workers`` processes, or on ``runner``: missionlog's
    engines) and return the summary (:func:`summarize_fleet`) of those and the ``done`` ones.

    ``on_outcome`` is told of each new outcome as it finishes (a results file appends it there).
    The summary does not depend on where or in what order the episodes ran.
    """
    if not cases or not starts:
        raise PlannerConfigError("rescuers: at least one rescuer and one start are needed")
    truth = np.asarray(truth, dtype=np.float64)
    truth = truth / truth.sum()
    episodes = FleetEpisodes({c.rescuer: c for c in cases}, starts, truth, settings)
    episodes.check_planners()  # fail before any episode on a bad planner or setting
    done = dict(done or {})
    ids = fleet_episode_ids(settings, episodes.cases, episodes.starts)
    copies = one_aircraft_copies(settings.planners)
    outcomes = [done[i] for i in ids if i in done]
    todo = [i for i in ids if i not in done and not (i[4] == 1 and i[3] in copies)]
    t0 = time.perf_counter()

    def finished(o: FleetOutcome) -> None:
        outcomes.append(o)
        if on_outcome is not None:
            on_outcome(o)

    for i in ids:  # a copy whose source was done in an earlier run
        if i not in done and i[4] == 1 and i[3] in copies and (src := (*i[:3], copies[i[3]], 1)) in done:
            finished(replace(done[src], planner=i[3]))
    flown = _run_ids(episodes, todo, workers) if runner is None else (runner(episodes, todo) if todo else ())
    for outcome in flown:
        finished(outcome)
        if outcome.aircraft == 1:
            for name, source in copies.items():
                if source == outcome.planner and (*fleet_episode_id(outcome)[:3], name, 1) not in done:
                    finished(replace(outcome, planner=name))
    return summarize_fleet(settings, tuple(episodes.cases), tuple(episodes.starts), outcomes,
                           wall_s=time.perf_counter() - t0, workers=workers, launches=episodes.starts)


def one_aircraft_copies(planners: Sequence[str]) -> dict[str, str]:
    """Planners whose one-aircraft episodes are another's (the same single planner at K = 1):
    name -> the first planner of ``planners`` flying the same; those are flown once and copied."""
    first: dict[str, str] = {}
    out = {}
    for p in planners:
        same = one_aircraft_planner(p)
        if same in first:
            out[p] = first[same]
        else:
            first[same] = p
    return out


def _run_ids(episodes: FleetEpisodes, ids: Sequence[FleetEpisodeId], workers: int) -> Iterator[FleetOutcome]:
    """The outcomes of ``ids`` as they finish (in this process, or in ``workers`` forked ones)."""
    if not ids:
        return
    if workers <= 1:
        for i in ids:
            yield episodes.run(*i)
        return
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    with ctx.Pool(min(workers, len(ids)), initializer=_init, initargs=(episodes,)) as pool:
        yield from pool.imap_unordered(_task, ids, chunksize=1)


def _table(settings: FleetEvaluationSettings, rescuers: tuple[int, ...], starts: tuple[str, ...],
           outcomes: Iterable[FleetOutcome], k: int) -> dict[str, Any]:
    order = {p: i for i, p in enumerate(settings.planners)}
    mine = sorted((o for o in outcomes if o.aircraft == k), key=lambda o: o.key(order))
    ev = SearchEvaluation(settings.table_settings(), rescuers, starts, tuple(mine))
    table = summarize(ev)
    if settings.step_minutes is not None:
        for row in [*table["rescuers"], table["average"]]:
            for p in settings.planners:
                steps = row[p]["mean_steps_to_find"]
                row[p]["mean_minutes_to_find"] = None if steps is None else steps * settings.step_minutes
    for p in settings.planners:
        runs = [o for o in mine if o.planner == p]
        table["average"][p]["mean_flown_steps_per_aircraft"] = float(np.mean([np.mean(o.flown_steps) for o in runs]))
        table["average"][p]["mean_sorties_per_aircraft"] = float(np.mean([np.mean(o.sorties) for o in runs]))
    return table


def scaling_efficiency(tables: Mapping[int, Mapping[str, Any]], planners: Sequence[str],
                       rescuers: Sequence[int]) -> dict[str, dict[str, Any]]:
    """eta_K = T_1 / (K * T_K) of the mean steps to find: planner -> K (str) -> {average, rescuers}."""
    out: dict[str, dict[str, Any]] = {}
    if 1 not in tables:
        return out

    def eta(t1: float | None, tk: float | None, k: int) -> float | None:
        return None if t1 is None or tk is None or tk <= 0 else float(t1) / (k * float(tk))

    for p in planners:
        out[p] = {}
        for k, table in sorted(tables.items()):
            rows1 = {r["rescuer"]: r for r in tables[1]["rescuers"]}
            per = {str(r["rescuer"]): eta(rows1[r["rescuer"]][p]["mean_steps_to_find"], r[p]["mean_steps_to_find"], k)
                   for r in table["rescuers"] if r["rescuer"] in rows1}
            out[p][str(k)] = {"average": eta(tables[1]["average"][p]["mean_steps_to_find"],
                                             table["average"][p]["mean_steps_to_find"], k),
                              "rescuers": {str(r): per.get(str(r)) for r in rescuers}}
    return out


def paired_scaling_efficiency(settings: FleetEvaluationSettings, outcomes: Sequence[FleetOutcome],
                               launches: Mapping[str, Cell] | None = None) -> dict[str, Any]:
    """eta_K on the episodes found by both 1 and K aircraft (planner -> K -> {eta, n}): no survivor bias.

    The table's means are over each fleet size's own finds; a bigger fleet that also finds the
    hard targets has a larger mean for it. Here T_1 and T_K average the same episodes. With the
    start cells (``launches``) also ``eta_transit_ideal``: the eta of K aircraft that split the
    single aircraft's time beyond the transit to the target perfectly (T_K = d + (T_1 - d) / K,
    d the Manhattan distance from the launch to the target, which every fleet size must fly).
    """
    out: dict[str, Any] = {}
    if 1 not in settings.aircraft:
        return out
    for p in settings.planners:
        one = {(o.rescuer, o.start, o.run): o for o in outcomes if o.planner == p and o.aircraft == 1 and o.found}
        out[p] = {}
        for k in settings.aircraft:
            pairs = [(one[key], o) for o in outcomes if o.planner == p and o.aircraft == k and o.found
                     and (key := (o.rescuer, o.start, o.run)) in one]
            t1 = float(np.mean([a.steps for a, _ in pairs])) if pairs else None
            tk = float(np.mean([b.steps for _, b in pairs])) if pairs else None
            row: dict[str, Any] = {"eta": None if not pairs or not tk else t1 / (k * tk), "n": len(pairs),
                                   "mean_steps_1": t1, "mean_steps_k": tk}
            if launches is not None:
                row["eta_transit_ideal"] = transit_ideal_eta([a for a, _ in pairs], launches, k)
            out[p][str(k)] = row
    return out


def transit_ideal_eta(found_by_one: Sequence[FleetOutcome], launches: Mapping[str, Cell], k: int) -> float | None:
    """T_1 / (K * mean(d + (T_1 - d) / K)) over the single aircraft's finds (see :func:`paired_scaling_efficiency`)."""
    if not found_by_one:
        return None
    t1 = np.array([o.steps for o in found_by_one], dtype=np.float64)
    d = np.array([abs(o.target[0] - launches[o.start][0]) + abs(o.target[1] - launches[o.start][1])
                  for o in found_by_one], dtype=np.float64)
    ideal = float(np.mean(d + (t1 - d) / k))
    return float(t1.mean()) / (k * ideal) if ideal > 0 else None


def coordination_tests(settings: FleetEvaluationSettings, outcomes: Sequence[FleetOutcome],
                       limit: int) -> dict[str, Any]:
    """K -> {"A_vs_B": time-to-find test}: every coordinated planner against independent and against
    the coordinated ones before it (:data:`COORDINATED_PLANNERS`); not at K = 1 between two names of
    one single-aircraft planner."""
    coordinated = [c for c in COORDINATED_PLANNERS if c in settings.planners]
    pairs = [(c, INDEPENDENT) for c in coordinated if INDEPENDENT in settings.planners]
    pairs += [(b, a) for i, a in enumerate(coordinated) for b in coordinated[i + 1:]]
    out: dict[str, Any] = {}
    for k in settings.aircraft:
        tests = {}
        for a_name, b_name in pairs:
            if k == 1 and one_aircraft_planner(a_name) == one_aircraft_planner(b_name):
                continue  # one aircraft: the same planner's same episodes (p = 1 says nothing)
            a = [o for o in outcomes if o.aircraft == k and o.planner == a_name]
            b = [o for o in outcomes if o.aircraft == k and o.planner == b_name]
            tests[f"{a_name}_vs_{b_name}"] = time_to_find_test(a, b, limit)
        if tests:
            out[str(k)] = tests
    return out


def time_to_find_test(a: Sequence[FleetOutcome], b: Sequence[FleetOutcome], limit: int) -> dict[str, Any]:
    """Paired two-sided Wilcoxon signed-rank test of steps to find (unfound: ``limit + 1``) of ``a`` and ``b``."""
    theirs = {(o.rescuer, o.start, o.run): o for o in b}
    pairs = [(o, theirs[(o.rescuer, o.start, o.run)]) for o in a if (o.rescuer, o.start, o.run) in theirs]
    xa = np.array([x.steps if x.found else limit + 1 for x, _ in pairs], dtype=np.float64)
    xb = np.array([y.steps if y.found else limit + 1 for _, y in pairs], dtype=np.float64)
    d = xa - xb
    p = 1.0 if not np.any(d != 0) else float(stats.wilcoxon(xa, xb, zero_method="wilcox").pvalue)
    return {"n_pairs": len(pairs), "mean_steps_a": float(xa.mean()) if pairs else None,
            "mean_steps_b": float(xb.mean()) if pairs else None, "a_faster": int(np.sum(d < 0)),
            "b_faster": int(np.sum(d > 0)), "p_time_to_find": p}


def summarize_fleet(settings: FleetEvaluationSettings, rescuers: tuple[int, ...], starts: tuple[str, ...],
                    outcomes: Sequence[FleetOutcome], *, wall_s: float = 0.0, workers: int = 1,
                    launches: Mapping[str, Cell] | None = None) -> dict[str, Any]:
    """``{"by_aircraft": {K: Table II}, "scaling_efficiency": ..., "coordination": ..., "episodes": [...], "settings": ...}``."""
    order = {p: i for i, p in enumerate(settings.planners)}
    outcomes = sorted(outcomes, key=lambda o: (o.aircraft, *o.key(order)))  # arrival order changes nothing
    tables = {k: _table(settings, rescuers, starts, outcomes, k) for k in settings.aircraft}
    limit = settings.max_steps or settings.planner_settings().search.max_steps
    return {
        "by_aircraft": {str(k): t for k, t in tables.items()},
        "scaling_efficiency": scaling_efficiency(tables, settings.planners, rescuers),
        "scaling_efficiency_paired": paired_scaling_efficiency(settings, outcomes, launches),
        "coordination": coordination_tests(settings, outcomes, limit),
        "episodes": [{"rescuer": o.rescuer, "start": o.start, "run": o.run, "planner": o.planner, "aircraft": o.aircraft,
                      "target": list(o.target), "found": o.found, "steps": o.steps, "found_by": o.found_by,
                      "end_reason": o.end_reason, "sorties": list(o.sorties)}
                     for o in sorted(outcomes, key=lambda o: (o.aircraft, o.planner, o.rescuer, o.start, o.run))],
        "settings": {**settings.model_dump(mode="json"), "rescuers": list(rescuers), "starts": list(starts),
                     "reference": settings.reference_planner, "workers": workers, "wall_s": wall_s,
                     "one_aircraft_copies": one_aircraft_copies(settings.planners)},
    }
