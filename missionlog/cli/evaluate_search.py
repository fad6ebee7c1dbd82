"""``missionlog evaluate search``: the paper's Table II (every registered planner against a reference).

Fuses each rescuer's shipped inputs once (``fusion.fuse``), then runs ``planner.evaluate`` over
rescuers x starts x runs with targets drawn from the scenario's truth model, on an engine
(``--engine local|ray``, ``missionlog.evaluation.runs``), optionally resuming from and appending to a
results file (``--results``) and over a sweep of settings (``--sweep``), and prints the table
(or one JSON object with ``--json``; ``--png`` writes the figure). docs/search.md describes the
protocol, the engines and the measured table.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from typing import Any

import numpy as np

from fusion import fuse
from fusion.inputs import load_rescuer_inputs
from missionlog import __version__
from missionlog.area.features import feature_distances_cells
from missionlog.area.scenario import load_scenario
from missionlog.cli._common import (
    add_json_arg,
    add_scenario_arg,
    parse_int_list,
    parse_name_list,
    parse_set_args,
    print_failures,
    print_json,
    scenario_folder,
)
from missionlog.cli._ipp import add_ipp_args, ipp_of_args
from missionlog.cli._table import format_table
from missionlog.cli.evaluate_fleet import add_fleet_args, run_fleet, wants_fleet
from missionlog.core.errors import InputError
from missionlog.core.outputs import check_outputs
from missionlog.evaluation.executors import EXECUTOR_NAMES, open_executor
from missionlog.evaluation.results_store import ResultsStore
from missionlog.evaluation.runs import (
    Combination,
    EvaluationFailed,
    SearchRun,
    evaluate_combinations,
    sweep_combinations,
)
from planner.evaluate import DEFAULT_REFERENCE, RescuerCase, settings_from
from planner.presets import preset_names
from planner.registry import check_planner, planner_names
from planner.search_theory import POA_PRIORS, poa_prior

MAP_SOURCES = ("inputs", "prior", "both")  # what the planners search with an IPP (docs/search.md)


def register(evaluate_subparsers: argparse._SubParsersAction) -> None:
    """Add ``search`` under ``evaluate``."""
    p = evaluate_subparsers.add_parser(
        "search",
        help="Table II: localization ratio, reward/step and steps to find of every planner",
        description="Monte Carlo target search on the scenario: for every rescuer, start and run a "
        "target drawn from the truth model; every planner flies the same problem against it. "
        "Prints per rescuer and planner the localization ratio, reward per step (mean +- sem) and "
        "mean steps to find, with p-values of every planner against the reference (binomial, z-test).",
    )
    add_scenario_arg(p)
    p.add_argument("--rescuers", default=None, help="comma-separated rescuer numbers (default: all)")
    p.add_argument("--starts", default=None, help="comma-separated start names (default: all)")
    p.add_argument("--runs-per-start", type=int, required=True, help="episodes per rescuer and start")
    p.add_argument("--planners", default=None,
                   help=f"comma-separated registered planners (default: all: {','.join(planner_names())})")
    p.add_argument("--reference", default=None, metavar="NAME",
                   help=f"the planner the others are compared with (default: {DEFAULT_REFERENCE}, when run)")
    p.add_argument("--preset", default="default", help=f"planner preset: {', '.join(preset_names())} (default: default)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a preset setting (repeatable)")
    p.add_argument("--seed", type=int, default=0, help="root seed of the table (default 0)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--features", choices=("all", "geographic"), default="all",
                   help="fuse with all features (default) or the geographic layers only")
    p.add_argument("--lawnmower-sketches", choices=("sweep", "boundary"), default=None,
                   help="lawnmower over each sketch (default, the paper's text) or its boundary cells (its code)")
    p.add_argument("--max-steps", type=int, default=None, help="episode step cap (default: the preset's)")
    p.add_argument("--png", default=None, metavar="FILE",
                   help="write the Table II figure to FILE (with --sweep: localization and steps against the values)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_ipp_args(p)
    p.add_argument("--map", dest="map_source", choices=MAP_SOURCES, default=None,
                   help="with --ipp: the map searched: the rescuers' inputs alone, the prior alone, or both fused "
                   "(default: both)")
    p.add_argument("--poa-prior", choices=POA_PRIORS, default="truth",
                   help="prior the POS curves are measured under: truth (the truth model, default), map (the map "
                   "searched), uniform, lpb (the IPP's lost-person prior)")
    _add_engine_args(p)
    add_fleet_args(p)
    add_json_arg(p)
    p.set_defaults(func=run)


def _add_engine_args(p: argparse.ArgumentParser) -> None:
    """Engines, results file, sweeps (docs/search.md, "More than one machine")."""
    p.add_argument("--engine", choices=EXECUTOR_NAMES, default="local",
                   help="local: worker processes on this machine (default); ray: Ray tasks "
                   "(pip install 'missionlog[ray]')")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="Ray cluster to join (default: RAY_ADDRESS, else a new local Ray; 'auto': the "
                   "cluster `ray start` made on this machine)")
    p.add_argument("--max-retries", type=int, default=3,
                   help="Ray: times a batch is retried when its worker dies (default 3)")
    p.add_argument("--batch-size", type=int, default=None,
                   help="episodes per task (default: about 4 batches per worker, at most 64)")
    p.add_argument("--results", default=None, metavar="FILE.jsonl",
                   help="append every finished episode to FILE; a rerun skips the episodes in it")
    p.add_argument("--sweep", action="append", metavar="KEY=V1,V2,...",
                   help="evaluate every combination of these values of a --set key (repeatable)")


def _selection(args: argparse.Namespace, scen: Any) -> tuple[list[int], dict[str, tuple[int, int]], list[str]]:
    """Rescuers, starts and planners chosen on the command line (InputError naming the flag)."""
    have = sorted(scen.rescuer_files)
    rescuers = parse_int_list(args.rescuers, "--rescuers") if args.rescuers else have
    for k in rescuers:
        if k not in scen.rescuer_files:
            raise InputError(f"--rescuers: unknown rescuer {k}; scenario {scen.name!r} has {have}")
    if len(set(rescuers)) != len(rescuers):
        raise InputError("--rescuers: a rescuer is named twice")
    all_starts = scen.starts
    names = parse_name_list(args.starts, "--starts") if args.starts else list(all_starts)
    for name in names:
        if name not in all_starts:
            raise InputError(f"--starts: unknown start {name!r}; scenario {scen.name!r} has {list(all_starts)}")
    if len(set(names)) != len(names):
        raise InputError("--starts: a start is named twice")
    planners = parse_name_list(args.planners, "--planners") if args.planners else list(planner_names())
    for name in planners:
        check_planner(name, "--planners")
    if len(set(planners)) != len(planners):
        raise InputError("--planners: a planner is named twice")
    return rescuers, {n: all_starts[n] for n in names}, planners


def _check_flags(args: argparse.Namespace) -> None:
    """Numbers and presets (InputError naming the flag)."""
    if args.runs_per_start < 1:
        raise InputError(f"--runs-per-start: must be >= 1, got {args.runs_per_start}")
    if args.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {args.seed}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {args.workers}")
    if args.max_steps is not None and args.max_steps < 1:
        raise InputError(f"--max-steps: must be >= 1, got {args.max_steps}")
    if args.batch_size is not None and args.batch_size < 1:
        raise InputError(f"--batch-size: must be >= 1, got {args.batch_size}")
    if args.preset not in preset_names():
        raise InputError(f"--preset: unknown preset {args.preset!r}; use one of {preset_names()}")
    if args.ray_address and args.engine != "ray":
        raise InputError("--ray-address: only with --engine ray")
    # before an evaluation of minutes: the results file is an output too (and read), never the figure
    check_outputs([("--results", args.results), ("--png", args.png)],
                  inputs=[("--scenario", scenario_folder(args.scenario))])


def parse_sweep_args(items: list[str] | None) -> list[tuple[str, list[Any]]]:
    """``--sweep key=v1,v2`` pairs, in order; each value parsed as JSON when it can be (as ``--set``)."""
    out: list[tuple[str, list[Any]]] = []
    for item in items or []:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise InputError(f"--sweep: {item!r} must be KEY=V1,V2,...")
        values: list[Any] = []
        for text in raw.split(","):
            if not text.strip():
                raise InputError(f"--sweep: {key}: empty value in {raw!r}")
            try:
                val: Any = json.loads(text)
            except json.JSONDecodeError:
                val = text.strip()
            if isinstance(val, float) and not math.isfinite(val):
                raise InputError(f"--sweep: {key}: values must be finite")
            values.append(val)
        if len({json.dumps(v, sort_keys=True) for v in values}) != len(values):
            raise InputError(f"--sweep: {key}: a value is given twice")
        out.append((key, values))
    return out


def _cases(args: argparse.Namespace, scen: Any, rescuers: list[int]) -> list[RescuerCase]:
    """Each rescuer's fused map, visit cells and sketches (with an IPP: :func:`_incident_case`)."""
    ipp = getattr(args, "ipp_input", None)
    cases = []
    for k in rescuers:
        inputs = load_rescuer_inputs(scen.load_rescuer(k))
        if ipp is not None:
            cases.append(_incident_case(args, scen, k, inputs, ipp))
            continue
        fused = fuse(inputs, scen.grid, scen.layer_distances_m, features=args.features)
        case = RescuerCase(
            rescuer=k,
            reward=fused.reward_mean,
            visit_cells=fused.visit_cells,
            sketch_polygons=tuple(fused.sketches.values()),
            reward_sd=fused.reward_sd,
            feature_distances=feature_distances_cells(scen),
        )
        if args.poa_prior != "truth":
            case = replace(case, pos_prior=_pos_prior(args.poa_prior, scen, case.reward, None))
        cases.append(case)
    return cases


def _pos_prior(kind: str, scen: Any, reward: Any, lpb: Any) -> Any:
    """The POA prior of the POS curves (None: the truth model, as without the flag)."""
    if kind == "truth":
        return None
    if kind == "lpb" and lpb is None:
        raise InputError("--poa-prior: lpb needs an IPP (--ipp LON,LAT --subject CATEGORY, or a scenario with ipp.json)")
    return poa_prior(kind, scen.grid.shape, reward=reward, truth=scen.truth, lpb=lpb)


def _incident_case(args: argparse.Namespace, scen: Any, k: int, inputs: list[Any], ipp: dict[str, Any]) -> RescuerCase:
    """Rescuer ``k``'s case with the IPP: the map of ``--map`` (as a mission's MapBook fuses it), the
    patterns' datum on the IPP's cell, the POS prior of ``--poa-prior``."""
    from fusion.incident import fuse_with_ipp
    from fusion.inputs import parse_input
    from missionlog.mission.ipp import ipp_cell

    source = args.map_source or "both"
    model = parse_input(ipp, path="ipp")
    given = {"inputs": list(inputs), "prior": [model], "both": [*inputs, model]}[source]
    found = fuse_with_ipp(given, scen.grid, scen.layer_distances_m, features=args.features)
    lpb = found.prior.poa if found.prior is not None else fuse_with_ipp(
        [model], scen.grid, scen.layer_distances_m).prior.poa  # type: ignore[union-attr]
    fused = found.fused
    return RescuerCase(
        rescuer=k, reward=found.reward,
        visit_cells=fused.visit_cells if fused is not None else np.zeros((0, 2), dtype=np.int64),
        sketch_polygons=tuple(fused.sketches.values()) if fused is not None else (),
        reward_sd=fused.reward_sd if fused is not None and found.prior is None else None,
        feature_distances=feature_distances_cells(scen), datum_cell=ipp_cell(scen, ipp),
        pos_prior=_pos_prior(args.poa_prior, scen, found.reward, lpb),
    )


def results_settings(args: argparse.Namespace, scen: Any, base: Any, sweep_keys: list[str]) -> dict[str, Any]:
    """What decides an episode's outcome: a results file written with other values is refused."""
    ipp = getattr(args, "ipp_input", None)
    incident = {} if ipp is None and getattr(args, "poa_prior", "truth") == "truth" else {
        "ipp": ipp, "map_source": (args.map_source or "both") if ipp is not None else None, "poa_prior": args.poa_prior}
    return {**incident,
        "scenario": scen.name, "scenario_hash": scen.content_hash, "features": args.features,
        "preset": base.preset, "overrides": dict(base.overrides), "sweep_keys": sweep_keys,
        "seed": base.seed, "lawnmower_sketch_mode": base.lawnmower_sketch_mode, "max_steps": base.max_steps,
        "missionlog_version": __version__,
    }


def _evaluate(args: argparse.Namespace, scen: Any, cases: list[RescuerCase], starts: dict,
              combos: list[Combination], results: dict[str, Any]) -> SearchRun:
    """Open the engine (first: Ray missing leaves no new results file) and the results file, run,
    close both (also on failure)."""
    engine = open_executor(args.engine, workers=args.workers, ray_address=args.ray_address,
                         max_retries=args.max_retries)
    try:
        store = ResultsStore.open(args.results, results) if args.results else None
        try:
            return evaluate_combinations(cases, starts, scen.truth, combos, engine, store=store,
                                         batch_size=args.batch_size, progress=not args.no_progress)
        finally:
            if store is not None:
                store.close()
    finally:
        engine.close()


def run(args: argparse.Namespace) -> int:
    """Fuse, evaluate on the engine, print the table(s) or JSON, write the PNG."""
    _check_flags(args)
    sweep = parse_sweep_args(args.sweep)
    scen = load_scenario(args.scenario)
    if scen.truth is None:
        raise InputError(f"--scenario: scenario {scen.name!r} has no truth model to draw targets from")
    if wants_fleet(args):  # --aircraft and friends: Table II per fleet size (missionlog.cli.evaluate_fleet)
        rescuers, starts, _ = _selection(argparse.Namespace(**{**vars(args), "planners": None}), scen)
        return run_fleet(args, scen, rescuers, starts, _cases(args, scen, rescuers), sweep)
    rescuers, starts, planners = _selection(args, scen)
    from missionlog.mission.ipp import mission_ipp

    args.ipp_input = mission_ipp(scen, ipp_of_args(args))
    if args.map_source is not None and args.ipp_input is None:
        raise InputError("--map: only with an IPP (--ipp LON,LAT --subject CATEGORY, or a scenario with ipp.json)")
    if args.reference is not None:
        check_planner(args.reference, "--reference")
        if args.reference not in planners:
            raise InputError(f"--reference: {args.reference!r} is not among --planners {','.join(planners)}")
    settings = settings_from({
        "runs_per_start": args.runs_per_start,
        "planners": planners,
        "reference": args.reference,
        "preset": args.preset,
        "overrides": parse_set_args(args.set),
        "seed": args.seed,
        "lawnmower_sketch_mode": args.lawnmower_sketches,
        "max_steps": args.max_steps,
    })
    combos = sweep_combinations(settings, sweep)
    for combo in combos:  # a bad --set or --sweep value fails here, before a results file is opened
        combo.settings.planner_settings()
    cases = _cases(args, scen, rescuers)
    try:
        outcome = _evaluate(args, scen, cases, starts, combos, results_settings(args, scen, settings, [k for k, _ in sweep]))
    except EvaluationFailed as exc:
        return print_failures(exc, args.results)
    extra = {"scenario": scen.name, "features": args.features, **outcome.engine,
             "episodes_run": outcome.ran, "episodes_resumed": outcome.resumed}
    if args.ipp_input is not None or args.poa_prior != "truth":
        extra.update(poa_prior=args.poa_prior, ipp=args.ipp_input,
                     map_source=(args.map_source or "both") if args.ipp_input is not None else None)
    if args.results:
        extra["results"] = str(args.results)
    for ev in outcome.evaluations:
        ev.extra.update(extra)
    if sweep:
        return _print_sweep(args, outcome, sweep)
    ev = outcome.evaluations[0]
    table = ev.summary()
    if args.png:
        from missionlog.views.figures.search import write_search_figure

        write_search_figure(ev, args.png)
    if args.json:
        print_json(table)
    else:
        print(format_table(table))
        if args.png:
            print(f"wrote {args.png}")
    return 0


def _print_sweep(args: argparse.Namespace, outcome: SearchRun, sweep: list[tuple[str, list[Any]]]) -> int:
    """One table per combination plus the summary (text or one JSON object); the sweep figure."""
    from missionlog.evaluation.sweeps import format_sweep_summary, sweep_summary

    tables = [ev.summary() for ev in outcome.evaluations]
    summary = sweep_summary(outcome.combinations, tables)
    if args.png:
        from missionlog.views.figures.sweep import write_sweep_figure

        write_sweep_figure(sweep, summary, args.png)
    if args.json:
        print_json({
            "sweep": {k: v for k, v in sweep},
            "combinations": [{"set": c.values, **t} for c, t in zip(outcome.combinations, tables, strict=True)],
            "summary": summary,
        })
        return 0
    for combo, table in zip(outcome.combinations, tables, strict=True):
        print(f"== {combo.label()} ==")
        print(format_table(table))
        print()
    print(format_sweep_summary(summary))
    if args.png:
        print(f"wrote {args.png}")
    return 0
