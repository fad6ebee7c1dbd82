"""Figure 7 (trajectory over the reward map, fading with time), drawn from the MCAP log."""

from __future__ import annotations

import matplotlib.image
import numpy as np
import pytest
from _export_fixtures import CELLS, START, TARGET, reward_maps, write_fixture
from matplotlib.collections import LineCollection

from missionlog.core.errors import InputError
from missionlog.views.figures.trajectory import (
    ALPHA_END,
    ALPHA_START,
    TrajectoryPanel,
    panel_from_recording,
    plot_trajectory,
    segment_alphas,
    trajectory_figure,
    trajectory_segments,
)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("fig")
    return write_fixture(d / "pomcp.mcap"), write_fixture(d / "lawn.mcap", planner="lawnmower", truth=False)


def test_alphas_fade_with_time() -> None:
    a = segment_alphas(5)
    assert a.tolist() == pytest.approx([1.0, 0.78, 0.56, 0.34, 0.12])
    assert segment_alphas(1).tolist() == [ALPHA_START] and segment_alphas(0).size == 0
    assert np.all(np.diff(segment_alphas(100)) < 0) and segment_alphas(100)[-1] == pytest.approx(ALPHA_END)


def test_segments_are_col_row() -> None:
    segs = trajectory_segments(np.array([(7, 24), (7, 25), (8, 25)]))
    assert segs.tolist() == [[[24, 7], [25, 7]], [[25, 7], [25, 8]]]


def test_panel_from_recording(recordings) -> None:
    panel = panel_from_recording(recordings[0])
    assert panel.cells.tolist() == [list(START), *[list(c) for c in CELLS]]
    assert np.array_equal(panel.reward, reward_maps()[1])  # the last map revision
    assert panel.target == TARGET and panel.found_step == 5 and panel.start == START
    assert panel.title == "pomcp from north, rescuer 1: found in 6 steps"
    assert panel_from_recording(recordings[1]).target is None


def test_figure_two_panels_share_scale(recordings) -> None:
    panels = [panel_from_recording(p) for p in recordings]
    fig = trajectory_figure(panels)
    axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(axes) == 2 and len(fig.axes) == 3  # two panels and one colour bar
    for ax, panel in zip(axes, panels, strict=True):
        (lc,) = [c for c in ax.collections if isinstance(c, LineCollection)]
        assert len(lc.get_segments()) == len(CELLS)
        np.testing.assert_allclose(lc.get_colors()[:, 3], segment_alphas(len(CELLS)))
        (img,) = ax.images
        assert img.get_clim() == pytest.approx((0.0, float(reward_maps()[1].max())))
        assert ax.get_title() == panel.title


def test_plot_trajectory_png(recordings, tmp_path) -> None:
    out = plot_trajectory(list(recordings), tmp_path / "fig7.png", dpi=50)
    img = matplotlib.image.imread(out)
    assert img.shape[:2] == (round(5.2 * 50), round(2 * 6.4 * 50))
    assert not list(tmp_path.glob(".fig7*"))
    one = plot_trajectory(recordings[0], tmp_path / "one.png", dpi=50)
    assert matplotlib.image.imread(one).shape[1] == round(6.4 * 50)


def test_no_reward_map_still_draws() -> None:
    panel = TrajectoryPanel(title="t", reward=None, cells=np.array([(0, 0), (0, 1)]), start=(0, 0), shape=(3, 4))
    fig = trajectory_figure([panel])
    assert len(fig.axes) == 1 and not fig.axes[0].images


def test_bad_inputs(tmp_path) -> None:
    with pytest.raises(InputError, match=r"^recordings"):
        trajectory_figure([])
    with pytest.raises(InputError, match=r"^recording"):
        plot_trajectory(tmp_path / "missing.mcap", tmp_path / "x.png")
    with pytest.raises(InputError, match=r"^recordings"):
        plot_trajectory([tmp_path / "a.mcap"] * 5, tmp_path / "x.png")


def test_a_fleet_recording_draws_every_aircraft_in_its_colour(tmp_path) -> None:
    """Each aircraft's moves, read back by the fleet reader, are one line collection in its fleet colour,
    fading with the mission clock; the recording's sorties restart at each launch cell."""
    from _mission_helpers import SORTIE_FLEET, fleet_recording

    from missionlog.readback.fleet import load_fleet
    from missionlog.views.fleet_colours import fleet_colour

    rec = fleet_recording(tmp_path)
    panel = panel_from_recording(rec)
    lf = load_fleet(rec)
    names = [a["name"] for a in SORTIE_FLEET]
    assert [t.name for t in panel.fleet] == names and [t.index for t in panel.fleet] == [0, 1]
    for track in panel.fleet:
        logged = [(t, (a.from_row, a.from_col), (a.robot_row, a.robot_col))
                  for t in sorted(lf.aircraft) for a in lf.aircraft[t] if a.aircraft == track.name]
        assert list(track.moves) == logged and logged
    assert panel.steps == lf.outcome.steps
    fig = trajectory_figure([panel])
    ax = fig.axes[0]
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert [lc.get_label() for lc in lines] == names  # no single-aircraft path: only the launch cell
    for i, (lc, track) in enumerate(zip(lines, panel.fleet, strict=True)):
        colors = lc.get_colors()
        assert len(lc.get_segments()) == len(track.moves)
        np.testing.assert_allclose(colors[:, :3], np.tile(np.array(fleet_colour(i)) / 255.0, (len(colors), 1)))
        assert np.all(np.diff(colors[:, 3]) <= 0)  # later moves fade
        first = track.moves[0]
        assert lc.get_segments()[0].tolist() == [[first[1][1], first[1][0]], [first[2][1], first[2][0]]]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend[:2] == names and "start" in legend
