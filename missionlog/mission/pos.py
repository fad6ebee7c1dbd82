"""Each step's search-theory record (``/search/pos``) and the POS-against-time series of a recording.

:class:`PosLog` turns the look of every step (the drone's cell after the move, the observation)
into a :class:`missionlog.log.schemas.SearchPos` message under a fixed kind of prior: ``map`` (the
fused map in force, as probabilities; a new map revision re-bases the POA and the POS on it, the
looks stay), ``truth`` (the scenario's truth model, simulation only), ``uniform`` or ``lpb`` (the
lost-person prior of the IPP fused into revision 0, fixed for the mission).
``missionlog.views.poa.pos_series(recording)`` reads the logged series back (or, for a recording without the topic,
rebuilds it from the looks under the map prior) for ``missionlog info`` and the Rerun export.
"""

from __future__ import annotations

import numpy as np
import pybase64
from pydantic_core import to_json

from missionlog.core.errors import InputError
from missionlog.log import topics
from missionlog.log.schemas import Grid2D, SearchPos
from missionlog.log.writer import FiniteJson
from missionlog.mission.sinks import MessageSink
from planner.config import SearchConfig
from planner.engine import Listener, StepRecord
from planner.errors import PlannerConfigError
from planner.search_theory import POA_PRIORS, SearchTracker, map_poa, poa_prior


class PosLog:
    """Cumulative POD / POA / POS of one mission, one ``SearchPos`` message a step."""

    def __init__(self, config: SearchConfig, prior: str, shape: tuple[int, int], *,
                 truth: np.ndarray | None = None, lpb: np.ndarray | None = None) -> None:
        """``prior``: "map" | "truth" | "uniform" | "lpb" (``truth`` needs the truth model, ``lpb`` the prior)."""
        if prior not in POA_PRIORS:
            raise InputError(f"--poa-prior: unknown prior {prior!r}; use one of {', '.join(POA_PRIORS)}")
        try:
            first = poa_prior(prior, shape, truth=truth, lpb=lpb) if prior != "map" else np.ones(shape)
        except PlannerConfigError as exc:
            raise InputError(f"--poa-prior: {exc}") from None
        self.prior = prior
        self.tracker = SearchTracker(config, first)
        self.revision: int | None = None

    def _advance(self, robot: tuple[int, int], obs: int, revision: int, reward: np.ndarray
                 ) -> tuple[float, float, np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Take the look; (pos, pos_increment, POA, (rows, cols, pods) of the look), as the message gives them."""
        if self.prior == "map" and revision != self.revision:
            self.tracker.rebase(map_poa(reward))
            self.revision = revision
        self.tracker.look((int(robot[0]), int(robot[1])), int(obs))
        pos = float(min(max(self.tracker.pos, 0.0), 1.0))
        increment = float(min(max(self.tracker.last_increment, 0.0), 1.0))
        return pos, increment, self.tracker.poa(), self.tracker.last_look

    def step(self, step: int, robot: tuple[int, int], obs: int, *, revision: int, reward: np.ndarray) -> SearchPos:
        """The message after the look of ``step`` from ``robot`` that saw ``obs`` (map ``revision``)."""
        return self._message(step, *self._advance(robot, obs, revision, reward))

    def _message(self, step: int, pos: float, increment: float, poa: np.ndarray,
                 look: tuple[np.ndarray, np.ndarray, np.ndarray]) -> SearchPos:
        r, c, p = look
        return SearchPos(
            step=step, prior=self.prior, map_revision=self.revision if self.prior == "map" else None,  # type: ignore[arg-type]
            pos=pos, pos_increment=increment, poa=Grid2D.from_numpy(poa, dtype="float64"),
            look_rows=[int(x) for x in r], look_cols=[int(x) for x in c], look_pod=[float(x) for x in p],
        )

    def step_json(self, step: int, robot: tuple[int, int], obs: int, *, revision: int, reward: np.ndarray) -> bytes:
        """:meth:`step`'s message as its JSON bytes, without building the model (the recording's hot path).

        The bytes are the model's (``to_json`` formats every number as pydantic does; tested on
        real missions and random values); a value the model would refuse (a non-finite POA, a
        POS outside [0, 1]) goes through the model, which raises as :meth:`step` does.
        """
        advanced = self._advance(robot, obs, revision, reward)
        pos, increment, poa, (r, c, p) = advanced
        grid = np.ascontiguousarray(poa, dtype="<f8")
        if not (step >= 0 and 0.0 <= pos <= 1.0 and 0.0 <= increment <= 1.0 and grid.ndim == 2
                and np.isfinite(grid).all() and bool(((p >= 0.0) & (p <= 1.0)).all())):
            msg = self._message(step, *advanced)
            return msg.__pydantic_serializer__.to_json(msg)
        revision_json = to_json(int(self.revision)) if self.prior == "map" and self.revision is not None else b"null"
        return FiniteJson(b"".join((  # every float checked finite just above: the writer need not scan
            b'{"schema_version":1,"step":', to_json(int(step)), b',"prior":', to_json(self.prior),
            b',"map_revision":', revision_json, b',"pos":', to_json(pos), b',"pos_increment":', to_json(increment),
            b',"poa":{"shape":', to_json([int(grid.shape[0]), int(grid.shape[1])]),
            b',"dtype":"float64","data_b64":"', pybase64.b64encode(grid), b'"},"look_rows":', to_json(r.tolist()),
            b',"look_cols":', to_json(c.tolist()), b',"look_pod":', to_json(p.tolist()), b"}",
        )))


    def fleet_step(self, step: int, looks: list[tuple[tuple[int, int], int]], *, revision: int,
                   reward: np.ndarray) -> SearchPos:
        """One message for a fleet's step: every aircraft's look in the order of the observations
        (``looks``: (cell, obs) each; none when every aircraft was on the ground or on its way)."""
        if self.prior == "map" and revision != self.revision:
            self.tracker.rebase(map_poa(reward))
            self.revision = revision
        rows: list[int] = []
        cols: list[int] = []
        pods: list[float] = []
        increment = 0.0
        for robot, obs in looks:
            self.tracker.look((int(robot[0]), int(robot[1])), int(obs))
            r, c, p = self.tracker.last_look
            increment += self.tracker.last_increment
            rows += [int(x) for x in r]
            cols += [int(x) for x in c]
            pods += [float(x) for x in p]
        return SearchPos(
            step=step, prior=self.prior, map_revision=self.revision if self.prior == "map" else None,  # type: ignore[arg-type]
            pos=float(min(max(self.tracker.pos, 0.0), 1.0)), pos_increment=float(min(max(increment, 0.0), 1.0)),
            poa=Grid2D.from_numpy(self.tracker.poa(), dtype="float64"), look_rows=rows, look_cols=cols, look_pod=pods)


class PosRecorder(Listener):
    """An engine listener that writes each step's ``/search/pos`` message to the mission's sink.

    List it before the mission's recorder, which ends the step: the message then lands in the
    step's own chunk. ``sink=None`` drops everything (a mission without a recording).
    """

    def __init__(self, sink: MessageSink | None, config: SearchConfig, prior: str, shape: tuple[int, int], *,
                 truth: np.ndarray | None = None, lpb: np.ndarray | None = None) -> None:
        self.sink = sink
        self.log = PosLog(config, prior, shape, truth=truth, lpb=lpb)

    def on_step(self, record: StepRecord) -> None:
        """The look of the step: the cell reached, the observation, under the step's map revision."""
        adv = record.advance
        data = self.log.step_json(record.step, adv.state.robot, adv.obs, revision=record.decision.map_revision,
                                  reward=np.asarray(record.problem.reward_map))
        if self.sink is not None:
            self.sink.write(topics.SEARCH_POS, SearchPos, data, record.step)
