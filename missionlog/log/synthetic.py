"""Synthetic but realistically shaped mission recordings, for benchmarks, tests and fixtures.

A seeded random walk over a Walker-Ranch-sized grid (44 x 59 cells by default) writes every
message kind the mission loop writes, in the same order: start, truth, operator inputs and a
map revision, then per step the planner step, the observation, the belief (every
``belief_every`` steps), the Foxglove location and belief grid, and timing; a second revision mid-mission; the
outcome. No fusion or planning happens: the numbers are random (the belief is uniform over the cells not
yet visited, as a Bayes filter's is after "none" observations), only the shapes are real.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from missionlog import __version__
from missionlog.log import topics
from missionlog.log.schemas import (
    OBSERVATION_NAMES,
    FleetAircraftStep,
    FleetDecision,
    FleetSortie,
    FleetStep,
    FusionMap,
    Grid2D,
    GridInfo,
    MavlinkFrame,
    MissionOutcome,
    MissionStart,
    OperatorInputMsg,
    PlannerBelief,
    PlannerStep,
    SearchPos,
    SimTruth,
    Timing,
    UasObservation,
    UasState,
)
from missionlog.log.schemas.base import LogModel
from missionlog.log.schemas.foxglove import (
    FoxgloveTime,
    FrameTransform,
    Vector3,
    geojson,
    grid_message,
    location_fix,
    waypoint_feature,
)
from missionlog.log.schemas.planner import entropy_nats
from missionlog.log.writer import MissionWriter
from planner.model import ACTION_DELTAS

FEATURES = ("structures", "roads", "trails", "tree_canopy", "water_bodies", "streams")


def synthetic_start(*, rows: int = 44, cols: int = 59, seed: int = 0, step_seconds: float = 1.0) -> MissionStart:
    """A plausible MissionStart for a synthetic mission."""
    return MissionStart(
        scenario_name="synthetic",
        scenario_hash="0" * 64,
        grid=GridInfo(rows=rows, cols=cols, cell_size_m=100.0, origin_east_m=-11728503.8199,
                      origin_north_m=4859535.223),
        start_name="north",
        start_row=min(7, rows - 1),
        start_col=min(24, cols - 1),
        rescuer=1,
        planner="pomcp",
        preset="default",
        planner_config={"battery_max": 1000, "max_steps": 1000, "discount": 0.95, "tree_queries": 10000},
        seed=seed,
        seeds={"target": seed + 1},
        fusion_features="all",
        software_version=__version__,
        step_seconds=step_seconds,
    )


def one_of_each() -> list[tuple[str, LogModel]]:
    """One small hand-made instance of every message kind, on its standard topic, in log order."""
    g = Grid2D.from_numpy(np.array([[0.25, -1.5, 3.0], [4.0, 5.5, -6.0]]))
    return [
        (topics.MISSION_START, synthetic_start(rows=2, cols=3, seed=3)),
        (topics.SIM_TRUTH, SimTruth(target_row=1, target_col=1, lon_deg=-105.0, lat_deg=39.0, target_seed=9)),
        (topics.OPERATOR_INPUT, OperatorInputMsg(input_index=0, at_step=0, source="live", accepted=True,
                                                 raw_input={"kind": "priority", "name": "streams"})),
        (topics.OPERATOR_GEOJSON, geojson([waypoint_feature(-105.3, 39.9, visit=True)])),
        (topics.FUSION_MAP, FusionMap(revision=1, applies_from_step=1, input_indices=[0], feature_names=["a", "b"],
                                      weights_mean=[0.5, -0.25], weights_cov=[[1.0, 0.1], [0.1, 2.0]],
                                      reward_mean=g, reward_var=g)),
        (topics.FUSION_REWARD_GRID, grid_message(np.ones((2, 3)), log_time_ns=5, cell_size_m=100.0)),
        (topics.PLANNER_STEP, PlannerStep(step=1, map_revision=1, robot_row=1, robot_col=2, battery=990, action=3,
                                          action_visits=[1, 2, 3, 4, 5], action_values=[0.1, 0.2, 0.3, 0.4, 0.5],
                                          queries=15, depth=4, plan_seed=77)),
        (topics.UAS_OBSERVATION, UasObservation.make(step=1, robot_row=1, robot_col=2, lon_deg=-105.3,
                                                     lat_deg=39.9, observation=3)),
        (topics.PLANNER_BELIEF, PlannerBelief(step=1, probabilities=g, entropy_nats=1.25, searched_mass=0.5)),
        (topics.SEARCH_POS, SearchPos(step=1, prior="map", map_revision=1, pos=0.5, pos_increment=0.25,
                                      poa=Grid2D.from_numpy(np.array([[0.0, 0.0, 0.5], [0.0, 0.25, 0.25]]),
                                                            dtype="float64"),
                                      look_rows=[1, 0, 1], look_cols=[2, 2, 1], look_pod=[1.0, 1.0, 1.0])),
        (topics.UAS_LOCATION, location_fix(log_time_ns=1_000_000_001, lat_deg=39.9, lon_deg=-105.3)),
        (topics.UAS_STATE, UasState(step=1, wall_time_ns=1_700_000_000_000_000_000, link="mavlink:udpin:0.0.0.0:14550",
                                    autopilot="ardupilot-copter", lat_deg=39.9, lon_deg=-105.3, alt_amsl_m=2260.5,
                                    relative_alt_m=60.2, ground_m=2200.0, battery_pct=87.0, mode="GUIDED",
                                    armed=True, target_row=1, target_col=2, distance_m=3.5, arrived=True,
                                    timed_out=False, leg_s=4.25, frames_in=120, frames_out=9)),
        (topics.MAVLINK_IN, MavlinkFrame(wall_time_ns=1_700_000_000_000_000_001, step=1, msg_id=0, msg_name="HEARTBEAT",
                                         sysid=1, compid=1, data_b64="/QkAAAABAQAAAAQAAAACA4EEAwNW")),  # a real MAVLink 2 HEARTBEAT
        (topics.UAS_TRANSFORM, FrameTransform(timestamp=FoxgloveTime.from_ns(1_000_000_001),
                                              translation=Vector3(x=150.0, y=50.0, z=60.0))),
        (topics.FLEET_STEP, FleetStep(step=1, decisions=[FleetDecision(
            aircraft="uas1", index=0, map_revision=1, robot_row=1, robot_col=1, battery=12, action=3,
            action_visits=[1, 2, 3, 4, 5], action_values=[0.1, 0.2, 0.3, 0.4, 0.5], queries=15, depth=4,
            plan_seed=78)], order=["uas1"], waiting=["uas2"], reward=1.5)),
        (topics.FLEET_AIRCRAFT, FleetAircraftStep(step=1, aircraft="uas1", index=0, role="search", sortie=1, from_row=1,
                                                  from_col=1, battery_before=12, requested=3, commanded=3, moved=3,
                                                  robot_row=1, robot_col=2, lon_deg=-105.3, lat_deg=39.9, battery=11,
                                                  observation=0, observation_name="none", reward=1.5, found=False)),
        (topics.FLEET_SORTIE, FleetSortie(step=1, aircraft="uas2", kind="ready", sortie=2, battery=12)),
        (topics.TIMING, Timing(step=1, plan_ms=12.5, other_ms={"belief": 0.5})),
        (topics.MISSION_OUTCOME, MissionOutcome(found=True, steps=2, reason="found", discounted_reward=12.5,
                                                undiscounted_reward=20.0, final_row=1, final_col=1, battery=994)),
    ]


def _fusion_map(rng: np.random.Generator, rows: int, cols: int, revision: int, step: int,
                inputs: list[int]) -> FusionMap:
    f = len(FEATURES)
    a = rng.normal(size=(f, f))
    return FusionMap(
        revision=revision,
        applies_from_step=step,
        input_indices=inputs,
        feature_names=list(FEATURES),
        weights_mean=rng.normal(size=f).tolist(),
        weights_cov=((a[:, None, :] * a[None, :, :]).sum(axis=-1) / f + np.eye(f)).tolist(),  # a a^T without BLAS
        reward_mean=Grid2D.from_numpy(rng.normal(size=(rows, cols))),
        reward_var=Grid2D.from_numpy(rng.random((rows, cols))),
    )


def write_synthetic_mission(path: str | Path, *, steps: int = 200, seed: int = 0, rows: int = 44,
                            cols: int = 59, belief_every: int = 1, timing: bool = True) -> Path:
    """Write a synthetic mission of ``steps`` planner steps to ``path``; returns the path."""
    rng = np.random.default_rng(seed)
    start = synthetic_start(rows=rows, cols=cols, seed=seed)
    row, col = start.start_row, start.start_col
    battery = 1000
    # a fixed stand-in for Grid.cell_to_lonlat: 100 m cells near Walker Ranch
    lon0, lat0, dlon, dlat = -105.3594, 39.9575, 0.0011698, -0.000898

    with MissionWriter(path) as log:
        log.start(start)
        tr, tc = int(rng.integers(rows)), int(rng.integers(cols))
        log.write(topics.SIM_TRUTH, SimTruth(target_row=tr, target_col=tc, lon_deg=lon0 + dlon * tc,
                                             lat_deg=lat0 + dlat * tr, target_seed=seed + 1), step=0)
        raw = [{"kind": "priority", "name": "streams"}, {"kind": "waypoint", "row": 12, "col": 30, "visit": True}]
        for i, obj in enumerate(raw):
            log.write(topics.OPERATOR_INPUT, OperatorInputMsg(input_index=i, at_step=0, source="rescuer-file",
                                                              accepted=True, raw_input=obj), step=0)
        log.write(topics.OPERATOR_GEOJSON, geojson([waypoint_feature(lon0 + dlon * 30, lat0 + dlat * 12, visit=True)]),
                  step=0)
        fmap = _fusion_map(rng, rows, cols, 0, 0, [0, 1])
        log.write(topics.FUSION_MAP, fmap, step=0)
        log.write(topics.FUSION_REWARD_GRID, grid_message(fmap.reward_mean.to_numpy(),
                                                          log_time_ns=log.step_time_ns(0), cell_size_m=100.0), step=0)
        log.flush_step()
        revision = 0
        probs = np.full((rows, cols), 1.0 / (rows * cols))
        for step in range(steps):
            if step == steps // 2 and step > 0:
                bad = {"kind": "sketch", "name": "Bridge", "vertices": [{"row": 1, "col": 1}]}
                log.write(topics.OPERATOR_INPUT, OperatorInputMsg(
                    input_index=2, at_step=step, source="inputs-file", accepted=False,
                    rejection_reason="vertices: fewer than 3 distinct points", raw_input=bad), step=step)
                revision += 1
                log.write(topics.FUSION_MAP, _fusion_map(rng, rows, cols, revision, step + 1, [0, 1]), step=step)
            action = int(rng.integers(5))
            visits = rng.multinomial(10000, np.full(5, 0.2)).tolist()
            log.write(topics.PLANNER_STEP, PlannerStep(
                step=step, map_revision=revision, robot_row=row, robot_col=col, battery=battery, action=action,
                action_visits=visits, action_values=rng.normal(size=5).tolist(), queries=10000, depth=20,
                plan_seed=int(rng.integers(2**31))), step=step)
            dr, dc = (int(d) for d in ACTION_DELTAS[action])
            row, col = min(max(row + dr, 0), rows - 1), min(max(col + dc, 0), cols - 1)
            battery -= 1
            obs = int(rng.choice(6, p=[0.9, 0.0, 0.025, 0.025, 0.025, 0.025]))
            lon, lat = lon0 + dlon * col, lat0 + dlat * row
            log.write(topics.UAS_OBSERVATION, UasObservation(
                step=step, robot_row=row, robot_col=col, lon_deg=lon, lat_deg=lat, observation=obs,
                observation_name=OBSERVATION_NAMES[obs], battery=battery), step=step)
            if belief_every and step % belief_every == 0:
                # like a Bayes filter after "none" observations: visited cells drop to zero
                probs[row, col] = 0.0
                probs /= probs.sum()
                ent = entropy_nats(probs)
                belief = PlannerBelief(step=step, probabilities=Grid2D.from_numpy(probs), entropy_nats=ent)
                log.write(topics.PLANNER_BELIEF, belief, step=step)
            log.write(topics.UAS_LOCATION, location_fix(log_time_ns=log.step_time_ns(step), lat_deg=lat, lon_deg=lon),
                      step=step)
            if belief_every and step % belief_every == 0:
                log.write(topics.PLANNER_BELIEF_GRID, grid_message(belief.probabilities.to_numpy(),
                                                                   log_time_ns=log.step_time_ns(step),
                                                                   cell_size_m=100.0), step=step)
            if timing:
                log.write(topics.TIMING, Timing(step=step, plan_ms=float(rng.uniform(50, 200)),
                                                update_ms=float(rng.uniform(1, 5))), step=step)
            log.flush_step()
        log.write(topics.MISSION_OUTCOME, MissionOutcome(
            found=False, steps=steps, reason="max_steps", discounted_reward=float(rng.normal()),
            undiscounted_reward=float(rng.normal()), final_row=row, final_col=col, battery=battery))
    return Path(path)
