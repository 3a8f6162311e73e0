"""The paper's reward comparison metrics (Sec. 4, H4/H5): reward accuracy and behaviour accuracy.

Reward accuracy: learned and ground-truth per-state cost on a test set, each min-max normalised over the
test set, then the MSE between them (the authors' ``delta`` per state; path terms such as efficiency are
not state functions and are left out).

Behaviour accuracy: plan pairs under a learned reward and under the ground truth, and cost every plan with
what the ground-truth planner minimises (its objective: 0.22 joint-velocity efficiency + ground-truth
features along the path, plus the table penalty). The table feature (EE height) can be negative, so the
authors' ratio of rewards to the ground truth's is not meaningful; we report the regret relative to the
straight line, (C(plan) - C*) / (C(straight line) - C*), with C* the best ground-truth cost known for the
pair: the minimum over the ground truth's own plan (``reference`` solver, restarts by default, since a
local optimum of the ground truth can be beaten by another reward's plan) and every evaluated plan. So
0 is the best plan known, 1 as bad as not planning; the ground truth's own plan is reported too (its
regret measures the planner). Pairs where C* gains less than ``min_gain`` (relative) over the straight
line are left out (nothing to learn there).
Also the authors' metric: mean EE distance between induced and demonstrated trajectories
(``calculate_MEIRL_trajs_distance``: per waypoint, mean over waypoints, then over demonstrations).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.errors import EvaluationError
from ferlctl.planning.optimizer import Planner, Solver, straight_line
from ferlctl.planning.pairs import ee_positions
from ferlctl.reward.terms import build_cost

if TYPE_CHECKING:
    from collections.abc import Mapping

    from ferlctl.kinematics.layout import StateLayout
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.planning.pairs import Pairs
    from ferlctl.reward.demos import Demos
    from ferlctl.reward.terms import Reward
    from ferlctl.scene import Objects


#: How the ground truth's own plans are found: more iterations and restarts than a learned reward's.
REFERENCE = Solver(iterations=100, restarts=4)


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
    reference: Solver | None = None,
    min_gain: float = 1e-3,
) -> dict[str, Behaviour]:
    """Behaviour of each named reward's plans (``solver``) and of the ground truth's own (key ``ground truth``,
    planned with ``reference``)."""
    judge = Planner(truth, objects, model=model)

    def cost(knots: np.ndarray | torch.Tensor) -> np.ndarray:
        with torch.no_grad():
            objective, penalty = judge.objective(torch.as_tensor(knots, dtype=judge.dtype))
        return (objective + penalty).double().numpy()

    plans = {"ground truth": judge.plan(pairs.starts, pairs.goals, reference or REFERENCE)}
    for name, reward in rewards.items():
        plans[name] = Planner(reward, objects, model=model).plan(pairs.starts, pairs.goals, solver)
    costs = {name: cost(plan.knots) for name, plan in plans.items()}
    best = np.min(np.stack(list(costs.values())), 0)
    line = straight_line(torch.as_tensor(pairs.starts), torch.as_tensor(pairs.goals), judge.problem.knots)
    gain = cost(line) - best
    counted = gain > min_gain * np.maximum(1.0, np.abs(best))
    return {
        name: Behaviour(value, np.where(counted, (value - best) / np.where(counted, gain, 1.0), np.nan), plan.violation)
        for (name, plan), value in zip(plans.items(), costs.values(), strict=True)
    }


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
