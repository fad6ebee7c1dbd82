"""The base of every settings section of :class:`planner.config.PlannerSettings`: frozen, no unknown keys.

Its own module (importing no planner module) so that the heuristics (planner.pomcp.heuristics)
and wrappers (planner.wrappers) can define their sections without importing planner.config,
which reads them.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class SettingsSection(BaseModel):
    """A frozen settings section: unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True)
