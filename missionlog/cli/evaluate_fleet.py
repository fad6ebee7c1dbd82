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
from missionlog.cli._common import parse_int_list, parse_name_list, parse_set_args, print_json
from missionlog.core.errors import InputError
from missionlog.core.progress import progress_bar
from missionlog.evaluation.executors import open_executor
from missionlog.evaluation.fleet_runs import EngineFleetRunner
from missionlog.evaluation.results_store import ResultsStore
from missionlog.mission.fleet import battery_steps
from planner.errors import PlannerConfigError
from planner.evaluate import mission_seed
from planner.fleet.evaluate import (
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
    for flag, value in (("--sweep", args.sweep), ("--lawnmower-sketches", args.lawnmower_sketches)):
        if value:
            raise InputError(f"--aircraft: {flag} is not supported with a fleet evaluation")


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


def results_header(args: argparse.Namespace, scen: Any, settings: FleetEvaluationSettings) -> dict[str, Any]:
    """What decides a fleet episode's outcome (a results file written with other values is refused);
    the fleet size is each line's ``set``, so more sizes, runs or planners extend a file."""
    return {
        "scenario": scen.name, "scenario_hash": scen.content_hash, "features": args.features,
        "preset": settings.preset, "overrides": dict(settings.overrides), "sweep_keys": ["aircraft"],
        "seed": settings.seed, "max_steps": settings.max_steps, "missionlog_version": __version__,
        "fleet": {"endurance_steps": settings.endurance_steps, "swap_steps": settings.swap_steps,
                  "sorties": settings.sorties, "launch": "every aircraft at the start"},
    }


def _evaluate(args: argparse.Namespace, scen: Any, cases: list[Any], starts: dict[str, tuple[int, int]],
              settings: FleetEvaluationSettings) -> dict[str, Any]:
    """Open the engine (first: Ray missing leaves no new results file) and ``--results``, run the
    episodes not yet in it (appending each as it finishes) with a progress bar, close both."""
    engine = open_executor(args.engine, workers=args.workers, ray_address=args.ray_address,
                           max_retries=args.max_retries)
    try:
        store = ResultsStore.open(args.results, results_header(args, scen, settings)) if args.results else None
        try:
            d, wanted, resumed = _run(args, scen, cases, starts, settings, engine, store)
        finally:
            if store is not None:
                store.close()
        info = engine.describe()
    finally:
        engine.close()
    d["settings"].update(episodes_run=len(wanted) - resumed, episodes_resumed=resumed, **info,
                         **({"results": str(args.results)} if args.results else {}))
    return d


def _run(args: argparse.Namespace, scen: Any, cases: list[Any], starts: dict[str, tuple[int, int]],
         settings: FleetEvaluationSettings, engine: Any, store: ResultsStore | None
         ) -> tuple[dict[str, Any], set[Any], int]:
    """The summary, the episode ids of this selection and how many of them the results file had."""
    done = {} if store is None else {
        (o.rescuer, o.start, o.run, o.planner, o.aircraft): o for o in store.done.values()
        if isinstance(o, FleetOutcome)}
    wanted = set(fleet_episode_ids(settings, [c.rescuer for c in cases], starts))
    resumed = len(wanted & set(done))
    with progress_bar(len(wanted), initial=resumed, enabled=not args.no_progress) as bar:
        def finished(o: FleetOutcome) -> None:
            if store is not None:
                store.append(o, values={"aircraft": o.aircraft}, seed=settings.seed,
                             mission_seed=mission_seed(settings.seed, o.rescuer, o.start, o.run))
            bar.update(1)

        d = evaluate_fleet(cases, starts, scen.truth, settings, workers=engine.parallelism, done=done,
                           on_outcome=finished, runner=EngineFleetRunner(engine, args.batch_size))
    return d, wanted, resumed


def _paired_eta(k: str, v: dict[str, Any]) -> str:
    """``eta_K 0.77 (n 1236, transit ideal 0.91)`` of one fleet size's paired scaling efficiency."""
    eta = "-" if v["eta"] is None else f"{v['eta']:.2f}"
    ideal = v.get("eta_transit_ideal")
    return f"eta_{k} {eta} (n {v['n']}" + ("" if ideal is None else f", transit ideal {ideal:.2f}") + ")"


def run_fleet(args: argparse.Namespace, scen: Any, rescuers: list[int], starts: dict[str, tuple[int, int]],
              cases: list[Any]) -> int:
    """Run the fleet table and print it (text, or one JSON object with ``--json``)."""
    _refuse_others(args)
    names = parse_name_list(args.planners, "--planners") if args.planners else list(DEFAULT_FLEET_PLANNERS)
    for name in names:
        try:
            check_fleet_planner(name, "--planners")
        except PlannerConfigError as exc:
            raise InputError(str(exc)) from None
    plan = fleet_plan(args, float(scen.ground_cell_size_m))
    allowance = plan.pop("takeoff_landing_min", 0.0)  # already taken off the battery (endurance_steps)
    settings = fleet_settings_from({
        "runs_per_start": args.runs_per_start, "planners": names, "reference": args.reference,
        "preset": args.preset, "overrides": parse_set_args(args.set), "seed": args.seed, "max_steps": args.max_steps,
        **plan,
    })
    d = _evaluate(args, scen, cases, starts, settings)
    d["settings"].update(scenario=scen.name, features=args.features, cell_m=float(scen.ground_cell_size_m),
                         takeoff_landing_min=allowance)
    if args.png:
        from missionlog.views.figures.fleet import write_fleet_figure

        write_fleet_figure(d, args.png)
    if args.json:
        print_json(d)
        return 0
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
    if args.png:
        print(f"wrote {args.png}")
    return 0
