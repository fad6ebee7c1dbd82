"""Rerun export of a fleet recording (issue 29): each aircraft's entities read back with Rerun's own reader,
against what the recording logged (load_fleet)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _mission_helpers import SORTIE_FLEET, fleet_recording
from test_export_rerun import Rrd

from missionlog.cli import main
from missionlog.readback.fleet import load_fleet
from missionlog.views.rerun_export import export_rrd
from missionlog.views.rerun_fleet import FLEET_PALETTE, fleet_colour

FLEET = SORTIE_FLEET


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return fleet_recording(tmp_path_factory.mktemp("fleet"), max_steps=50)


@pytest.fixture(scope="module")
def exported(recording: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("rrd") / "f.rrd"
    summary = export_rrd(recording, out)
    return Rrd(out), summary, load_fleet(recording)


def _rgba(c: tuple[int, int, int]) -> int:
    return (c[0] << 24) | (c[1] << 16) | (c[2] << 8) | 255


def test_every_aircraft_has_its_entities_with_its_colour_and_name(exported) -> None:
    rrd, summary, lf = exported
    assert summary.warnings == []  # the fleet's step rewards add up to the outcome's reward
    assert summary.steps == [lf.n_steps]
    names = [a.name for a in lf.fleet.aircraft]
    assert names == ["alpha", "bravo"]
    colours = set()
    for i, name in enumerate(names):
        for e in ("map/fleet/{}/position", "map/fleet/{}/path", "geo/fleet/{}/position", "geo/fleet/{}/path",
                  "series/fleet/{}/battery", "series/fleet/{}/sortie"):
            assert "/" + e.format(name) in rrd.entities()
        style = rrd.static[f"/map/fleet/{name}/position"][-1]
        assert style["Points2D:labels"] == [name]
        assert style["Points2D:colors"] == [_rgba(FLEET_PALETTE[i])]
        assert rrd.static[f"/map/fleet/{name}/path"][-1]["LineStrips2D:colors"] == [_rgba(fleet_colour(i))]
        colours.add(style["Points2D:colors"][0])
    assert len(colours) == 2
    # a fleet recording has no single-aircraft track: no empty view of one
    assert "/map/uas" not in rrd.entities() and "/map/trajectory" not in rrd.entities()
    assert "/series/battery" not in rrd.entities()


def test_positions_batteries_and_sorties_are_the_logged_ones(exported) -> None:
    rrd, _, lf = exported
    for a in lf.fleet.aircraft:
        mine = [m for t in sorted(lf.aircraft) for m in lf.aircraft[t] if m.aircraft == a.name]
        assert len(mine) > 10
        rows = rrd.temporal[f"/map/fleet/{a.name}/position"]
        assert [r["step"] for r in rows] == [m.step for m in mine] == lf.flown_steps(a.name)
        got = np.array([r["Points2D:positions"][0] for r in rows])
        np.testing.assert_allclose(got, [(m.robot_col + 0.5, m.robot_row + 0.5) for m in mine])
        geo = np.array([r["GeoPoints:positions"][0] for r in rrd.temporal[f"/geo/fleet/{a.name}/position"]])
        np.testing.assert_allclose(geo, [(m.lat_deg, m.lon_deg) for m in mine])
        np.testing.assert_array_equal(rrd.scalars(f"/series/fleet/{a.name}/battery"), [m.battery for m in mine])
        np.testing.assert_array_equal(rrd.scalars(f"/series/fleet/{a.name}/sortie"), [m.sortie for m in mine])
        launched = [e for evs in lf.sorties.values() for e in evs if e.aircraft == a.name and e.kind == "launched"]
        assert max(m.sortie for m in mine) == len(launched) >= 2  # short batteries: several sorties


def test_path_is_one_strip_a_sortie_from_its_launch_cell(exported) -> None:
    rrd, _, lf = exported
    for a in lf.fleet.aircraft:
        mine = [m for t in sorted(lf.aircraft) for m in lf.aircraft[t] if m.aircraft == a.name]
        last = rrd.temporal[f"/map/fleet/{a.name}/path"][-1]
        assert last["step"] == mine[-1].step
        strips = last["LineStrips2D:strips"]
        assert len(strips) == mine[-1].sortie
        launch = (a.start[1] + 0.5, a.start[0] + 0.5)
        for k, strip in enumerate(strips, start=1):
            flown = [(m.robot_col + 0.5, m.robot_row + 0.5) for m in mine if m.sortie == k]
            np.testing.assert_allclose(strip, [launch, *flown])
        assert len(rrd.temporal[f"/geo/fleet/{a.name}/path"][-1]["GeoLineStrings:line_strings"]) == len(strips)


def test_shared_belief_sorties_log_and_series(exported) -> None:
    rrd, _, lf = exported
    assert len(rrd.temporal["/map/belief"]) == lf.n_steps
    events = [e for t in sorted(lf.sorties) for e in lf.sorties[t]]
    texts = [r["TextLog:text"][0] for r in rrd.temporal["/log/fleet"]]
    assert len(texts) == len(events)
    assert sorted(texts) == sorted(f"{e.aircraft} {e.kind} (sortie {e.sortie}, battery {e.battery})" for e in events)
    reward = rrd.scalars("/series/cumulative_reward")
    assert len(reward) == lf.n_steps
    np.testing.assert_allclose(reward, np.cumsum([lf.steps[t].reward for t in range(lf.n_steps)]))
    assert reward[-1] == pytest.approx(lf.outcome.undiscounted_reward)
    pos = rrd.scalars("/series/pos")
    np.testing.assert_allclose(pos, [lf.search_pos[t].pos for t in sorted(lf.search_pos)])


def test_cli_exports_a_fleet_recording(recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli.rrd"
    assert main(["export", str(recording), "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["rrd"] == str(out) and out.stat().st_size > 0
