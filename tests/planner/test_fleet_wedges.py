"""``fleet_wedges``: K arcs of equal belief mass around the launch point, one an aircraft."""

from __future__ import annotations

import math

import numpy as np
from _fleet_helpers import Scripted
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from planner.belief import DiscreteBelief, uniform_belief
from planner.config import SearchConfig
from planner.fleet import identical_fleet
from planner.fleet.episode import fleet_problems
from planner.fleet.planners import SequentialFleet
from planner.fleet.wedges import WedgeFleet, arc_means, assign_arcs, bearings, wedge_labels


def test_bearings_are_clockwise_from_north() -> None:
    th = bearings((5, 5), (2.0, 2.0))
    assert th[0, 2] == 0.0  # north
    assert math.isclose(th[2, 4], math.pi / 2)  # east
    assert math.isclose(th[4, 2], math.pi)  # south
    assert math.isclose(th[2, 0], 3 * math.pi / 2)  # west


@settings(max_examples=150, deadline=None)
@given(arrays(np.float64, (7, 9), elements=st.floats(0.0, 1.0)), st.integers(1, 5),
       st.tuples(st.integers(0, 6), st.integers(0, 8)))
def test_arcs_hold_equal_mass_and_are_contiguous_in_bearing(mass: np.ndarray, k: int, centre: tuple[int, int]) -> None:
    """Each arc's mass is total / k within one cell's mass; arcs follow each other clockwise."""
    theta = bearings(mass.shape, (float(centre[0]), float(centre[1])))
    labels = wedge_labels(mass, theta, k)
    assert labels.min() >= 0 and labels.max() <= k - 1
    total = mass.sum()
    if total == 0.0:
        return
    biggest = mass.max()
    for j in range(k):
        assert abs(mass[labels == j].sum() - total / k) <= biggest + 1e-9
    # clockwise around the centre (ties on one ray by flat index) the arcs are k runs at most
    keep = mass.ravel() > 0
    th = theta.ravel()[keep]
    lab = labels.ravel()[keep]
    order = np.lexsort((np.flatnonzero(keep), th))
    seq = lab[order]
    assert int(np.count_nonzero(seq != np.roll(seq, 1))) <= k


def test_two_lumps_east_and_west_go_to_two_arcs() -> None:
    mass = np.zeros((5, 11))
    mass[2, 0:3] = 1.0  # west of the centre
    mass[2, 8:11] = 1.0  # east
    theta = bearings(mass.shape, (2.0, 5.0))
    labels = wedge_labels(mass, theta, 2)
    assert len({int(labels[2, c]) for c in range(0, 3)}) == 1
    assert len({int(labels[2, c]) for c in range(8, 11)}) == 1
    assert labels[2, 0] != labels[2, 10]
    means = arc_means(mass, theta, labels, 2)
    east, west = int(labels[2, 10]), int(labels[2, 0])
    assert math.isclose(means[east], math.pi / 2) and math.isclose(means[west], 3 * math.pi / 2)


def test_assignment_keeps_each_aircraft_on_its_side() -> None:
    # arcs with means east (pi/2) and west (3 pi/2); aircraft 0 is west, aircraft 1 east
    assert assign_arcs([3 * math.pi / 2, math.pi / 2], [math.pi / 2, 3 * math.pi / 2]) == (1, 0)
    assert assign_arcs([math.pi / 2, 3 * math.pi / 2], [math.pi / 2, 3 * math.pi / 2]) == (0, 1)
    # on the pad (None) costs nothing: the first permutation; an arc's angle wraps at north
    assert assign_arcs([None, None], [1.0, 2.0]) == (0, 1)
    assert assign_arcs([0.1, None], [math.pi, 2 * math.pi - 0.1]) == (1, 0)


class Spy:
    def __init__(self, action: int) -> None:
        self.action = action
        self.asked: list[tuple[np.ndarray, np.ndarray]] = []

    def plan(self, state, belief, *, seed: int) -> tuple[int, dict]:
        self.asked.append((state.visited.copy(), np.array(belief.probabilities())))
        return self.action, {}


def _wedges(k: int, shape=(5, 11), launch=(2, 5), outside=0.1) -> tuple[WedgeFleet, list, list]:
    cfg = SearchConfig(battery_max=30, d_obs=1)
    probs = fleet_problems(np.zeros(shape), identical_fleet(k, launch, 30), cfg)
    spies = [Spy(3), Spy(2)][:k]
    seq = SequentialFleet(spies, probs, 1, [Scripted([4])] * k)
    return WedgeFleet(seq, outside), probs, spies


def test_each_aircraft_plans_on_its_own_arc() -> None:
    """The belief outside an aircraft's arc is scaled by ``outside`` and those cells count as visited;
    the second aircraft also sees the first one's commitment."""
    fleet, probs, spies = _wedges(2)
    w = np.zeros((5, 11))
    w[2, 0:3] = 1.0
    w[2, 8:11] = 1.0
    b = DiscreteBelief.from_weights(w)
    states = [probs[0].transition(probs[0].initial_state(), 3), probs[1].transition(probs[1].initial_state(), 2)]
    states = [probs[0].transition(states[0], 3), probs[1].transition(states[1], 2)]  # (2, 7) east, (2, 3) west
    fleet.plan_fleet(states, b, seeds=[1, 2])
    vis0, b0 = spies[0].asked[0]
    vis1, b1 = spies[1].asked[0]
    east, west = w.copy(), w.copy()
    east[:, :5] *= 0.1
    west[:, 6:] *= 0.1
    assert np.allclose(b0.reshape(5, 11), east / east.sum(), atol=1e-15)
    assert vis0[2, 0] and not vis0[2, 10]  # the west is not aircraft 0's to reward
    cell = (2, 8)  # aircraft 0's committed next cell (it flies east)
    cond = west * probs[1].observation_likelihood(cell, 0)
    assert np.allclose(b1.reshape(5, 11), cond / cond.sum(), atol=1e-15)
    assert vis1[2, 10] and vis1[cell] and not vis1[2, 0]


def test_one_asking_aircraft_plans_on_the_whole_belief() -> None:
    fleet, probs, spies = _wedges(2)
    b = uniform_belief(probs[0])
    fleet.plan_fleet([probs[0].initial_state(), None], b, seeds=[1, 2])
    vis, got = spies[0].asked[0]
    assert np.array_equal(got, b.probabilities()) and vis.sum() == 1  # only the launch cell
