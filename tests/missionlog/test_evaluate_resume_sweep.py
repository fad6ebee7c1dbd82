"""``evaluate search --results`` (resume after SIGKILL, refusal, failures) and ``--sweep`` on the local engine."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest
from _eval_helpers import ROOT, cli_env, cli_json, episode_lines, reduced, table_bytes

from missionlog.cli import main

RUNS = 4  # 3 planners x 2 starts x 4 runs = 24 episodes
N_EPISODES = 3 * 2 * RUNS


def test_resume_after_sigkill_runs_only_the_missing_episodes(tmp_path) -> None:
    """Kill an evaluation halfway (SIGKILL), rerun with the same file: same JSON, only the rest run."""
    results = tmp_path / "table.jsonl"
    args = reduced(RUNS, "--workers", "1", "--results", str(results))
    proc = subprocess.Popen([sys.executable, "-m", "missionlog", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, cwd=ROOT, env=cli_env())
    try:
        deadline = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline:
            if results.exists() and len(episode_lines(results)) >= N_EPISODES // 2:
                proc.send_signal(signal.SIGKILL)
                break
            time.sleep(0.002)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL, "the evaluation finished before it could be killed"
    before = episode_lines(results)
    assert N_EPISODES // 2 <= len(before) < N_EPISODES
    resumed = cli_json(args)
    uninterrupted = cli_json(reduced(RUNS, "--workers", "1"))
    assert table_bytes(resumed) == table_bytes(uninterrupted)
    assert resumed["settings"]["episodes_resumed"] == len(before)
    assert resumed["settings"]["episodes_run"] == N_EPISODES - len(before)
    after = episode_lines(results)
    keys = [(r["rescuer"], r["start"], r["run"], r["planner"]) for r in after]
    assert len(keys) == len(set(keys)) == N_EPISODES  # every episode once: nothing ran twice
    assert after[: len(before)] == before  # the first run's lines are untouched
    for rec in after:
        assert set(rec) >= {"rescuer", "start", "run", "planner", "seed", "outcome", "steps", "reward"}
        assert rec["seed"] == 0 and rec["outcome"] in ("found", "battery", "max_steps")
    # a third run has nothing left to do and gives the same table again
    again = cli_json(args)
    assert again["settings"]["episodes_run"] == 0 and table_bytes(again) == table_bytes(uninterrupted)


TINY = ["evaluate", "search", "--rescuers", "2", "--starts", "west", "--runs-per-start", "1",
        "--planners", "greedy,lawnmower", "--max-steps", "60", "--workers", "1", "--no-progress", "--json"]


def test_results_file_of_other_settings_is_refused(tmp_path, capsys) -> None:
    results = tmp_path / "r.jsonl"
    assert main([*TINY, "--results", str(results)]) == 0
    capsys.readouterr()
    content = results.read_bytes()
    assert main([*TINY, "--results", str(results), "--seed", "3"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--results" in err and "other settings" in err and "seed" in err
    assert results.read_bytes() == content  # nothing appended
    # another selection (more runs) is the same settings: it extends the file
    assert main([*TINY[:7], "2", *TINY[8:], "--results", str(results)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["settings"]["episodes_resumed"] == 2 and out["settings"]["episodes_run"] == 2
    (tmp_path / "x.jsonl").write_text('{"not": "ours"}\n')
    assert main([*TINY, "--results", str(tmp_path / "x.jsonl")]) == 2
    assert "not a missionlog results file" in capsys.readouterr().err


def test_an_episode_failing_for_its_own_reason_is_reported_with_its_id(tmp_path, capsys, monkeypatch) -> None:
    """One episode raises: exit 1, a line naming that episode; the other episodes are in the file."""
    from planner import evaluate

    real = evaluate._Episodes.run

    def flaky(self, rescuer, start, run, planner):
        if (rescuer, start, run, planner) == (2, "west", 0, "greedy"):
            raise RuntimeError("injected fault")
        return real(self, rescuer, start, run, planner)

    monkeypatch.setattr(evaluate._Episodes, "run", flaky)
    results = tmp_path / "r.jsonl"
    assert main([*TINY, "--results", str(results)]) == 1
    err = capsys.readouterr().err
    assert "episode (rescuer 2, start west, run 0, planner greedy): RuntimeError: injected fault" in err
    assert [(r["planner"], r["run"]) for r in episode_lines(results)] == [("lawnmower", 0)]


def test_ray_missing_says_how_to_install(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the extra were not installed
    assert main([*TINY, "--engine", "ray", "--results", str(tmp_path / "r.jsonl")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "pip install 'missionlog[ray]'" in err
    assert not (tmp_path / "r.jsonl").exists()  # nothing written


SWEEP = ["evaluate", "search", "--rescuers", "2", "--starts", "west", "--runs-per-start", "2",
         "--planners", "pomcp,greedy", "--max-steps", "80", "--workers", "2", "--no-progress", "--json"]


def test_sweep_is_one_table_per_combination_on_the_same_targets(tmp_path, capsys) -> None:
    png = tmp_path / "sweep.png"
    assert main([*SWEEP, "--sweep", "tree_queries=30,60", "--sweep", "c=20,50", "--png", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [c["set"] for c in out["combinations"]] == [
        {"tree_queries": 30, "c": 20}, {"tree_queries": 30, "c": 50},
        {"tree_queries": 60, "c": 20}, {"tree_queries": 60, "c": 50}]
    assert [r["set"] for r in out["summary"]] == [c["set"] for c in out["combinations"]]
    assert out["sweep"] == {"tree_queries": [30, 60], "c": [20, 50]}
    # greedy ignores POMCP's settings and flies the same targets: the same figures in every combination
    greedy = {json.dumps(c["rescuers"][0]["greedy"]) for c in out["combinations"]}
    assert len(greedy) == 1
    # each combination is exactly the table of a plain run with those settings
    assert main([*SWEEP, "--set", "tree_queries=60", "--set", "c=20"]) == 0
    single = json.loads(capsys.readouterr().out)
    assert table_bytes(out["combinations"][2]) == table_bytes(single)
    assert out["summary"][2]["pomcp"]["localization_ratio"] == single["average"]["pomcp"]["localization_ratio"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--sweep", "tree_queries"], "--sweep: 'tree_queries' must be KEY=V1,V2"),
        (["--sweep", "no_such_key=1,2"], "--sweep: no_such_key=1"),
        (["--sweep", "tree_queries=1,1"], "--sweep: tree_queries: a value is given twice"),
        (["--sweep", "tree_queries=10,20", "--set", "tree_queries=5"], "--sweep: tree_queries is also given"),
        (["--results", "r.txt"], "--results"),
        (["--engine", "local", "--ray-address", "127.0.0.1:1"], "--ray-address"),
        (["--batch-size", "0"], "--batch-size"),
    ],
)
def test_bad_engine_flags_exit_2_with_one_line(capsys, flags, needle) -> None:
    assert main([*TINY, *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and needle in err, err


def test_text_sweep_prints_every_table_and_the_summary(capsys) -> None:
    """Text tables per combination, the summary, and one progress bar over all 4 episodes."""
    argv = [a for a in SWEEP if a not in ("--json", "--no-progress")]
    assert main([*argv, "--planners", "greedy", "--sweep", "max_steps=40,80"]) == 0
    captured = capsys.readouterr()
    text = captured.out
    assert "== max_steps=40 ==" in text and "== max_steps=80 ==" in text
    assert "Sweep summary" in text.split("== max_steps=80 ==")[1]
    assert "4/4" in captured.err and "episodes/s" in captured.err and "/8" not in captured.err


def test_a_sweep_resumes_from_its_results_file_and_grows_with_new_values(tmp_path, capsys) -> None:
    """Lines carry their combination (``set``): a rerun skips them all; a new value runs only its own."""
    results = tmp_path / "sweep.jsonl"
    argv = [*TINY, "--planners", "greedy", "--results", str(results)]
    assert main([*argv, "--sweep", "max_steps=30,50"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["combinations"][0]["settings"]["episodes_run"] == 2
    assert main([*argv, "--sweep", "max_steps=30,50,70"]) == 0
    second = json.loads(capsys.readouterr().out)
    assert second["combinations"][0]["settings"]["episodes_resumed"] == 2
    assert second["combinations"][0]["settings"]["episodes_run"] == 1
    for a, b in zip(first["combinations"], second["combinations"][:2], strict=True):
        assert table_bytes(a) == table_bytes(b)
    assert sorted(r["set"]["max_steps"] for r in episode_lines(results)) == [30, 50, 70]
    # other swept keys are other settings: refused
    assert main([*argv, "--sweep", "c=1,2"]) == 2
    assert "sweep_keys" in capsys.readouterr().err


def test_workers_with_a_ray_cluster_is_refused(capsys, monkeypatch) -> None:
    pytest.importorskip("ray", reason="the Ray extra is not installed")
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:1")  # never contacted: the flags are checked first
    assert main([*TINY, "--engine", "ray", "--workers", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("missionlog evaluate: error: --workers: a Ray cluster")


@pytest.mark.parametrize("flags", [["--set", "gap_fill.nope=1"], ["--set", "gap_fill.max_coverage_loss=-1"],
                                   ["--sweep", "tree_queries=10,-5"]])
def test_a_bad_setting_leaves_no_results_file(tmp_path, capsys, flags) -> None:
    """A bad --set or --sweep value exits 2 with one line, before the results file is created."""
    results = tmp_path / "r.jsonl"
    assert main([*TINY, *flags, "--results", str(results)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error:" in err[0]
    assert not results.exists()
