"""The fleet's Table II figure: how soon each fleet size finds the target, and its scaling efficiency.

Built from the summary of ``evaluate search --aircraft`` (:func:`planner.fleet.evaluate.summarize_fleet`,
the ``--json`` object), so a saved summary draws the same figure. One panel per fleet size: the
share of runs that found the target against minutes of the mission clock (one line per planner);
a last panel: the mean minutes to find per fleet size and planner, with eta_K = T_1 / (K T_K)
over each bar. Matplotlib, Agg backend, headless.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from missionlog.core.files import write_atomic  # noqa: E402
from missionlog.views.figures.search import planner_colors  # noqa: E402


def found_curve(episodes: list[Mapping[str, Any]], horizon: int) -> np.ndarray:
    """(horizon + 1,) share of ``episodes`` found within t steps, t = 0..horizon."""
    counts = np.zeros(horizon + 2, dtype=np.int64)
    for e in episodes:
        if e["found"]:
            counts[min(int(e["steps"]), horizon + 1)] += 1
    return np.cumsum(counts)[: horizon + 1] / max(1, len(episodes))


def fleet_figure(summary: Mapping[str, Any]) -> Figure:
    """The figure of a fleet evaluation's summary (see the module docstring)."""
    s = summary["settings"]
    sizes = sorted(int(k) for k in summary["by_aircraft"])
    planners = list(s["planners"])
    colors = planner_colors(planners)
    step_min = s.get("step_minutes") or None
    horizon = max([int(e["steps"]) for e in summary["episodes"]] + [1])
    unit = "minutes" if step_min else "steps"
    scale = step_min or 1.0
    fig = Figure(figsize=(4.6 * (len(sizes) + 1), 4.4), dpi=110)
    axes = fig.subplots(1, len(sizes) + 1)
    for ax, k in zip(axes[:-1], sizes, strict=True):
        for p in planners:
            eps = [e for e in summary["episodes"] if e["aircraft"] == k and e["planner"] == p]
            curve = found_curve(eps, horizon)
            ax.plot(np.arange(curve.size) * scale, 100 * curve, label=p, color=colors[p], lw=1.8)
        ax.set_title(f"{k} aircraft", fontsize=10)
        ax.set_xlabel(f"{unit} of the mission clock")
        ax.set_ylabel("runs that found the target (%)")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower right", title="planner", title_fontsize=8)
    _times_panel(axes[-1], summary, sizes, planners, colors, scale, unit)
    battery = f"{s['endurance_steps']}-step batteries, {s['swap_steps']}-step swaps" if s.get("endurance_steps") \
        else "one sortie each"
    fig.suptitle(f"Fleet Table II: {s['runs_per_start']} runs x {len(s['starts'])} starts x {len(s['rescuers'])} "
                 f"rescuers, preset {s['preset']}, seed {s['seed']}, {battery}, every aircraft from the start",
                 fontsize=10)
    fig.tight_layout()
    return fig


def _times_panel(ax: Any, summary: Mapping[str, Any], sizes: list[int], planners: list[str],
                 colors: Mapping[str, str], scale: float, unit: str) -> None:
    """Mean time to find (found runs) per fleet size and planner; eta_K over each bar."""
    x = np.arange(len(sizes), dtype=float)
    width = 0.8 / len(planners)
    for i, p in enumerate(planners):
        offs = x + (i - (len(planners) - 1) / 2) * width
        means = [summary["by_aircraft"][str(k)]["average"][p]["mean_steps_to_find"] for k in sizes]
        heights = [0.0 if m is None else m * scale for m in means]
        ax.bar(offs, heights, width, color=colors[p], label=p)
        for xo, h, k in zip(offs, heights, sizes, strict=True):
            eta = summary.get("scaling_efficiency", {}).get(p, {}).get(str(k), {}).get("average")
            if k > 1 and eta is not None:
                ax.text(xo, h, f"{eta:.2f}", ha="center", va="bottom", fontsize=7, rotation=90)
    ax.set_xticks(x, [str(k) for k in sizes])
    ax.set_xlabel("aircraft")
    ax.set_ylabel(f"mean {unit} to find (found runs)")
    ax.set_title("Time to find; eta_K = T_1 / (K T_K) over the bars", fontsize=9)


def write_fleet_figure(summary: Mapping[str, Any], path: str | Path) -> Path:
    """Write the figure as a PNG to ``path`` (atomically); returns the path."""
    fig = fleet_figure(summary)
    write_atomic(path, lambda tmp: fig.savefig(tmp, format="png"))
    return Path(path)
