"""The paper's reward comparison metrics (Sec. 4, H4/H5): reward accuracy and behaviour accuracy.

Reward accuracy: learned and ground-truth per-state cost on a test set, each min-max normalised over the
test set, then the MSE between them (the authors' ``delta`` per state; path terms such as efficiency are
not state functions and are left out).

Behaviour accuracy: plan pairs under a learned reward and under the ground truth, and cost every plan with
what the ground-truth planner minimises (its objective: 0.22 joint-velocity efficiency + ground-truth
features along the path, plus the table penalty). The table feature (EE height) can be negative, so the
authors' ratio of rewards to the ground truth's is not meaningful; we report the regret relative to the
straight line, (C(plan) - C(gt plan)) / (C(straight line) - C(gt plan)): 0 is as good as the ground
truth's plan, 1 as bad as not planning, negative when the plan found a better basin. Pairs where the
ground-truth plan gains less than ``min_gain`` over the straight line are left out (nothing to learn there).
Also the authors' metric: mean EE distance between induced and demonstrated trajectories
(``calculate_MEIRL_trajs_distance``: per waypoint, mean over waypoints, then over demonstrations).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.errors import EvaluationError
from ferlctl.planning.optimizer import Planner, straight_line
from ferlctl.planning.pairs import ee_positions
from ferlctl.reward.terms import build_cost

if TYPE_CHECKING:
    from collections.abc import Mapping

    from ferlctl.kinematics.layout import StateLayout
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.planning.optimizer import Solver
    from ferlctl.planning.pairs import Pairs
    from ferlctl.reward.demos import Demos
    from ferlctl.reward.terms import Reward
    from ferlctl.scene import Objects


def state_costs(reward: Reward, states: np.ndarray, layout: StateLayout, chunk: int = 8192) -> np.ndarray:
    """(B,) per-state cost of a reward on raw states (float64)."""
    cost = build_cost(reward, layout, dtype=torch.float64)
    with torch.no_grad():
        parts = [cost(torch.as_tensor(part)) for part in np.array_split(states, max(1, len(states) // chunk))]
    return torch.cat(parts).numpy()


def min_max(values: np.ndarray) -> np.ndarray:
    """Values scaled to [0, 1] over themselves (a constant maps to 0)."""
    span = float(values.max() - values.min())
    result: np.ndarray = (values - values.min()) / span if span > 0 else np.zeros_like(values)
    return result


def reward_accuracy(reward: Reward, truth: Reward, states: np.ndarray, layout: StateLayout) -> float:
    """MSE between the min-max normalised learned and ground-truth costs over test states."""
    if not len(states):
        raise EvaluationError("the test set holds no states")
    return float(
        np.mean((min_max(state_costs(reward, states, layout)) - min_max(state_costs(truth, states, layout))) ** 2)
    )


@dataclass
class Behaviour:
    """Ground-truth cost of each pair's plan under one reward, the regret, and the pairs that count."""

    cost: np.ndarray  # (P,) ground-truth objective + table penalty of the plan
    regret: np.ndarray  # (P,) NaN where the pair is left out
    violation: np.ndarray  # (P,) metres below the table limit

    def summary(self) -> dict[str, Any]:
        """Mean, median and count of the regret over the counted pairs, and how many plans hold the table."""
        kept = self.regret[np.isfinite(self.regret)]
        return {
            "regret_mean": float(kept.mean()) if len(kept) else None,
            "regret_median": float(np.median(kept)) if len(kept) else None,
            "pairs_counted": len(kept),
            "pairs": len(self.regret),
            "table_held": int((self.violation == 0).sum()),
        }


def behaviour_accuracy(
    rewards: Mapping[str, Reward],
    truth: Reward,
    objects: Objects,
    pairs: Pairs,
    *,
    model: RobotModel,
    solver: Solver | None = None,
    min_gain: float = 1e-3,
) -> dict[str, Behaviour]:
    """Behaviour of each named reward's plans, and of the ground truth's own (key ``ground truth``)."""
    judge = Planner(truth, objects, model=model)

    def cost(knots: np.ndarray | torch.Tensor) -> np.ndarray:
        with torch.no_grad():
            objective, penalty = judge.objective(torch.as_tensor(knots, dtype=judge.dtype))
        return (objective + penalty).double().numpy()

    best = judge.plan(pairs.starts, pairs.goals, solver)
    reference = cost(best.knots)
    line = straight_line(torch.as_tensor(pairs.starts), torch.as_tensor(pairs.goals), judge.problem.knots)
    gain = cost(line) - reference
    counted = gain > min_gain * np.maximum(1.0, np.abs(reference))
    results = {"ground truth": best}
    for name, reward in rewards.items():
        results[name] = Planner(reward, objects, model=model).plan(pairs.starts, pairs.goals, solver)
    report = {}
    for name, plan in results.items():
        value = cost(plan.knots)
        regret = np.where(counted, (value - reference) / np.where(counted, gain, 1.0), np.nan)
        report[name] = Behaviour(value, regret, plan.violation)
    return report


def demo_distance(reward: Reward, demos: Demos, *, model: RobotModel, solver: Solver | None = None) -> float:
    """The authors' metric: mean over demonstrations of the mean EE distance (m) per waypoint between the
    trajectory a reward induces for the demonstration's start and goal and the demonstration."""
    plan = Planner(reward, demos.objects, model=model).plan(demos.starts, demos.goals, solver)
    if plan.waypoints.shape != demos.waypoints.shape:
        msg = f"demonstrations have {demos.waypoints.shape[1]} waypoints, plans {plan.waypoints.shape[1]}"
        raise EvaluationError(msg)
    joints = demos.waypoints.shape[-1]
    induced = ee_positions(model, plan.waypoints.reshape(-1, joints))
    shown = ee_positions(model, demos.waypoints.reshape(-1, joints))
    return float(np.linalg.norm(induced - shown, axis=1).mean())
