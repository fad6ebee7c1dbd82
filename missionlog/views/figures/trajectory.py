"""The paper's Figure 7: the flown trajectory over the reward map, fading with search time.

One panel per recording (two side by side to compare planners on the same incident). Each
panel shows the last reward map revision of the recording (``/fusion/map``), the path from the
launch cell through every ``/uas/observation`` cell with opacity decreasing with time (as in the
paper's figure), the start, the simulated target (``/sim/truth``) and where it was found. A
fleet recording has no ``/uas/observation``: each aircraft's sorties (``/fleet/aircraft``, from
its launch cell) are drawn in its fleet colour, fading with the mission clock, named in the legend.
All read from the MCAP log; matplotlib with the Agg backend, headless.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from missionlog.core.errors import InputError, RecordingError  # noqa: E402
from missionlog.core.files import write_atomic  # noqa: E402
from missionlog.log import topics  # noqa: E402
from missionlog.log.schemas import FusionMap, MissionOutcome, MissionStart, SimTruth, UasObservation  # noqa: E402
from missionlog.log.schemas.fleet import FleetAircraftStep  # noqa: E402
from missionlog.readback.reader import Recording  # noqa: E402
from missionlog.views.fleet_colours import fleet_colour  # noqa: E402

ALPHA_START = 1.0  # opacity of the first move
ALPHA_END = 0.12  # opacity of the last move


@dataclass(frozen=True)
class TrajectoryPanel:
    """What one panel draws: reward (rows, cols), cells (n, 2) from the launch cell on, start/target."""

    title: str
    reward: np.ndarray | None  # (rows, cols) reward mean, or None (blank background)
    cells: np.ndarray  # (n, 2) int (row, col): the launch cell, then the cell after each move
    start: tuple[int, int]
    target: tuple[int, int] | None = None
    found_step: int | None = None  # index into the moves (0-based step) when the target was found
    shape: tuple[int, int] | None = None  # (rows, cols) when there is no reward map
    fleet: tuple[FleetTrack, ...] = ()  # a fleet recording: one track per aircraft (``cells`` is the launch only)
    found_cell: tuple[int, int] | None = None  # where a fleet found the target
    steps: int = 0  # the mission clock's steps (a fleet's fading runs over them)


@dataclass(frozen=True)
class FleetTrack:
    """One aircraft of a fleet recording: its name, its place in the fleet, each move as (step, from, to)."""

    name: str
    index: int
    moves: tuple[tuple[int, tuple[int, int], tuple[int, int]], ...]


def segment_alphas(n_segments: int, *, start: float = ALPHA_START, end: float = ALPHA_END) -> np.ndarray:
    """Opacity of each of ``n_segments`` moves, decreasing linearly from ``start`` to ``end``."""
    if n_segments <= 0:
        return np.zeros(0)
    if n_segments == 1:
        return np.array([start])
    return np.linspace(start, end, n_segments)


def trajectory_segments(cells: np.ndarray) -> np.ndarray:
    """(n-1, 2, 2) line segments in plot coordinates (x = col, y = row) between consecutive cells."""
    c = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    xy = c[:, ::-1]
    return np.stack([xy[:-1], xy[1:]], axis=1)


def panel_from_recording(mcap_path: str | Path, *, title: str | None = None) -> TrajectoryPanel:
    """Read one recording's last reward map, flown cells, start, target and outcome from its MCAP log."""
    path = Path(mcap_path)
    if not path.is_file():
        raise InputError(f"recording: {str(path)!r} does not exist")
    start: MissionStart | None = None
    reward: np.ndarray | None = None
    target: tuple[int, int] | None = None
    cells: list[tuple[int, int]] = []
    found_step: int | None = None
    outcome: MissionOutcome | None = None
    moves: dict[str, list[tuple[int, tuple[int, int], tuple[int, int]]]] = {}
    order: dict[str, int] = {}
    found_cell: tuple[int, int] | None = None
    wanted = [topics.MISSION_START, topics.FUSION_MAP, topics.UAS_OBSERVATION, topics.SIM_TRUTH,
              topics.MISSION_OUTCOME, topics.FLEET_AIRCRAFT]
    for env in Recording(path).messages(wanted, truth=True):  # the target is drawn: simulated only
        msg = env.message
        if isinstance(msg, MissionStart):
            start = msg
            cells.append((msg.start_row, msg.start_col))
        elif isinstance(msg, FusionMap):
            reward = np.array(msg.reward_mean.to_numpy(), dtype=np.float64)
        elif isinstance(msg, UasObservation):
            cells.append((msg.robot_row, msg.robot_col))
            if msg.observation == 1 and found_step is None:
                found_step = msg.step
        elif isinstance(msg, FleetAircraftStep):
            order.setdefault(msg.aircraft, msg.index)
            moves.setdefault(msg.aircraft, []).append(
                (msg.step, (msg.from_row, msg.from_col), (msg.robot_row, msg.robot_col)))
            if msg.found and found_cell is None:
                found_cell = (msg.robot_row, msg.robot_col)
        elif isinstance(msg, SimTruth):
            target = (msg.target_row, msg.target_col)
        elif isinstance(msg, MissionOutcome):
            outcome = msg
    if start is None:
        raise RecordingError(f"{path}: no {topics.MISSION_START} message")
    if title is None:
        where = start.start_name or f"({start.start_row}, {start.start_col})"
        rescuer = f", rescuer {start.rescuer}" if start.rescuer is not None else ""
        end = ""
        if outcome is not None:
            end = f": found in {outcome.steps} steps" if outcome.found else f": not found ({outcome.reason}, {outcome.steps} steps)"
        title = f"{start.planner} from {where}{rescuer}{end}"
    return TrajectoryPanel(
        title=title,
        reward=reward,
        cells=np.array(cells, dtype=np.int64),
        start=(start.start_row, start.start_col),
        target=target,
        found_step=found_step,
        shape=(start.grid.rows, start.grid.cols),
        fleet=tuple(FleetTrack(n, order[n], tuple(m)) for n, m in sorted(moves.items(), key=lambda kv: order[kv[0]])),
        found_cell=found_cell,
        steps=outcome.steps if outcome is not None else max((m[-1][0] + 1 for m in moves.values()), default=0),
    )


def draw_panel(ax: matplotlib.axes.Axes, panel: TrajectoryPanel, *, vmin: float | None = None,
               vmax: float | None = None, cmap: str = "viridis") -> matplotlib.image.AxesImage | None:
    """Draw one panel on ``ax`` (row 0 at the top, as the grid is); returns the reward image."""
    rows, cols = panel.reward.shape if panel.reward is not None else (panel.shape or (1, 1))
    image = None
    if panel.reward is not None:
        image = ax.imshow(panel.reward, cmap=cmap, vmin=vmin, vmax=vmax, origin="upper", interpolation="nearest",
                          extent=(-0.5, cols - 0.5, rows - 0.5, -0.5))
    segs = trajectory_segments(panel.cells)
    if len(segs):
        colors = np.zeros((len(segs), 4))
        colors[:, :3] = (1.0, 0.15, 0.1)
        colors[:, 3] = segment_alphas(len(segs))
        ax.add_collection(LineCollection(segs, colors=colors, linewidths=2.0, capstyle="round", zorder=3))
    for track in panel.fleet:
        _draw_track(ax, track, panel.steps)
    ax.plot(panel.start[1], panel.start[0], marker="^", ms=11, mec="black", mfc="lime", ls="none", zorder=5,
            label="start")
    if panel.target is not None:
        ax.plot(panel.target[1], panel.target[0], marker="*", ms=16, mec="black", mfc="magenta", ls="none",
                zorder=6, label="target")
    found = panel.found_cell
    if found is None and panel.found_step is not None and panel.found_step + 1 < len(panel.cells):
        found = tuple(panel.cells[panel.found_step + 1])
    if found is not None:
        ax.plot(found[1], found[0], marker="o", ms=13, mec="white", mfc="none", mew=2.0, ls="none", zorder=6,
                label="found")
    ax.set_xlim(-0.5, cols - 0.5)
    ax.set_ylim(rows - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("column (west to east)")
    ax.set_ylabel("row (north to south)")
    ax.set_title(panel.title, fontsize=10)
    ax.legend(loc="lower right", fontsize=8, framealpha=0.8)
    return image


def _draw_track(ax: matplotlib.axes.Axes, track: FleetTrack, steps: int) -> None:
    """One aircraft's moves in its fleet colour, fading with the mission clock (one legend entry)."""
    if not track.moves:
        return
    segs = np.array([[[a[1], a[0]], [b[1], b[0]]] for _, a, b in track.moves], dtype=np.float64)
    clock = np.array([t for t, _, _ in track.moves], dtype=np.float64)
    span = max(steps - 1, 1)
    colors = np.zeros((len(segs), 4))
    colors[:, :3] = np.array(fleet_colour(track.index), dtype=np.float64) / 255.0
    colors[:, 3] = ALPHA_START + (ALPHA_END - ALPHA_START) * np.clip(clock / span, 0.0, 1.0)
    ax.add_collection(LineCollection(segs, colors=colors, linewidths=2.0, capstyle="round", zorder=3,
                                     label=track.name))


def trajectory_figure(panels: Sequence[TrajectoryPanel]) -> Figure:
    """A figure with the panels side by side, one shared reward colour scale and colour bar."""
    if not panels:
        raise InputError("recordings: at least one recording is needed")
    rewards = [p.reward for p in panels if p.reward is not None]
    vmin = min(float(r.min()) for r in rewards) if rewards else None
    vmax = max(float(r.max()) for r in rewards) if rewards else None
    fig = Figure(figsize=(6.4 * len(panels), 5.2), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    image = None
    for ax, panel in zip(axes, panels, strict=True):
        image = draw_panel(ax, panel, vmin=vmin, vmax=vmax) or image
    if image is not None:
        fig.colorbar(image, ax=list(axes), shrink=0.85, label="reward mean (last map revision)")
    fig.suptitle("Trajectory over the reward map (opacity decreases with search time)", fontsize=11)
    return fig


def plot_trajectory(mcap_paths: str | Path | Sequence[str | Path], png_path: str | Path, *, dpi: int = 120) -> Path:
    """Figure 7 of one recording or several side by side, written atomically to ``png_path``."""
    paths = [mcap_paths] if isinstance(mcap_paths, (str, Path)) else list(mcap_paths)
    if not 1 <= len(paths) <= 4:
        raise InputError(f"recordings: 1 to 4 recordings, got {len(paths)}")
    fig = trajectory_figure([panel_from_recording(p) for p in paths])
    out = Path(png_path)
    write_atomic(out, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    return out
