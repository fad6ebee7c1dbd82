"""Shared helpers of the mission, replay, replan, live and kill/recover tests."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from functools import cache
from pathlib import Path

from missionlog.area.scenario import Scenario, load_scenario
from missionlog.log import MissionWriter, iter_mission
from missionlog.log.envelope import Envelope
from missionlog.log.schemas import MissionStart
from missionlog.mission.run import run_mission
from missionlog.mission.spec import MissionSpec, make_spec

ROOT = Path(__file__).resolve().parents[2]
# A cheap POMCP: few queries, short missions (keeps every test well under a second or two).
CHEAP_POMCP = {"tree_queries": 60, "max_depth": 12}


@cache
def walker() -> Scenario:
    """The embedded Walker Ranch scenario (loaded once)."""
    return load_scenario("walker-ranch")


def spec(planner: str = "pomcp", *, steps: int = 30, seed: int = 0, rescuer: int | None = 1,
         start: str = "north", extra: dict | None = None, **kwargs) -> MissionSpec:
    """A short Walker Ranch mission spec (POMCP made cheap)."""
    overrides: dict = {"max_steps": steps}
    if planner == "pomcp":
        overrides.update(CHEAP_POMCP)
    overrides.update(extra or {})
    return make_spec(walker(), planner=planner, start=start, rescuer=rescuer, seed=seed, overrides=overrides,
                     **kwargs)


@cache
def long_lawnmower_seed() -> int:
    """The first seed whose lawnmower mission from ``south`` (rescuer 1, battery 3000) flies all 1000 steps."""
    for seed in range(20):
        s = spec("lawnmower", steps=1000, seed=seed, start="south", extra={"battery_max": 3000})
        if run_mission(s).steps == 1000:
            return seed
    raise AssertionError("no seed in 0..19 gives a 1000-step mission")


def cli(*args: str, stdin: str | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run ``python -m missionlog ARGS`` in a second process."""
    return subprocess.run([sys.executable, "-m", "missionlog", *args], input=stdin, capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, env=dict(os.environ))


def messages(path: Path, **kwargs) -> list[Envelope]:
    """Every message of a recording."""
    return list(iter_mission(path, **kwargs))


def rewrite(src: Path, dst: Path, transform: Callable[[Envelope], Envelope | None],
            start: Callable[[MissionStart], MissionStart] | None = None) -> Path:
    """Copy a recording message by message (same log times), through ``transform`` (None drops one)
    and ``start`` (the /mission/start written instead of the logged one)."""
    envs = messages(src)
    assert isinstance(envs[0].message, MissionStart)
    with MissionWriter(dst) as w:
        w.start(envs[0].message if start is None else start(envs[0].message))
        for env in envs[1:]:
            new = transform(env)
            if new is not None:
                w.write(new.topic, new.message, log_time_ns=new.log_time_ns)
    return dst


# Two aircraft with short batteries and different launches, speeds and swaps: sorties within 40 steps.
SORTIE_FLEET = [
    {"name": "alpha", "start": "north", "endurance_min": 4, "speed_m_s": 5, "swap_min": 1},
    {"name": "bravo", "start": "west", "endurance_min": 3, "speed_m_s": 4, "swap_min": 0.5},
]


def fleet_recording(folder: Path, *, max_steps: int = 40) -> Path:
    """`simulate` SORTIE_FLEET (fleet_greedy, rescuer 1, seed 4) into ``folder``/f.mcap."""
    import json

    from missionlog.cli import main

    (folder / "fleet.json").write_text(json.dumps(SORTIE_FLEET))
    out = folder / "f.mcap"
    assert main(["simulate", "--rescuer", "1", "--seed", "4", "--fleet", str(folder / "fleet.json"), "--planner",
                 "fleet_greedy", "--set", f"max_steps={max_steps}", "-o", str(out)]) == 0
    return out


def when(cond: Callable[[], bool], action: Callable[[], object], timeout: float = 30.0) -> threading.Thread:
    """Run ``action`` once ``cond()`` holds (polled), in a thread."""
    def run() -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if cond():
                action()
                return
            time.sleep(0.005)
    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def by_topic(path: Path) -> dict[str, list]:
    """A recording's messages by topic, in log order."""
    out: dict[str, list] = {}
    for env in iter_mission(path):
        out.setdefault(env.topic, []).append(env.message)
    return out


def kinematic_at(start: str, *, speed_mps: float, **kw):
    """A kinematic copter on the ground at Walker Ranch launch point ``start`` (its own UDP port on 127.0.0.1)."""
    from missionlog.live.vehicle import Terrain
    from missionlog.live.vehicle.kinematic import KinematicVehicle

    ter = Terrain.of(walker())
    cell = walker().starts[start]
    lat, lon = ter.centre(cell)
    return KinematicVehicle(lat=lat, lon=lon, ground_amsl_m=ter.ground(cell),
                            **{"speed_mps": speed_mps, "climb_mps": 2000.0, "rate_hz": 50.0, **kw})
