"""A recording killed with SIGKILL mid-mission: after ``recover`` it loses at most the step in flight and replays."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from _mission_helpers import ROOT, cli, messages

from missionlog import topics
from missionlog.schemas import PlannerStep

ARGS = ["simulate", "--rescuer", "1", "--start", "south", "--planner", "pomcp", "--seed", "3",
        "--set", "tree_queries=250", "--set", "max_steps=600", "--set", "battery_max=3000"]
STEP_TOPICS = (topics.PLANNER_STEP, topics.UAS_OBSERVATION, topics.PLANNER_BELIEF, topics.UAS_LOCATION,
               topics.PLANNER_BELIEF_GRID)


def _kill_during_recording(out, delay_s: float) -> None:
    """Start the mission, wait until it is writing steps, wait ``delay_s`` more, SIGKILL it."""
    part = out.with_name(out.name + ".part")
    proc = subprocess.Popen([sys.executable, "-m", "missionlog", *ARGS, "-o", str(out)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while (not part.exists() or part.stat().st_size < 60_000) and proc.poll() is None:
            assert time.monotonic() < deadline, "the mission never started writing"
            time.sleep(0.005)
        time.sleep(delay_s)
        assert proc.poll() is None, "the mission finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if proc.stderr is not None:
            proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    assert part.exists() and not out.exists()


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """The same mission run to the end (recordings are deterministic, so it is the reference)."""
    out = tmp_path_factory.mktemp("full") / "full.mcap"
    done = cli(*ARGS, "-o", str(out))
    assert done.returncode == 0, done.stderr
    return [(e.topic, e.log_time_ns, e.sequence, e.message) for e in messages(out)]


@pytest.mark.parametrize("draw", [0, 1])
def test_sigkill_then_recover_loses_at_most_the_step_in_flight(tmp_path, full_run, draw):
    delay = float(np.random.default_rng(20261213 + draw).uniform(0.0, 0.4))
    out = tmp_path / "killed.mcap"
    _kill_during_recording(out, delay)
    rec = tmp_path / "recovered.mcap"
    done = cli("recover", str(out) + ".part", "-o", str(rec))
    assert done.returncode == 0, done.stderr
    got = [(e.topic, e.log_time_ns, e.sequence, e.message) for e in messages(rec)]
    # What was recovered is exactly the beginning of the full mission ...
    assert len(got) > 10
    assert got == full_run[: len(got)]
    # ... made of whole steps: every logged step has all its messages (only the step in flight is lost).
    steps = [m.step for t, _, _, m in got if isinstance(m, PlannerStep)]
    assert steps == list(range(len(steps))) and len(steps) >= 1
    for topic in STEP_TOPICS:
        assert sum(1 for t, *_ in got if t == topic) == len(steps), topic
    # The first message after the recovered ones in the full run belongs to the next step (or its arrivals).
    nxt = full_run[len(got)]
    assert nxt[0] in (topics.PLANNER_STEP, topics.OPERATOR_INPUT, topics.MISSION_OUTCOME)
    # And replay works on the recovered file, in another process.
    run = cli("replay", str(rec), "--json")
    assert run.returncode == 0, run.stdout + run.stderr
    report = json.loads(run.stdout)
    assert report["identical"] and report["truncated"] and report["steps"] == len(steps)
