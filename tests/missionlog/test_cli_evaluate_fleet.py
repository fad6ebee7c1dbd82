"""``missionlog evaluate search --aircraft``: Table II per fleet size, the scaling_efficiency contract, bad flags."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from missionlog.cli import main
from planner.fleet.evaluate import FleetOutcome

SMALL = [
    "evaluate", "search", "--rescuers", "2", "--starts", "west", "--runs-per-start", "2",
    "--workers", "1", "--no-progress", "--set", "tree_queries=50", "--max-steps", "150",
    "--planners", "fleet_pomcp,independent,fleet_greedy,fleet_lawnmower",
]


def test_json_per_fleet_size_and_scaling_efficiency(capsys) -> None:
    assert main([*SMALL, "--aircraft", "1,2", "--endurance-min", "8", "--swap-min", "2", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d["by_aircraft"]) == {"1", "2"}
    for k in ("1", "2"):
        avg = d["by_aircraft"][k]["average"]
        for p in ("fleet_pomcp", "independent", "fleet_greedy", "fleet_lawnmower"):
            assert set(avg[p]) >= {"localization_ratio", "mean_steps_to_find", "mean_minutes_to_find", "pos_at_steps"}
            if avg[p]["mean_steps_to_find"] is not None:
                assert avg[p]["mean_minutes_to_find"] == pytest.approx(
                    avg[p]["mean_steps_to_find"] * d["settings"]["step_minutes"])
            eta = d["scaling_efficiency"][p][k]
            assert set(eta) == {"average", "rescuers"} and set(eta["rescuers"]) == {"2"}
        assert "comparisons" in avg  # against the reference, fleet_lawnmower
    se = d["scaling_efficiency"]["fleet_greedy"]
    t1 = d["by_aircraft"]["1"]["average"]["fleet_greedy"]["mean_steps_to_find"]
    t2 = d["by_aircraft"]["2"]["average"]["fleet_greedy"]["mean_steps_to_find"]
    if t1 is not None and t2 is not None:
        assert se["2"]["average"] == pytest.approx(t1 / (2 * t2))
    s = d["settings"]
    # 8 min at 5 m/s over the scenario's cells; 2 min of swap rounded up to whole steps
    assert s["endurance_steps"] == int(8 * 60 * 5 / s["cell_m"]) and s["sorties"] is None
    assert s["swap_steps"] == math.ceil(2 * 60 * 5 / s["cell_m"])
    assert "fleet_pomcp_vs_independent" in d["coordination"]["2"]


def test_text_table_names_each_fleet_size(capsys) -> None:
    assert main([*SMALL[:-1], "fleet_greedy", "--aircraft", "1,2"]) == 0
    text = capsys.readouterr().out
    assert "== 1 aircraft ==" in text and "== 2 aircraft ==" in text and "scaling efficiency fleet_greedy" in text


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--aircraft", "0"], "--aircraft: fleet sizes"),
        (["--aircraft", "1,x"], "--aircraft"),
        (["--aircraft", "2", "--endurance-min", "-3"], "--endurance-min"),
        (["--aircraft", "2", "--planners", "astar"], "--planners: unknown planner 'astar'"),
        (["--aircraft", "2", "--sweep", "c=1,2", "--png", "never.png"], "--png: not with --sweep"),
        (["--aircraft", "2", "--sweep", "nonsense=1"], "--sweep: nonsense=1"),
    ],
)
def test_bad_fleet_flags_exit_2_with_one_line(capsys, flags, needle) -> None:
    assert main(["evaluate", "search", "--runs-per-start", "1", "--no-progress", *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


RESUME = [*SMALL[:-1], "fleet_pomcp,fleet_greedy", "--aircraft", "1,2", "--endurance-min", "8", "--swap-min", "2",
          "--json"]


def _table_only(d: dict) -> dict:
    """The JSON without what differs between runs of the same episodes (wall times, where they came from)."""
    d = json.loads(json.dumps(d))
    for key in ("wall_s", "episodes_run", "episodes_resumed", "results", "workers", "engine", "ray_nodes"):
        d["settings"].pop(key, None)
    for table in d["by_aircraft"].values():
        table.pop("timing", None)
        table["settings"].pop("wall_s", None)
    return d


def test_results_file_resumes_and_gives_the_fresh_table(capsys, tmp_path) -> None:
    """Runs 1 then 2 a start on one file: the second run flies only run 1, and its table is a fresh run's."""
    path = tmp_path / "fleet.jsonl"
    one = [*RESUME[:RESUME.index("--runs-per-start") + 1], "1", *RESUME[RESUME.index("--runs-per-start") + 2:]]
    assert main([*one, "--results", str(path)]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["settings"]["episodes_run"] == 4 and first["settings"]["episodes_resumed"] == 0
    assert main([*RESUME, "--results", str(path)]) == 0
    resumed = json.loads(capsys.readouterr().out)
    assert resumed["settings"]["episodes_run"] == 4 and resumed["settings"]["episodes_resumed"] == 4
    assert main(RESUME) == 0
    fresh = json.loads(capsys.readouterr().out)
    assert _table_only(resumed) == _table_only(fresh)
    # read back with json alone: a header, then one line an episode with its fleet fields
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    assert lines[0]["format"] == "missionlog.results" and lines[0]["settings"]["sweep_keys"] == ["aircraft"]
    assert lines[0]["settings"]["fleet"]["endurance_steps"] == fresh["settings"]["endurance_steps"]
    got = {(x["planner"], x["fleet"]["aircraft"], x["run"]): x for x in lines[1:]}
    assert len(got) == 8 == len(fresh["episodes"])
    for e in fresh["episodes"]:
        x = got[(e["planner"], e["aircraft"], e["run"])]
        assert (x["found"], x["steps"], x["fleet"]["found_by"], x["fleet"]["sorties"], x["set"]) == (
            e["found"], e["steps"], e["found_by"], e["sorties"], {"aircraft": e["aircraft"]})
        assert len(x["fleet"]["flown_steps"]) == e["aircraft"]
    # every episode in the file: nothing runs, the same table
    assert main([*RESUME, "--results", str(path)]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["settings"]["episodes_run"] == 0 and _table_only(again) == _table_only(fresh)


def test_results_file_of_other_settings_or_a_bad_line_is_refused(capsys, tmp_path) -> None:
    path = tmp_path / "fleet.jsonl"
    assert main([*RESUME, "--results", str(path)]) == 0
    capsys.readouterr()
    before = path.read_bytes()
    other = [*RESUME[:RESUME.index("8")], "9", *RESUME[RESUME.index("8") + 1:]]  # another battery
    assert main([*other, "--results", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "written with other settings (fleet is" in err and "\n" not in err
    single = [*SMALL[:-1], "greedy", "--json"]  # a single-aircraft evaluation on the fleet's file
    assert main([*single, "--results", str(path)]) == 2
    assert "other settings" in capsys.readouterr().err
    assert path.read_bytes() == before
    lines = path.read_text().splitlines()
    bad = json.loads(lines[1])
    bad["fleet"]["flown_steps"] = [*bad["fleet"]["flown_steps"], 3]
    lines[1] = json.dumps(bad)
    path.write_text("\n".join(lines) + "\n")
    assert main([*RESUME, "--results", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "line 2" in err and "flown_steps" in err and "\n" not in err
    bad.pop("fleet")
    lines[1] = json.dumps(bad)
    path.write_text("\n".join(lines) + "\n")
    assert main([*RESUME, "--results", str(path)]) == 2
    assert "line 2: fleet: missing in a fleet evaluation's file" in capsys.readouterr().err


def test_takeoff_landing_allowance_comes_off_each_battery(capsys) -> None:
    assert main([*SMALL[:-1], "fleet_greedy", "--aircraft", "1", "--endurance-min", "8", "--takeoff-landing-min", "1.5",
                 "--json"]) == 0
    s = json.loads(capsys.readouterr().out)["settings"]
    assert s["endurance_steps"] == int(6.5 * 60 * 5 / s["cell_m"]) and s["takeoff_landing_min"] == 1.5
    assert main([*SMALL[:-1], "fleet_greedy", "--aircraft", "1", "--takeoff-landing-min", "1"]) == 2
    assert "--takeoff-landing-min: only with --endurance-min" in capsys.readouterr().err


def test_png_of_a_fleet_evaluation(tmp_path, capsys) -> None:
    png = tmp_path / "fleet.png"
    assert main([*RESUME, "--png", str(png)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from matplotlib.image import imread

    assert imread(str(png)).shape[1] > imread(str(png)).shape[0] * 2  # a panel per fleet size and the times
    from missionlog.views.figures.fleet import fleet_figure, found_curve

    assert len(fleet_figure(d).axes) == 3
    eps = [{"found": True, "steps": 2}, {"found": False, "steps": 5}, {"found": True, "steps": 4}, {"found": True,
                                                                                                 "steps": 9}]
    assert found_curve(eps, 5).tolist() == [0, 0, 0.25, 0.25, 0.5, 0.5]  # hand-worked: 2 then 4; 9 is beyond


def test_two_local_workers_give_the_one_worker_table(capsys) -> None:
    """The fleet episodes on the local engine's forked workers (batches of one): the same table."""
    args = [*RESUME, "--rescuers", "2", "--starts", "west,north"]
    assert main([*args, "--workers", "1"]) == 0
    one = json.loads(capsys.readouterr().out)
    assert main([*args, "--workers", "2", "--batch-size", "1"]) == 0
    two = json.loads(capsys.readouterr().out)
    assert two["settings"]["engine"] == "local" and two["settings"]["workers"] == 2
    assert _table_only(one) == _table_only(two)


def test_a_failed_episode_is_named_after_the_others_finished() -> None:
    """An episode that raises is reported with its id and fleet size; the others are flown and told."""
    from missionlog.evaluation.executors import open_executor
    from missionlog.evaluation.fleet_runs import EngineFleetRunner
    from missionlog.evaluation.runs import EvaluationFailed
    from planner.fleet.evaluate import FleetEpisodes, fleet_settings_from

    class Breaks(FleetEpisodes):
        def run(self, rescuer, start, run, planner, k):  # type: ignore[override]
            if run == 1 and k == 2:
                raise ValueError("battery: boom")
            return FleetOutcome(rescuer, start, run, planner, (0, 0), True, 5, 0.0, 0.0, 0.0, 0.0, aircraft=k)

    settings = fleet_settings_from({"runs_per_start": 2, "planners": ["fleet_greedy"], "aircraft": [1, 2]})
    episodes = Breaks({}, {"a": (0, 0)}, np.ones((2, 2)) / 4, settings)
    ids = [(1, "a", r, "fleet_greedy", k) for r in (0, 1) for k in (1, 2)]
    got: list = []
    engine = open_executor("local", workers=1)
    with pytest.raises(EvaluationFailed, match=r"run 1, planner fleet_greedy\) \[aircraft=2\]: ValueError: battery: boom"):
        for o in EngineFleetRunner(engine, batch_size=2)(episodes, ids):
            got.append((o.run, o.aircraft))
    engine.close()
    assert sorted(got) == [(0, 1), (0, 2), (1, 1)]


SWEEP = ["evaluate", "search", "--rescuers", "2", "--starts", "west,north", "--runs-per-start", "2", "--workers", "1",
         "--no-progress", "--max-steps", "150", "--planners", "fleet_greedy,fleet_lawnmower", "--aircraft", "1,2"]


def test_a_fleet_sweep_is_each_combination_run_alone_and_resumes(capsys, tmp_path) -> None:
    """``--sweep`` with ``--aircraft``: each combination's tables are those of ``--set`` with its values; the
    results file keeps the swept values in each line's ``set`` and a rerun flies nothing."""
    results = tmp_path / "sweep.jsonl"
    assert main([*SWEEP, "--sweep", "battery_max=40,80", "--results", str(results), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["sweep"] == {"battery_max": [40, 80]} and [c["set"] for c in d["combinations"]] == [
        {"battery_max": 40}, {"battery_max": 80}]
    for combo in d["combinations"]:
        assert main([*SWEEP, "--set", f"battery_max={combo['set']['battery_max']}", "--json"]) == 0
        alone = json.loads(capsys.readouterr().out)
        for k in ("1", "2"):
            for part in ("average", "rescuers"):
                assert combo["by_aircraft"][k][part] == alone["by_aircraft"][k][part]
        assert combo["episodes"] == alone["episodes"]
        assert combo["scaling_efficiency"] == alone["scaling_efficiency"]
        assert combo["settings"]["episodes_run"] == 2 * 2 * 2 * 2  # planners, sizes, starts, runs
    assert d["combinations"][0]["episodes"] != d["combinations"][1]["episodes"]  # the swept value is flown
    row = d["summary"][0]["planners"]["fleet_greedy"]["2"]
    assert row["localization_ratio"] == d["combinations"][0]["by_aircraft"]["2"]["average"]["fleet_greedy"][
        "localization_ratio"]
    lines = [json.loads(x) for x in results.read_text().splitlines()]
    assert lines[0]["settings"]["sweep_keys"] == ["aircraft", "battery_max"]
    assert sorted({json.dumps(x["set"], sort_keys=True) for x in lines[1:]}) == sorted(
        json.dumps({"aircraft": k, "battery_max": b}, sort_keys=True) for k in (1, 2) for b in (40, 80))
    assert main([*SWEEP, "--sweep", "battery_max=40,80", "--results", str(results), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    for a, b in zip(again["combinations"], d["combinations"], strict=True):
        assert a["settings"]["episodes_run"] == 0 and a["settings"]["episodes_resumed"] == 16
        assert _table_only(a) == _table_only(b)
    assert main([*SWEEP, "--sweep", "battery_max=40,80", "--results", str(results)]) == 0
    text = capsys.readouterr().out
    assert "=== battery_max=40 ===" in text and "battery_max=80 | fleet_greedy | 1:" in text


def test_failed_episodes_are_printed_one_a_line_and_exit_1(capsys) -> None:
    from missionlog.cli._common import print_failures
    from missionlog.evaluation.runs import EpisodeFailure, EvaluationFailed

    exc = EvaluationFailed([EpisodeFailure({"aircraft": 2}, (1, "west", 0, "fleet_pomcp"), "ValueError: x"),
                            EpisodeFailure({"aircraft": 4}, (1, "west", 3, "independent"), "battery: y")])
    assert print_failures(exc, "r.jsonl") == 1
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "missionlog evaluate: failed: episode (rescuer 1, start west, run 0, planner fleet_pomcp) [aircraft=2]: "
        "ValueError: x",
        "missionlog evaluate: failed: episode (rescuer 1, start west, run 3, planner independent) [aircraft=4]: "
        "battery: y",
        "missionlog evaluate: 2 episodes failed; the finished ones are in r.jsonl",
    ]


def test_a_bad_planner_setting_exits_2_before_the_results_file(capsys, tmp_path) -> None:
    """A plug-in section is checked by the planner's factory: still before any file is made."""
    results = tmp_path / "r.jsonl"
    assert main(["evaluate", "search", "--runs-per-start", "1", "--rescuers", "1", "--starts", "north",
                 "--no-progress", "--aircraft", "2", "--planners", "fleet_wedges", "--sweep",
                 "plugins.fleet_wedges.outside=0.2,2", "--results", str(results)]) == 2
    err = capsys.readouterr().err.strip()
    assert "plugins.fleet_wedges.outside: must be a number in 0..1, got 2" in err and "\n" not in err
    assert not results.exists()
