"""The lawnmower baseline: hand-worked orders on small grids, coverage properties, validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

from planner.baselines.lawnmower import (
    LawnmowerPolicy,
    boustrophedon,
    plan_lawnmower,
    polygon_mask,
    polygon_ring_cells,
)
from planner.belief import BayesUpdater
from planner.config import SearchConfig
from planner.errors import PlannerConfigError
from planner.model import SearchProblem
from planner.simulate import run_episode

NO_CELLS = np.zeros((0, 2), dtype=np.int64)


def _cells(a: np.ndarray) -> list[tuple[int, int]]:
    return [(int(r), int(c)) for r, c in a]


def test_whole_grid_sweep_order_by_hand() -> None:
    # 3 x 4 from the north-west corner: column 0 south, column 1 north, 2 south, 3 north.
    plan = plan_lawnmower((3, 4), (0, 0), NO_CELLS, [])
    expected = [(0, 0), (1, 0), (2, 0), (2, 1), (1, 1), (0, 1), (0, 2), (1, 2), (2, 2), (2, 3), (1, 3), (0, 3)]
    assert _cells(plan.path) == expected
    assert set(plan.goal_stage.tolist()) == {2}


def test_sweep_starts_at_nearest_corner() -> None:
    # from the south-east corner the sweep runs east to west, first column northward
    plan = plan_lawnmower((2, 3), (1, 2), NO_CELLS, [])
    assert _cells(plan.path) == [(1, 2), (0, 2), (0, 1), (1, 1), (1, 0), (0, 0)]


def test_battery_free_episode_covers_every_cell_exactly_once() -> None:
    # no target can stop it early when the target sits on the last cell of the sweep
    cfg = SearchConfig(battery_max=10_000, max_steps=10_000)
    problem = SearchProblem(np.zeros((4, 5)), (0, 0), cfg)
    policy = LawnmowerPolicy(problem, visit_cells=NO_CELLS, sketch_polygons=[])
    last = tuple(int(x) for x in policy.route.path[-1])
    res = run_episode(problem, policy, BayesUpdater(), last, seed=3)
    assert res.found and res.steps == 4 * 5 - 1
    assert _cells(res.path) == _cells(policy.route.path)
    assert len(set(_cells(res.path))) == 20


def test_waypoints_nearest_first_x_then_y_by_hand() -> None:
    # from (1, 1): (2, 0) is 2 away, (0, 3) 3 away -> (2, 0) first, moving west then south;
    # then (0, 3): east along row 2, north along col 3; then the sweep of what is left,
    # from the corner nearest (0, 3): column 2 southward ((0,2), (1,2)), column 1 ((0,1)), column 0.
    plan = plan_lawnmower((3, 4), (1, 1), np.array([[0, 3], [2, 0]]), [])
    assert _cells(plan.path) == [
        (1, 1), (1, 0), (2, 0),
        (2, 1), (2, 2), (2, 3), (1, 3), (0, 3),
        (0, 2), (1, 2), (1, 1), (0, 1), (0, 0),
    ]
    assert _cells(plan.goals[:2]) == [(2, 0), (0, 3)]
    assert plan.goal_stage.tolist()[:2] == [0, 0]


def test_visited_goals_are_skipped() -> None:
    # the waypoint on the start cell is already visited; the sweep only flies what is left
    plan = plan_lawnmower((1, 5), (0, 0), np.array([[0, 0], [0, 3]]), [])
    assert _cells(plan.goals) == [(0, 3), (0, 4)]
    assert plan.goal_stage.tolist() == [0, 2]
    assert _cells(plan.path) == [(0, 0), (0, 1), (0, 2), (0, 3), (0, 4)]


SQUARE = np.array([[0.0, 0.0], [0.0, 2.0], [2.0, 2.0], [2.0, 0.0]])


def test_ring_cells_of_a_square_by_hand() -> None:
    assert _cells(polygon_ring_cells(SQUARE, (4, 4))) == [
        (0, 0), (0, 1), (0, 2), (1, 2), (2, 2), (2, 1), (2, 0), (1, 0)
    ]


def test_polygon_mask_triangle_by_hand() -> None:
    mask = polygon_mask(np.array([[0.0, 0.0], [0.0, 3.0], [3.0, 0.0]]), (4, 4))
    assert mask.astype(int).tolist() == [[1, 1, 1, 1], [1, 1, 1, 0], [1, 1, 0, 0], [1, 0, 0, 0]]


def test_sketch_sweep_by_hand() -> None:
    # from (4, 4) the 3 x 3 square is mown from its corner (2, 2): column 2 north, 1 south, 0 north
    plan = plan_lawnmower((5, 5), (4, 4), NO_CELLS, [SQUARE])
    sketch = _cells(plan.goals[plan.goal_stage == 1])
    assert sketch == [(2, 2), (1, 2), (0, 2), (0, 1), (1, 1), (2, 1), (2, 0), (1, 0), (0, 0)]
    assert _cells(plan.path[:5]) == [(4, 4), (4, 3), (4, 2), (3, 2), (2, 2)]


def test_sketch_boundary_by_hand() -> None:
    # the ring starts at its cell nearest (4, 4), i.e. (2, 2), and follows the vertex order
    plan = plan_lawnmower((5, 5), (4, 4), NO_CELLS, [SQUARE], sketch_mode="boundary")
    ring = _cells(plan.goals[plan.goal_stage == 1])
    assert ring == [(2, 2), (2, 1), (2, 0), (1, 0), (0, 0), (0, 1), (0, 2), (1, 2)]
    # the interior cell is left for the final sweep
    assert (1, 1) in _cells(plan.goals[plan.goal_stage == 2])


def test_nearest_sketch_first() -> None:
    far = SQUARE + 6.0
    near = SQUARE + np.array([6.0, 0.0])
    plan = plan_lawnmower((9, 9), (8, 0), NO_CELLS, [far, near])
    first = plan.goals[plan.goal_stage == 1][0]
    assert near.min() <= first[0] <= near[:, 0].max() and first[1] <= 2


def test_boustrophedon_empty() -> None:
    assert boustrophedon(np.zeros((2, 2), dtype=bool), (0, 0)).shape == (0, 2)


@st.composite
def _cases(draw):
    rows = draw(st.integers(1, 6))
    cols = draw(st.integers(1, 6))
    start = (draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1)))
    n_wp = draw(st.integers(0, 5))
    wps = np.array(
        [[draw(st.integers(0, rows - 1)), draw(st.integers(0, cols - 1))] for _ in range(n_wp)],
        dtype=np.int64,
    ).reshape(-1, 2)
    polys = []
    for _ in range(draw(st.integers(0, 2))):
        n = draw(st.integers(3, 6))
        polys.append(
            np.array(
                [[draw(st.floats(-1, rows)), draw(st.floats(-1, cols))] for _ in range(n)], dtype=float
            )
        )
    mode = draw(st.sampled_from(["sweep", "boundary"]))
    return rows, cols, start, wps, polys, mode


@settings(max_examples=60, deadline=None)
@given(_cases())
def test_plan_properties(case) -> None:
    rows, cols, start, wps, polys, mode = case
    plan = plan_lawnmower((rows, cols), start, wps, polys, sketch_mode=mode)
    path = plan.path
    assert tuple(path[0]) == start
    # consecutive cells are grid neighbours, every cell of the grid is covered
    assert np.all(np.abs(np.diff(path, axis=0)).sum(axis=1) == 1)
    assert len({(int(r), int(c)) for r, c in path}) == rows * cols
    # every goal is flown to while still unvisited, so goals are distinct
    assert len({(int(r), int(c)) for r, c in plan.goals}) == len(plan.goals)
    # the stages come in order, and every waypoint is seen before any sketch/sweep goal is flown to
    assert np.all(np.diff(plan.goal_stage.astype(int)) >= 0)
    n_stage0 = int(np.sum(plan.goal_stage == 0))
    if n_stage0 < len(plan.goals):
        idx = {(int(r), int(c)): i for i, (r, c) in reversed(list(enumerate(path)))}
        end0 = idx[tuple(int(x) for x in plan.goals[n_stage0 - 1])] if n_stage0 else 0
        for r, c in wps:
            assert idx[(int(r), int(c))] <= end0


@settings(max_examples=25, deadline=None)
@given(_cases())
def test_policy_flies_the_plan(case) -> None:
    rows, cols, start, wps, polys, mode = case
    cfg = SearchConfig(battery_max=10_000, max_steps=10_000)
    problem = SearchProblem(np.zeros((rows, cols)), start, cfg)
    policy = LawnmowerPolicy(problem, visit_cells=wps, sketch_polygons=polys, sketch_mode=mode)
    state = problem.initial_state()
    path = [state.robot]
    for _ in range(len(policy.route.path) + 2):
        action, info = policy.plan(state, None, seed=0)
        if info["stage"] == "done":
            assert action == 4
            break
        state = problem.transition(state, action)
        path.append(state.robot)
    assert path == _cells(policy.route.path)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 9), st.floats(0, 9)), min_size=3, max_size=7))
def test_polygon_mask_agrees_with_shapely(points) -> None:
    # independent check: a valid convex hull; cells strictly inside are in the mask, and every
    # mask cell is inside/on the polygon or on its rasterised ring
    hull = Polygon(points).convex_hull
    if not isinstance(hull, Polygon) or hull.area < 1e-6:
        return
    verts = np.array(hull.exterior.coords[:-1])  # (x, y) == (row, col) here
    mask = polygon_mask(verts, (10, 10))
    ring = set(_cells(polygon_ring_cells(verts, (10, 10))))
    shrunk = hull.buffer(-1e-6)
    for r in range(10):
        for c in range(10):
            p = Point(r, c)
            if shrunk.contains(p):
                assert mask[r, c]
            if mask[r, c] and (r, c) not in ring:
                assert hull.buffer(1e-9).contains(p)


def test_bad_inputs_name_the_field() -> None:
    problem = SearchProblem(np.zeros((3, 3)), (0, 0))
    with pytest.raises(PlannerConfigError, match=r"^visit_cells\[1\]"):
        LawnmowerPolicy(problem, visit_cells=np.array([[0, 0], [3, 0]]), sketch_polygons=[])
    with pytest.raises(PlannerConfigError, match=r"^visit_cells"):
        LawnmowerPolicy(problem, visit_cells=np.array([0.5, 1.0]), sketch_polygons=[])
    with pytest.raises(PlannerConfigError, match=r"^sketch_polygons\[0\]"):
        LawnmowerPolicy(problem, visit_cells=NO_CELLS, sketch_polygons=[np.array([[np.nan, 0.0]])])
    with pytest.raises(PlannerConfigError, match=r"^sketch_mode"):
        LawnmowerPolicy(problem, visit_cells=NO_CELLS, sketch_polygons=[], sketch_mode="spiral")  # type: ignore[arg-type]
