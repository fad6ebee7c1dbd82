"""``missionlog evaluate search --aircraft 1,2,4``: Table II per fleet size (planner.fleet.evaluate).

The fleet flags of ``evaluate search`` and their run: K identical aircraft launched from each
start at the ground speed (``--speed-m-s``, default 5 m/s), ``--endurance-min`` of battery a
sortie (then as many sorties as the mission clock allows, ``--swap-min`` on the ground between
them; without it one sortie of the preset's ``battery_max``). A step is one ground cell crossed
at that speed; minutes are reported beside steps. docs/fleet.md describes the model.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from missionlog import __version__
from missionlog.area.terrain import DEFAULT_GROUND_SPEED_M_S
from missionlog.cli._common import (
    parse_int_list,
    parse_name_list,
    parse_set_args,
    print_failures,
    print_json,
)
from missionlog.core.errors import InputError
from missionlog.core.progress import progress_bar
from missionlog.evaluation.executors import open_executor
from missionlog.evaluation.fleet_runs import EngineFleetRunner
from missionlog.evaluation.results_store import ResultsStore, canonical
from missionlog.evaluation.runs import Combination, EvaluationFailed, sweep_combinations
from missionlog.mission.fleet import battery_steps
from planner.errors import PlannerConfigError
from planner.evaluate import mission_seed
from planner.fleet.evaluate import (
    FleetEpisodes,
    FleetEvaluationSettings,
    FleetOutcome,
    evaluate_fleet,
    fleet_episode_ids,
    fleet_settings_from,
)
from planner.fleet.registry import FLEET_PLANNERS, check_fleet_planner

DEFAULT_FLEET_PLANNERS = tuple(FLEET_PLANNERS)


def add_fleet_args(p: argparse.ArgumentParser) -> None:
    """The fleet flags of ``evaluate search``."""
    p.add_argument("--aircraft", default=None, metavar="K1,K2,...",
                   help="fleet sizes: Table II per size and the scaling efficiency (docs/fleet.md)")
    p.add_argument("--endurance-min", type=float, default=None,
                   help="minutes of flight a battery (default: one sortie of the preset's battery_max steps)")
    p.add_argument("--swap-min", type=float, default=None, help="minutes on the ground between sorties (default 0)")
    p.add_argument("--takeoff-landing-min", type=float, default=None,
                   help="minutes of each battery kept for take-off, climb, descent and landing (with --endurance-min)")
    p.add_argument("--speed-m-s", type=float, default=None,
                   help=f"ground speed of every aircraft (default {DEFAULT_GROUND_SPEED_M_S:g} m/s)")


def wants_fleet(args: argparse.Namespace) -> bool:
    """Whether the fleet evaluation was asked for (any fleet flag)."""
    return any(getattr(args, k, None) is not None
               for k in ("aircraft", "endurance_min", "swap_min", "speed_m_s", "takeoff_landing_min"))


def _refuse_others(args: argparse.Namespace) -> None:
    if args.lawnmower_sketches:
        raise InputError("--aircraft: --lawnmower-sketches is not supported with a fleet evaluation")


def fleet_plan(args: argparse.Namespace, cell_m: float) -> dict[str, Any]:
    """Fleet sizes, battery, swap and minutes a step from the flags (InputError naming the flag)."""
    sizes = parse_int_list(args.aircraft, "--aircraft") if args.aircraft else [1]
    if any(k < 1 or k > 16 for k in sizes) or len(set(sizes)) != len(sizes):
        raise InputError(f"--aircraft: fleet sizes must be distinct integers in 1..16, got {args.aircraft!r}")
    speed = DEFAULT_GROUND_SPEED_M_S if args.speed_m_s is None else args.speed_m_s
    if not math.isfinite(speed) or not 0 < speed <= 100:
        raise InputError(f"--speed-m-s: must be in (0, 100], got {speed}")
    step_min = cell_m / speed / 60.0
    out: dict[str, Any] = {"aircraft": sizes, "step_minutes": step_min}
    allowance = args.takeoff_landing_min or 0.0
    for flag, value in (("--endurance-min", args.endurance_min), ("--swap-min", args.swap_min),
                        ("--takeoff-landing-min", args.takeoff_landing_min)):
        if value is not None and (not math.isfinite(value) or value < 0):
            raise InputError(f"{flag}: must be a finite number >= 0, got {value}")
    if allowance and args.endurance_min is None:
        raise InputError("--takeoff-landing-min: only with --endurance-min (a battery in minutes)")
    if args.endurance_min is not None:
        steps = battery_steps(args.endurance_min, allowance, cell_m, speed, endurance_field="--endurance-min",
                              allowance_field="--takeoff-landing-min")
        out.update(endurance_steps=steps, sorties=None)
        if allowance:
            out["takeoff_landing_min"] = allowance
    swap = args.swap_min or 0.0
    out["swap_steps"] = int(math.ceil(swap / step_min - 1e-9)) if swap > 0 else 0
    return out


def results_header(args: argparse.Namespace, scen: Any, settings: FleetEvaluationSettings,
                   keys: list[str] | None = None) -> dict[str, Any]:
    """What decides a fleet episode's outcome (a results file written with other values is refused);
    the fleet size (and the swept ``keys``' values) is each line's ``set``, so more sizes, runs or
    planners extend a file."""
    return {
        "scenario": scen.name, "scenario_hash": scen.content_hash, "features": args.features,
        "preset": settings.preset, "overrides": dict(settings.overrides), "sweep_keys": ["aircraft", *(keys or [])],
        "seed": settings.seed, "max_steps": settings.max_steps, "missionlog_version": __version__,
        "fleet": {"endurance_steps": settings.endurance_steps, "swap_steps": settings.swap_steps,
                  "sorties": settings.sorties, "launch": "every aircraft at the start"},
    }


def _evaluate(args: argparse.Namespace, scen: Any, cases: list[Any], starts: dict[str, tuple[int, int]],
              base: FleetEvaluationSettings, combos: list[Combination], keys: list[str]) -> list[dict[str, Any]]:
    """Open the engine (first: Ray missing leaves no new results file) and ``--results``, run each
    combination's episodes not yet in it (appending each as it finishes) with one progress bar, close both."""
    engine = open_executor(args.engine, workers=args.workers, ray_address=args.ray_address,
                           max_retries=args.max_retries)
    try:
        header = results_header(args, scen, base, keys)
        store = ResultsStore.open(args.results, header) if args.results else None
        try:
            wanted = {id(c): set(fleet_episode_ids(c.settings, [x.rescuer for x in cases], starts)) for c in combos}
            done = {id(c): _done(store, c.values) for c in combos}
            resumed = {id(c): len(wanted[id(c)] & set(done[id(c)])) for c in combos}
            runner = EngineFleetRunner(engine, args.batch_size)
            total = sum(len(w) for w in wanted.values())
            with progress_bar(total, initial=sum(resumed.values()), enabled=not args.no_progress) as bar:
                out = [_run_combination(c, cases, starts, scen, engine, runner, store, done[id(c)], bar)
                       for c in combos]
        finally:
            if store is not None:
                store.close()
        info = engine.describe()
    finally:
        engine.close()
    for c, d in zip(combos, out, strict=True):
        d["settings"].update(episodes_run=len(wanted[id(c)]) - resumed[id(c)], episodes_resumed=resumed[id(c)],
                             **info, **({"results": str(args.results)} if args.results else {}))
    return out


def _done(store: ResultsStore | None, values: dict[str, Any]) -> dict[Any, FleetOutcome]:
    """The fleet episodes of the results file flown with the swept ``values`` (any fleet size)."""
    if store is None:
        return {}
    out = {}
    for key, o in store.done.items():
        if isinstance(o, FleetOutcome) and key[0] == canonical({"aircraft": o.aircraft, **values}):
            out[(o.rescuer, o.start, o.run, o.planner, o.aircraft)] = o
    return out


def _run_combination(combo: Combination, cases: list[Any], starts: dict[str, tuple[int, int]], scen: Any,
                     engine: Any, runner: EngineFleetRunner, store: ResultsStore | None,
                     done: dict[Any, FleetOutcome], bar: Any) -> dict[str, Any]:
    """One combination's summary, each new episode appended to the results file as it finishes."""
    def finished(o: FleetOutcome) -> None:
        if store is not None:
            store.append(o, values={"aircraft": o.aircraft, **combo.values}, seed=combo.settings.seed,
                         mission_seed=mission_seed(combo.settings.seed, o.rescuer, o.start, o.run))
        bar.update(1)

    return evaluate_fleet(cases, starts, scen.truth, combo.settings, workers=engine.parallelism, done=done,
                          on_outcome=finished, runner=runner)


def fleet_combinations(base: FleetEvaluationSettings, sweep: list[tuple[str, list[Any]]]) -> list[Combination]:
    """Every combination of the swept values over ``base`` (checked as ``evaluate search --sweep`` checks them)."""
    return [Combination(c.values, base.model_copy(update={"overrides": dict(c.settings.overrides)}))
            for c in sweep_combinations(base.table_settings(), sweep)]


def _paired_eta(k: str, v: dict[str, Any]) -> str:
    """``eta_K 0.77 (n 1236, transit ideal 0.91)`` of one fleet size's paired scaling efficiency."""
    eta = "-" if v["eta"] is None else f"{v['eta']:.2f}"
    ideal = v.get("eta_transit_ideal")
    return f"eta_{k} {eta} (n {v['n']}" + ("" if ideal is None else f", transit ideal {ideal:.2f}") + ")"


def run_fleet(args: argparse.Namespace, scen: Any, rescuers: list[int], starts: dict[str, tuple[int, int]],
              cases: list[Any], sweep: list[tuple[str, list[Any]]] | None = None) -> int:
    """Run the fleet table (one a combination of ``--sweep``) and print it (text, or one JSON object)."""
    _refuse_others(args)
    sweep = list(sweep or [])
    if sweep and args.png:
        raise InputError("--png: not with --sweep in a fleet evaluation (draw one combination: run it alone)")
    names = parse_name_list(args.planners, "--planners") if args.planners else list(DEFAULT_FLEET_PLANNERS)
    for name in names:
        try:
            check_fleet_planner(name, "--planners")
        except PlannerConfigError as exc:
            raise InputError(str(exc)) from None
    plan = fleet_plan(args, float(scen.ground_cell_size_m))
    allowance = plan.pop("takeoff_landing_min", 0.0)  # already taken off the battery (endurance_steps)
    base = fleet_settings_from({
        "runs_per_start": args.runs_per_start, "planners": names, "reference": args.reference,
        "preset": args.preset, "overrides": parse_set_args(args.set), "seed": args.seed, "max_steps": args.max_steps,
        **plan,
    })
    combos = fleet_combinations(base, sweep)
    for combo in combos:  # a bad --set or --sweep value (a planner's own section too) fails before a results file
        FleetEpisodes({c.rescuer: c for c in cases}, starts, scen.truth, combo.settings).check_planners()
    try:
        summaries = _evaluate(args, scen, cases, starts, base, combos, [k for k, _ in sweep])
    except EvaluationFailed as exc:
        return print_failures(exc, args.results)
    for d in summaries:
        d["settings"].update(scenario=scen.name, features=args.features, cell_m=float(scen.ground_cell_size_m),
                             takeoff_landing_min=allowance)
    if sweep:
        return _print_fleet_sweep(args, scen, combos, summaries, sweep)
    d = summaries[0]
    if args.png:
        from missionlog.views.figures.fleet import write_fleet_figure

        write_fleet_figure(d, args.png)
    if args.json:
        print_json(d)
        return 0
    _print_fleet_table(d, scen)
    if args.png:
        print(f"wrote {args.png}")
    return 0


def _print_fleet_sweep(args: argparse.Namespace, scen: Any, combos: list[Combination],
                       summaries: list[dict[str, Any]], sweep: list[tuple[str, list[Any]]]) -> int:
    """One fleet table per combination (text), or one JSON object: ``sweep``, ``combinations``, ``summary``."""
    summary = fleet_sweep_summary(combos, summaries)
    if args.json:
        print_json({"sweep": dict(sweep), "combinations": [{"set": c.values, **d}
                                                           for c, d in zip(combos, summaries, strict=True)],
                    "summary": summary})
        return 0
    for combo, d in zip(combos, summaries, strict=True):
        print(f"=== {combo.label()} ===")
        _print_fleet_table(d, scen)
        print()
    for row in summary:
        label = ", ".join(f"{k}={v}" for k, v in row["set"].items())
        for p, per in row["planners"].items():
            cells = "; ".join(f"{k}: {100 * v['localization_ratio']:.1f}% found, "
                              + ("-" if v["mean_minutes_to_find"] is None else f"{v['mean_minutes_to_find']:.1f} min")
                              + ("" if v["eta"] is None else f", eta {v['eta']:.2f}") for k, v in per.items())
            print(f"{label} | {p} | {cells}")
    return 0


def fleet_sweep_summary(combos: list[Combination], summaries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per combination: ``{"set", "planners": {planner: {K: {localization_ratio, mean_minutes_to_find, eta,
    eta_paired}}}}`` from each summary's average rows and scaling efficiencies."""
    rows = []
    for combo, d in zip(combos, summaries, strict=True):
        per: dict[str, dict[str, Any]] = {}
        for p in d["settings"]["planners"]:
            per[p] = {}
            for k, table in d["by_aircraft"].items():
                avg = table["average"][p]
                eta = d["scaling_efficiency"].get(p, {}).get(k, {}).get("average")
                paired = d["scaling_efficiency_paired"].get(p, {}).get(k, {}).get("eta")
                per[p][k] = {"localization_ratio": avg["localization_ratio"],
                             "mean_minutes_to_find": avg["mean_minutes_to_find"], "eta": eta, "eta_paired": paired}
        rows.append({"set": dict(combo.values), "planners": per})
    return rows


def _print_fleet_table(d: dict[str, Any], scen: Any) -> None:
    """The text of one fleet evaluation: a Table II per size, the scaling efficiencies, the coordination tests."""
    from missionlog.cli._table import format_table

    for k, table in d["by_aircraft"].items():
        table["settings"]["scenario"] = scen.name
        print(f"== {k} aircraft ==")
        print(format_table(table))
        print()
    for p, per in d["scaling_efficiency"].items():
        etas = ", ".join(f"eta_{k} {v['average']:.2f}" if v["average"] is not None else f"eta_{k} -"
                         for k, v in per.items())
        print(f"scaling efficiency {p}: {etas}")
    for p, per in d["scaling_efficiency_paired"].items():
        etas = ", ".join(_paired_eta(k, v) for k, v in per.items() if k != "1")
        if etas:
            print(f"paired scaling efficiency {p} (the episodes both sizes found): {etas}")
    for k, cmp in d["coordination"].items():
        for label, t in cmp.items():
            print(f"{k} aircraft {label}: mean steps {t['mean_steps_a']:.1f} vs {t['mean_steps_b']:.1f}, "
                  f"faster {t['a_faster']} / {t['b_faster']}, p = {t['p_time_to_find']:.3g} (paired Wilcoxon)")
