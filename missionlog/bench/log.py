"""Bench suite ``log``: typed read, write and recover speed of a realistic mission recording.

The recording is :func:`missionlog.log.synthetic.write_synthetic_mission` (every message kind,
a belief grid every step, one chunk per step), 1000 steps (200 with ``quick``).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from missionlog.bench import median_time_s
from missionlog.log import iter_mission
from missionlog.log.recover import recover
from missionlog.log.synthetic import write_synthetic_mission


def run(quick: bool) -> dict[str, float]:
    """``mcap_read_msgs_per_s`` (must be >= 100,000), plus write and recover rates."""
    steps = 200 if quick else 1000
    repeats = 3 if quick else 7
    with tempfile.TemporaryDirectory(prefix="missionlog-bench-") as tmp:
        path = Path(tmp) / "bench.mcap"
        write_synthetic_mission(path, steps=steps, seed=0)
        n = sum(1 for _ in iter_mission(path))

        def read() -> None:
            for _ in iter_mission(path):
                pass

        def read_steps() -> None:
            for _ in iter_mission(path, topics=["/planner/step", "/uas/observation"]):
                pass

        def write() -> None:
            write_synthetic_mission(Path(tmp) / "w.mcap", steps=steps, seed=0)

        def rec() -> None:
            recover(path, Path(tmp) / "r.mcap")

        read_s = median_time_s(read, repeats=repeats)
        small = sum(1 for _ in iter_mission(path, topics=["/planner/step", "/uas/observation"]))
        steps_s = median_time_s(read_steps, repeats=repeats)
        write_s = median_time_s(write, repeats=max(1, repeats // 2))
        rec_s = median_time_s(rec, repeats=max(1, repeats // 2))
    return {
        "mcap_read_msgs_per_s": n / read_s,
        "mcap_read_step_msgs_per_s": small / steps_s,
        "mcap_write_msgs_per_s": n / write_s,
        "mcap_recover_msgs_per_s": n / rec_s,
    }
