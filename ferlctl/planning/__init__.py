"""The torch trajectory optimiser over any differentiable cost of raw states, start-goal pairs, trajectories."""

from __future__ import annotations

from ferlctl._lazy import lazy

__all__ = [
    "AUTHORS",
    "PLAN",
    "Pairs",
    "PlanResult",
    "Planner",
    "PlanningCost",
    "Problem",
    "Scores",
    "Solver",
    "Trajectories",
    "generate_pairs",
    "pairs_from_arrays",
    "read_pairs",
    "read_trajectories",
    "straight_line",
    "write_pairs",
    "write_trajectories",
]
__getattr__ = lazy(
    __name__,
    {
        "AUTHORS": "problem",
        "PLAN": "problem",
        "Pairs": "pairs",
        "PlanResult": "optimizer",
        "Planner": "optimizer",
        "PlanningCost": "cost",
        "Problem": "problem",
        "Scores": "optimizer",
        "Solver": "problem",
        "Trajectories": "trajectories",
        "generate_pairs": "pairs",
        "pairs_from_arrays": "pairs",
        "read_pairs": "pairs",
        "read_trajectories": "trajectories",
        "straight_line": "problem",
        "write_pairs": "pairs",
        "write_trajectories": "trajectories",
    },
)
