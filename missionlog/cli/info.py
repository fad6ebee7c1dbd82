"""``missionlog info IN.mcap [--json]``: topics, counts, time span, scenario and outcome of a recording."""

from __future__ import annotations

import argparse

from missionlog.cli._common import add_json_arg, print_json
from missionlog.core.errors import printable_lines
from missionlog.log.reader import RecordingInfo, summarize
from missionlog.readback.fleet import fleet_summary, is_fleet, load_fleet
from missionlog.views.poa import pos_series


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="summarise a recording: topics, counts, time span, scenario, outcome")
    p.add_argument("recording", help="an MCAP recording (finished, or a .part)")
    add_json_arg(p)
    p.set_defaults(func=run)


def format_info(info: RecordingInfo) -> str:
    """Human-readable summary, a few lines."""
    lines = [f"{info.path}: {info.size_bytes} bytes, {info.message_count} messages in {info.chunk_count} chunks"]
    if not info.finished:
        lines.append(f"  UNFINISHED (no summary): run `missionlog recover {info.path} -o OUT.mcap`")
    if info.start_ns is not None and info.end_ns is not None:
        lines.append(f"  log time {info.start_ns} .. {info.end_ns} ns ({info.duration_s:.3f} s of mission clock)")
    ms = info.mission_start
    if ms is not None:
        start = ms.start_name or f"({ms.start_row}, {ms.start_col})"
        lines.append(
            f"  scenario {ms.scenario_name} ({ms.scenario_hash[:12]}), grid {ms.grid.rows}x{ms.grid.cols}, "
            f"start {start}, rescuer {ms.rescuer}, planner {ms.planner}/{ms.preset}, seed {ms.seed}, "
            f"{ms.mode}, missionlog {ms.software_version}"
        )
        clock = ms.start_time or "not recorded (missionlog 0.1.0: log times from 1970-01-01)"
        cell = f"{ms.grid.ground_cell_size_m:.1f} m cells on the ground" if ms.grid.ground_cell_size_m else "cell size in CRS units"
        speed = f", {ms.ground_speed_m_s:g} m/s" if ms.ground_speed_m_s else ""
        agl = f", {ms.agl_m:g} m above terrain ({ms.terrain})" if ms.agl_m else ""
        lines.append(f"  start {clock} ({ms.clock}), {ms.step_seconds:.3g} s a step{speed}, {cell}{agl}")
    oc = info.outcome
    if oc is not None:
        lines.append(
            f"  outcome: {'found' if oc.found else 'not found'} after {oc.steps} steps ({oc.reason}), "
            f"discounted reward {oc.discounted_reward:.4g}, undiscounted {oc.undiscounted_reward:.4g}"
        )
    else:
        lines.append("  outcome: none (the mission did not end cleanly)")
    lines.append(f"  simulated truth: {'yes' if info.has_truth else 'no'}")
    width = max((len(t) for t in info.topics), default=0)
    for topic, t in info.topics.items():
        version = f" v{t.schema_version}" if t.schema_version is not None else ""
        lines.append(f"  {topic:<{width}}  {t.count:>7}  {t.schema_name}{version}")
    return "\n".join(lines)


def pos_lines(prior: str, steps: list[int], pos: list[float], *, points: int = 8) -> list[str]:
    """POS against time in a few lines: the cumulative POS at evenly spaced steps and at the end."""
    if not steps:
        return []
    idx = sorted({round(i * (len(steps) - 1) / (points - 1)) for i in range(points)}) if len(steps) > 1 else [0]
    series = ", ".join(f"{steps[i]}: {pos[i]:.3f}" for i in idx)
    return [f"  cumulative POS ({prior} prior) against step: {series}"]


def fleet_lines(fleet: list[dict]) -> list[str]:
    """One line an aircraft of a fleet recording: launch cell, sorties, steps and minutes flown."""
    lines = [f"  fleet: {len(fleet)} aircraft"]
    for a in fleet:
        lines.append(f"    {a['name']}: launch ({a['start'][0]}, {a['start'][1]}), {a['sorties']} sorties, "
                     f"{a['steps']} steps flown ({a['minutes_flown']:.1f} min); battery {a['endurance_min']:.1f} min "
                     f"({a['endurance_steps']} cells at {a['speed_m_s']:g} m/s), swap {a['swap_min']:g} min "
                     f"({a['swap_steps']} steps)" + (f"; out of the search at step {a['out_step']}"
                                                       if a.get("out_step") is not None else ""))
    return lines


def run(args: argparse.Namespace) -> int:
    info = summarize(args.recording)
    search = None
    if info.finished and info.mission_start is not None:
        prior, steps, pos = pos_series(args.recording)
        search = {"prior": prior, "steps": steps.tolist(), "pos": pos.tolist()}
    fleet = None
    if info.mission_start is not None and is_fleet(info.mission_start):
        fleet = fleet_summary(load_fleet(args.recording, allow_incomplete=not info.finished))
    if args.json:
        print_json({**info.model_dump(mode="json"), "search_pos": search, "fleet": fleet})
    else:
        text = format_info(info)
        if fleet is not None:
            text += "\n" + "\n".join(fleet_lines(fleet))
        if search is not None:
            text += "\n" + "\n".join(pos_lines(search["prior"], search["steps"], search["pos"]))
        print(printable_lines(text.rstrip("\n")))  # names and versions come from the file: never raw
    return 0
