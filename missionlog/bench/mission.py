"""Bench suite ``mission``: what recording costs a mission, and how fast missions and replays run.

The mission is a realistic one: Walker Ranch, rescuer 1, launch point ``north``, POMCP with the
``default`` preset, seed 0, at most 300 steps (40 with ``quick``); it finds its target after
105 steps.
It runs in back-to-back pairs with and without recording (the same mission, so the same
decisions); ``recording_overhead_ratio`` is the median of the pairs' ratios (the recording budget: must be
< 1.10), ``recording_overhead_ratio_of_medians`` the ratio of the two medians (more exposed to
load from other processes on the machine), ``recording_overhead_cpu_ratio`` the same pairs in
CPU time of this process (least exposed to that load; blind to I/O waits such as the final fsync);
``recording_ms_per_step`` what recording adds to a step in place (median over the pairs).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from missionlog.area.scenario import load_scenario
from missionlog.mission.run import record_mission, run_mission
from missionlog.mission.spec import MissionSpec, make_spec
from missionlog.readback.replay import replay


def _spec(planner: str, steps: int) -> MissionSpec:
    sc = load_scenario("walker-ranch")
    return make_spec(sc, planner=planner, start="north", rescuer=1, seed=0,
                     overrides={"max_steps": steps, "battery_max": 3000})


def _timed(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _timed_both(fn: Callable[[], object]) -> tuple[float, float]:
    """(wall seconds, CPU seconds of this process) of one call."""
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def run(quick: bool) -> dict[str, float]:
    """``recording_overhead_ratio`` (< 1.10), ``mission_steps_per_s`` (POMCP default), lawnmower and replay rates."""
    steps = 40 if quick else 300
    pairs = 3 if quick else 9
    spec = _spec("pomcp", steps)
    lawn = _spec("lawnmower", 1000)
    with tempfile.TemporaryDirectory(prefix="missionlog-bench-") as tmp:
        out = Path(tmp) / "bench.mcap"
        run_mission(spec)  # warm-up: numba compilation, caches
        record_mission(spec, out)
        bare, recorded, ratios, cpu_ratios = [], [], [], []
        for i in range(pairs):
            # Pairs run back to back, in alternating order, so that the machine's load (2 shared
            # cores) hits both runs of a pair alike; the figure is the median of the pair ratios.
            # Each recorded run writes a new file, as `simulate -o` does (it refuses to overwrite);
            # the previous one is deleted outside the timed region (until 0.4 every run replaced
            # the last one's file, and the kernel's unlink of it, 2-8 ms, was timed as recording).
            out.unlink(missing_ok=True)
            if i % 2 == 0:
                b, bc = _timed_both(lambda: run_mission(spec))
                r, rc = _timed_both(lambda: record_mission(spec, out))
            else:
                r, rc = _timed_both(lambda: record_mission(spec, out))
                b, bc = _timed_both(lambda: run_mission(spec))
            bare.append(b)
            recorded.append(r)
            ratios.append(r / b)
            cpu_ratios.append(rc / bc)
        n = run_mission(spec).steps
        few = max(1, pairs // 2)
        replay_s = statistics.median(_timed(lambda: replay(out)) for _ in range(few))
        lawn_out = Path(tmp) / "lawn.mcap"
        lawn_steps = record_mission(lawn, lawn_out).steps
        lawn_bare = statistics.median(_timed(lambda: run_mission(lawn)) for _ in range(few))
        lawn_rec = statistics.median(_timed(lambda: record_mission(lawn, lawn_out)) for _ in range(few))
        lawn_replay = statistics.median(_timed(lambda: replay(lawn_out)) for _ in range(few))
    b, r = statistics.median(bare), statistics.median(recorded)
    per_step_ms = statistics.median((rr - bb) / n * 1e3 for rr, bb in zip(recorded, bare, strict=True))
    return {
        "recording_overhead_ratio": statistics.median(ratios),
        "recording_ms_per_step": per_step_ms,
        "recording_overhead_ratio_of_medians": r / b,
        "recording_overhead_cpu_ratio": statistics.median(cpu_ratios),
        "mission_steps_per_s": n / b,
        "mission_recorded_steps_per_s": n / r,
        "replay_steps_per_s": n / replay_s,
        "lawnmower_mission_steps_per_s": lawn_steps / lawn_bare,
        "lawnmower_recording_ms_per_step": (lawn_rec - lawn_bare) / lawn_steps * 1e3,
        "lawnmower_replay_steps_per_s": lawn_steps / lawn_replay,
    }
