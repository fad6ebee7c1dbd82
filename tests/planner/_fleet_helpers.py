"""Scripted and seeded-random aircraft policies and a step recorder, for the fleet engine's tests."""

from __future__ import annotations

import numpy as np

from planner.fleet.engine import FleetListener, FleetStepRecord
from planner.model import AgentState


class Scripted:
    """Flies ``actions[state.step]`` (its sortie's step), then stays."""

    def __init__(self, actions: list[int]) -> None:
        self.actions = actions

    def plan(self, state: AgentState, belief: object, *, seed: int) -> tuple[int, dict]:
        return (self.actions[state.step] if state.step < len(self.actions) else 4), {}


class RandomMoves:
    """A seeded random move each step (the seed is the step's plan seed)."""

    def plan(self, state: AgentState, belief: object, *, seed: int) -> tuple[int, dict]:
        return int(np.random.default_rng(seed).integers(5)), {}


class Records(FleetListener):
    def __init__(self) -> None:
        self.steps: list[FleetStepRecord] = []

    def on_step(self, record: FleetStepRecord) -> None:
        self.steps.append(record)
