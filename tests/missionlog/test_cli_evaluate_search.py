"""``missionlog evaluate search``: one small smoke run (JSON keys, PNG) and bad input exits 2."""

from __future__ import annotations

import json

import pytest

from missionlog.cli import main

# one rescuer, one start, two short runs: seconds, not minutes
SMALL = [
    "evaluate", "search", "--rescuers", "2", "--starts", "west", "--runs-per-start", "2",
    "--workers", "1", "--no-progress", "--set", "tree_queries=50", "--max-steps", "120",
]


def test_json_has_the_contract_keys_and_png(tmp_path, capsys) -> None:
    png = tmp_path / "table2.png"
    assert main([*SMALL, "--json", "--png", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    (row,) = out["rescuers"]
    assert row["rescuer"] == 2
    for planner in ("pomcp", "lawnmower", "greedy"):
        m = row[planner]
        assert set(m) >= {"localization_ratio", "reward_per_step", "reward_per_step_sem", "mean_steps_to_find"}
        assert 0.0 <= m["localization_ratio"] <= 1.0
        assert m["n_runs"] == 2
        assert set(out["average"][planner]) >= {"localization_ratio", "reward_per_step", "pos_at_steps"}
        pos = m["pos_at_steps"]
        assert list(pos) == ["100", "250", "500"] and 0.0 <= pos["100"] <= pos["250"] <= pos["500"] <= 1.0
    assert 0.0 <= row["p_localization"] <= 1.0 and 0.0 <= row["p_reward"] <= 1.0
    assert out["settings"]["starts"] == ["west"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_text_table(capsys) -> None:
    assert main([*SMALL, "--planners", "lawnmower,greedy"]) == 0
    text = capsys.readouterr().out
    assert "lawnmower loc" in text and "greedy loc" in text and "average" in text
    assert "pomcp" not in text.split("\n", 1)[1]


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--rescuers", "9"], "--rescuers: unknown rescuer 9"),
        (["--rescuers", "one"], "--rescuers"),
        (["--starts", "summit"], "--starts: unknown start 'summit'"),
        (["--planners", "astar"], "--planners: unknown planner 'astar'"),
        (["--planners", "greedy,greedy"], "--planners"),
        (["--preset", "fastest"], "--preset"),
        (["--workers", "0"], "--workers"),
        (["--set", "c=-1"], "c"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, flags, needle) -> None:
    argv = ["evaluate", "search", "--runs-per-start", "1", "--no-progress", *flags]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and needle in err


def test_runs_per_start_must_be_positive(capsys) -> None:
    assert main(["evaluate", "search", "--runs-per-start", "0"]) == 2
    assert "--runs-per-start" in capsys.readouterr().err
