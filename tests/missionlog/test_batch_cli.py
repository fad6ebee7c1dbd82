"""``missionlog batch replay|replan``: many recordings, one line each, a bad one reported, the rest go on."""

from __future__ import annotations

import json

import pytest

from missionlog.cli import main


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """Two short greedy recordings and one file that is not a recording."""
    d = tmp_path_factory.mktemp("recs")
    for seed in (0, 1):
        assert main(["simulate", "--rescuer", "1", "--start", "north", "--planner", "greedy", "--seed", str(seed),
                     "--set", "max_steps=30", "-o", str(d / f"r{seed}.mcap")]) == 0
    (d / "broken.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\0" * 40)
    return d


def test_batch_replay_one_line_per_recording(recordings, capsys) -> None:
    capsys.readouterr()
    assert main(["batch", "replay", str(recordings), "--workers", "1"]) == 1
    captured = capsys.readouterr()
    lines = captured.out.strip().splitlines()
    assert len(lines) == 4
    assert lines[0].startswith(f"{recordings / 'broken.mcap'}: error: ")
    assert lines[1] == f"{recordings / 'r0.mcap'}: identical (30 steps, 1 map revisions)"
    assert lines[2].startswith(f"{recordings / 'r1.mcap'}: identical (")
    assert lines[3].startswith("3 recordings: 2 identical, 0 diverge, 1 failed (local, 1 workers)")
    assert "recordings/s" in captured.err  # the progress bar


def test_batch_replan_writes_every_good_recording(recordings, tmp_path, capsys) -> None:
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["batch", "replan", str(recordings / "r*.mcap"), "--planner", "lawnmower", "-o", str(out),
                 "--workers", "2", "--no-progress", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert [r["recording"] for r in res["results"]] == [str(recordings / "r0.mcap"), str(recordings / "r1.mcap")]
    assert all(r["passed"] for r in res["results"]) and res["summary"]["passed"] == 2
    for r in res["results"]:
        assert r["report"]["replanned_mission"]["planner"] == "lawnmower"
    # the outputs are real recordings: they replay identically
    assert main(["batch", "replay", str(out), "--workers", "1", "--no-progress"]) == 0
    capsys.readouterr()
    # outputs are never overwritten: a second run refuses before doing anything
    assert main(["batch", "replan", str(recordings / "r*.mcap"), "--planner", "greedy", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "-o:" in err and "exists" in err


@pytest.mark.parametrize(("spec", "needle"), [("nothing-here/*.mcap", "no .mcap recording"),
                                              ("no-such-dir", "neither a folder")])
def test_no_recordings_exit_2(tmp_path, capsys, spec, needle) -> None:
    assert main(["batch", "replay", str(tmp_path / spec)]) == 2
    assert needle in capsys.readouterr().err
