"""poa of a fleet recording (issue 29): every aircraft's looks count, against the recording's own /search/pos
and an independent Bayes filter; per-aircraft coverage."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _mission_helpers import SORTIE_FLEET, fleet_recording, walker

from missionlog.cli import main
from missionlog.readback.fleet import load_fleet
from missionlog.views.poa import poa_snapshot
from planner.belief import BayesUpdater
from planner.model import SearchProblem

FLEET = SORTIE_FLEET
PLUS = ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))  # the default sensor: the cell and its 4 neighbours


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return fleet_recording(tmp_path_factory.mktemp("fleet"))


def _looks(lf):
    """Every aircraft's look in the order of the observations (step, then the logged order)."""
    return [m for t in sorted(lf.aircraft) for m in lf.aircraft[t]]


def test_pos_curve_and_poa_are_the_recordings_own_search_pos(recording: Path) -> None:
    lf = load_fleet(recording)
    snap = poa_snapshot(recording, prior="map")
    assert snap.step == snap.last_step == lf.n_steps - 1
    logged = [lf.search_pos[t].pos for t in range(lf.n_steps)]
    np.testing.assert_allclose(snap.pos_curve[1:], logged, atol=1e-12)
    assert snap.pos_curve.size == lf.n_steps + 1
    np.testing.assert_allclose(snap.poa, lf.search_pos[lf.n_steps - 1].poa.to_numpy(), atol=1e-12)
    both = [t for t in lf.aircraft if len(lf.aircraft[t]) == 2]
    assert both  # steps where both aircraft looked: the step's POS increment is the two looks'
    t = both[len(both) // 2]
    assert snap.pos_curve[t + 1] - snap.pos_curve[t] == pytest.approx(lf.search_pos[t].pos_increment, abs=1e-9)


def test_truth_poa_pos_and_coverage_against_an_independent_filter(recording: Path) -> None:
    lf = load_fleet(recording)
    truth = walker().truth
    at = 25
    problem = SearchProblem(np.zeros(truth.shape), (0, 0))
    upd = BayesUpdater(prior=truth)
    belief = upd.initial(problem)
    state = problem.initial_state()
    covered = {a.name: np.zeros(truth.shape, dtype=bool) for a in lf.fleet.aircraft}
    looks = {a.name: 0 for a in lf.fleet.aircraft}
    for o in _looks(lf):
        if o.step > at:
            break
        state = type(state)(robot=(o.robot_row, o.robot_col), battery=0, visited=state.visited)
        belief = upd.update(belief, state, 0, o.observation)
        looks[o.aircraft] += 1
        for dr, dc in PLUS:
            r, c = o.robot_row + dr, o.robot_col + dc
            if 0 <= r < truth.shape[0] and 0 <= c < truth.shape[1]:
                covered[o.aircraft][r, c] = True
    union = covered["alpha"] | covered["bravo"]
    snap = poa_snapshot(recording, step=at, prior="truth")
    np.testing.assert_allclose(snap.poa, belief.probabilities(), atol=1e-12)
    assert snap.pos == pytest.approx(float(truth[union].sum()), abs=1e-12)
    np.testing.assert_array_equal(snap.searched, union)
    for name in ("alpha", "bravo"):
        np.testing.assert_array_equal(snap.coverage[name], covered[name])
        assert snap.aircraft_looks[name] == looks[name] > 5
    # each look's increment is booked to its aircraft: the shares add up to the POS (one prior, no rebase)
    assert sum(snap.aircraft_pos.values()) == pytest.approx(snap.pos, abs=1e-12)
    summary = snap.summary()
    assert [a["name"] for a in summary["aircraft"]] == ["alpha", "bravo"]
    assert [a["searched_cells"] for a in summary["aircraft"]] == [int(covered[n].sum()) for n in ("alpha", "bravo")]


def test_cli_writes_every_format_of_a_fleet_recording(recording: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p.geojson"
    assert main(["poa", str(recording), "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    snap = poa_snapshot(recording, prior=report["prior"])
    assert report["pos"] == pytest.approx(snap.pos) and report["searched_cells"] == int(snap.searched.sum()) > 0
    feats = json.loads(out.read_text())["features"]
    by_cell = {(f["properties"]["row"], f["properties"]["col"]): f["properties"] for f in feats}
    for (r, c), props in by_cell.items():
        assert props["aircraft"] == [n for n in ("alpha", "bravo") if snap.coverage[n][r, c]]
        assert props["searched"] == bool(props["aircraft"])
    for fmt, name in (("csv", "p.csv"), ("kml", "p.kml"), ("caltopo", "c.geojson")):
        assert main(["poa", str(recording), "--format", fmt, "-o", str(tmp_path / name)]) == 0
        assert (tmp_path / name).stat().st_size > 0
    capsys.readouterr()
