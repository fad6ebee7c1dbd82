"""PosLog.step_json: the bytes of the SearchPos model PosLog.step builds, for real missions and random looks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _mission_helpers import spec, walker
from hypothesis import given, settings
from hypothesis import strategies as st

from missionlog.log.schemas import SearchPos
from missionlog.mission.pos import PosLog
from missionlog.mission.run import record_mission
from planner.config import SearchConfig


def _model_bytes(msg: SearchPos) -> bytes:
    return msg.model_dump_json().encode()


@pytest.mark.parametrize(("planner", "prior"), [("greedy", "map"), ("pomcp", "uniform"), ("lawnmower", "truth")])
def test_every_look_of_a_real_mission_gives_the_models_bytes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                              planner: str, prior: str) -> None:
    """The looks a recorded mission made, fed to two fresh logs: step_json's bytes == step's model, each step."""
    looks = []
    original = PosLog.step_json

    def grab(self, step, robot, obs, *, revision, reward):  # noqa: ANN001, ANN202
        looks.append((step, robot, obs, revision, np.array(reward)))
        return original(self, step, robot, obs, revision=revision, reward=reward)

    monkeypatch.setattr(PosLog, "step_json", grab)
    s = spec(planner, steps=50, seed=4, poa_prior=prior)
    record_mission(s, tmp_path / "m.mcap")
    assert len(looks) >= 30
    truth = walker().truth if prior == "truth" else None
    fast = PosLog(s.settings.search, prior, walker().grid.shape, truth=truth)
    slow = PosLog(s.settings.search, prior, walker().grid.shape, truth=truth)
    for step, robot, obs, revision, reward in looks:
        data = original(fast, step, robot, obs, revision=revision, reward=reward)
        assert data == _model_bytes(slow.step(step, robot, obs, revision=revision, reward=reward))
        assert SearchPos.model_validate_json(data).step == step


_look = st.tuples(st.integers(0, 7), st.integers(0, 7), st.integers(0, 5), st.booleans())


@settings(max_examples=120, deadline=None)
@given(rows=st.integers(1, 8), cols=st.integers(1, 8), prior=st.sampled_from(["map", "uniform", "truth"]),
       d_obs=st.integers(1, 3), z_neg=st.sampled_from([0.0, 0.1, 0.3]), seed=st.integers(0, 2**32 - 1),
       looks=st.lists(_look, min_size=1, max_size=25), first_step=st.integers(0, 10**6))
def test_random_looks_give_the_models_bytes(rows: int, cols: int, prior: str, d_obs: int, z_neg: float, seed: int,
                                            looks: list[tuple[int, int, int, bool]], first_step: int) -> None:
    """Any grid, sensor and prior; detections, new map revisions (re-based POS): the same bytes every look."""
    rng = np.random.default_rng(seed)
    config = SearchConfig(d_obs=d_obs, z_neg=z_neg, z_true=0.8 * (1 - z_neg), z_prox=0.1 * (1 - z_neg))
    truth = rng.random((rows, cols)) ** rng.choice([1, 4, 60]) if prior == "truth" else None
    fast = PosLog(config, prior, (rows, cols), truth=truth)
    slow = PosLog(config, prior, (rows, cols), truth=truth)
    revision, reward = 0, rng.random((rows, cols)) * 10 ** rng.uniform(-8, 3)
    for k, (r, c, obs, new_map) in enumerate(looks):
        if new_map:
            revision, reward = revision + 1, rng.random((rows, cols)) ** 3
        robot = (r % rows, c % cols)
        step = first_step + k
        data = fast.step_json(step, robot, obs, revision=revision, reward=reward)
        assert data == _model_bytes(slow.step(step, robot, obs, revision=revision, reward=reward))


def test_a_poa_the_model_refuses_raises_as_the_model_does(monkeypatch: pytest.MonkeyPatch) -> None:
    """A non-finite POA goes through the model: the same error as step(), never bytes with NaN in them."""
    log = PosLog(SearchConfig(), "uniform", (2, 3))
    monkeypatch.setattr(log.tracker, "poa", lambda: np.array([[0.5, np.nan, 0.5], [0.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match=r"data: non-finite value at cell \(0, 1\)") as fast:
        log.step_json(0, (0, 0), 0, revision=0, reward=np.ones((2, 3)))
    with pytest.raises(ValueError, match=r"data: non-finite value at cell \(0, 1\)") as slow:
        log.step(1, (0, 1), 0, revision=0, reward=np.ones((2, 3)))
    assert str(fast.value) == str(slow.value)


def test_number_formats_are_pydantics() -> None:
    """A POS of 2e-06 is written 2e-6 (pydantic's float format, not repr's 2e-06), big steps as plain ints."""
    truth = np.array([[1e-6, 1e-6, 1.0 - 2e-6]])
    log = PosLog(SearchConfig(), "truth", (1, 3), truth=truth)
    data = log.step_json(10**12, (0, 0), 0, revision=0, reward=np.ones((1, 3)))
    assert b'"step":1000000000000,' in data and b'"pos":2e-6,' in data
    again = PosLog(SearchConfig(), "truth", (1, 3), truth=truth)
    assert data == _model_bytes(again.step(10**12, (0, 0), 0, revision=0, reward=np.ones((1, 3))))
