"""Errors raised by the planner library; every one names the offending field."""


class PlannerConfigError(ValueError):
    """A planner configuration or problem is invalid. The message starts with the field name."""
