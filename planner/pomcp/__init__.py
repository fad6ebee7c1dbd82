"""POMCP (Silver and Veness 2010) for the target-search POMDP, with compiled simulations."""

from planner.pomcp.solver import POMCPPlanner

__all__ = ["POMCPPlanner"]
