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
from ferlctl.evaluate.metrics import aggregate
from ferlctl.planning.pairs import ee_positions
from ferlctl.planning.problem import PLAN, Solver, straight_line
from ferlctl.progress import SILENT
from ferlctl.reward.cost import build_cost, reward_planner
from ferlctl.vocabulary import Behaviours

if TYPE_CHECKING:
    from collections.abc import Mapping
    from pathlib import Path

    from ferlctl.kinematics.layout import StateLayout
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.planning.pairs import Pairs
    from ferlctl.progress import Progress
    from ferlctl.reward.demos import Demos
    from ferlctl.reward.terms import Reward
    from ferlctl.scene import Objects


#: How the ground truth's own plans are found: more iterations and restarts than a learned reward's.
REFERENCE = Solver(iterations=100, starts=3, restarts=6, keep=3, cull=10)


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
    """Behaviour of each named reward's plans (``solver``, default ``plan``'s) and of the ground truth's own
    (key ``ground truth``, planned with ``reference``)."""
    judge = reward_planner(truth, objects, model=model)

    def cost(knots: np.ndarray | torch.Tensor) -> np.ndarray:
        with torch.no_grad():
            objective, penalty = judge.objective(torch.as_tensor(knots, dtype=judge.dtype))
        return (objective + penalty).double().numpy()

    plans = {"ground truth": judge.plan(pairs.starts, pairs.goals, reference or REFERENCE)}
    for name, reward in rewards.items():
        plans[name] = reward_planner(reward, objects, model=model).plan(pairs.starts, pairs.goals, solver or PLAN)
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
    plan = reward_planner(reward, demos.objects, model=model).plan(demos.starts, demos.goals, solver)
    if plan.waypoints.shape != demos.waypoints.shape:
        msg = f"demonstrations have {demos.waypoints.shape[1]} waypoints, plans {plan.waypoints.shape[1]}"
        raise EvaluationError(msg)
    joints = demos.waypoints.shape[-1]
    induced = ee_positions(model, plan.waypoints.reshape(-1, joints))
    shown = ee_positions(model, demos.waypoints.reshape(-1, joints))
    return float(np.linalg.norm(induced - shown, axis=1).mean())


FERL, MEIRL, FERL_DEMOS, HAND = "FERL", "ME-IRL", "FERL, weights from demonstrations", "hand-written"


@dataclass(frozen=True)
class Described:
    """What a reward is in a study: its method, amount of data (traces or demonstrations) and seed."""

    method: str
    amount: int | None
    seed: int | None


def describe(reward: Reward) -> Described:
    """Method, data amount and seed read from a reward's terms and provenance: an ``irl`` term is ME-IRL
    (demonstrations it learned from); a learned feature makes it FERL (the feature's training traces)."""
    from ferlctl.features.store import ensemble_members, load_feature

    parameters = reward.provenance.get("parameters", {})
    kinds = {t.kind for t in reward.terms}
    if "irl" in kinds:
        demos, seed = parameters.get("demos"), parameters.get("seed")
        return Described(
            MEIRL, len(demos) if isinstance(demos, list) else None, seed if isinstance(seed, int) else None
        )
    learned = [t for t in reward.terms if t.kind in ("feature", "ensemble") and t.path is not None]
    if not learned:
        return Described(HAND, None, None)
    path = learned[0].path
    assert path is not None
    members = [path] if learned[0].kind == "feature" else ensemble_members(path)
    document = load_feature(members[0]).document
    seed = int(document["training"]["seed"]) if len(members) == 1 else None
    method = FERL_DEMOS if reward.provenance.get("stage") == "learn-reward" else FERL
    return Described(method, len(document["traces"]["ids"]), seed)


@dataclass
class Scored:
    """One reward of a study: where it is, what it is, its reward MSE and normalised test-state costs,
    and its behaviour when planned."""

    path: Path
    described: Described
    mse: float
    costs: np.ndarray
    behaviour: Behaviour | None = None


@dataclass
class RewardStudy:
    """Every scored reward, the ground truth's normalised costs and its own plans, and the report document."""

    scored: list[Scored]
    truth: np.ndarray
    ground_truth_behaviour: Behaviour | None
    document: dict[str, Any]


def _planned(scored: list[Scored], which: Behaviours) -> list[Scored]:
    if which is Behaviours.none:
        return []
    if which is Behaviours.all:
        return list(scored)
    most: dict[str, int] = {}
    for s in scored:
        most[s.described.method] = max(most.get(s.described.method, -1), s.described.amount or 0)
    return [s for s in scored if (s.described.amount or 0) == most[s.described.method]]


def study_rewards(
    rewards: Mapping[Path, Reward],
    truth: Reward,
    states: np.ndarray,
    layout: StateLayout,
    objects: Objects,
    pairs: Pairs | None,
    *,
    model: RobotModel,
    behaviours: Behaviours = Behaviours.largest,
    progress: Progress = SILENT,
) -> RewardStudy:
    """The paper's reward comparison on given rewards: reward MSE for every one, behaviour (regret) for the
    ones ``behaviours`` picks, grouped by method and amount of data with mean and standard error over seeds."""
    if not len(states):
        raise EvaluationError("the test set holds no states")
    gt_costs = min_max(state_costs(truth, states, layout))
    progress.start("scoring rewards", len(rewards))
    scored = []
    for path, reward in rewards.items():
        costs = min_max(state_costs(reward, states, layout))
        scored.append(Scored(path, describe(reward), float(np.mean((costs - gt_costs) ** 2)), costs))
        progress.advance()
    planned = _planned(scored, behaviours) if pairs is not None else []
    gt_behaviour = None
    if planned and pairs is not None:
        progress.start("planning", 1)
        named = {str(s.path): rewards[s.path] for s in planned}
        results = behaviour_accuracy(named, truth, objects, pairs, model=model)
        for s in planned:
            s.behaviour = results[str(s.path)]
        gt_behaviour = results["ground truth"]
        progress.advance()
    return RewardStudy(scored, gt_costs, gt_behaviour, study_document(scored, gt_behaviour))


def _summaries(scored: list[Scored]) -> dict[str, dict[str, Any]]:
    methods: dict[str, dict[str, Any]] = {}
    for s in sorted(scored, key=lambda s: (s.described.method, s.described.amount or 0)):
        entry = methods.setdefault(s.described.method, {"mse": {}, "behaviour": None})
        entry["mse"].setdefault(str(s.described.amount), []).append(s.mse)
    for method, entry in methods.items():
        entry["mse"] = {n: aggregate(values) for n, values in entry["mse"].items()}
        regrets = [
            s.behaviour.summary()["regret_mean"]
            for s in scored
            if s.described.method == method and s.behaviour is not None
        ]
        kept = [r for r in regrets if r is not None]
        if kept:
            amounts = {s.described.amount for s in scored if s.described.method == method and s.behaviour}
            entry["behaviour"] = {"regret": aggregate(kept), "amounts": sorted(a or 0 for a in amounts)}
    return methods


def hypotheses(methods: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The paper's H4 (FERL's reward MSE below ME-IRL's at every amount; its plans better) and H5 (its
    standard error smaller at the largest amount), checked on these numbers; empty without both methods."""
    if FERL not in methods or MEIRL not in methods:
        return {}
    ferl, irl = methods[FERL]["mse"], methods[MEIRL]["mse"]
    common = sorted((n for n in ferl if n in irl), key=lambda n: int(n) if n.isdigit() else -1)
    if not common:
        return {}
    losing = [int(n) for n in common if ferl[n]["mean"] >= irl[n]["mean"]]
    top = common[-1]
    result: dict[str, Any] = {
        "H4_reward_mse": {"holds": not losing, "amounts": [int(n) for n in common], "fails_at": losing},
        "H5_standard_error": {
            "holds": ferl[top]["sem"] < irl[top]["sem"],
            "amount": int(top),
            "ferl_sem": ferl[top]["sem"],
            "meirl_sem": irl[top]["sem"],
        },
    }
    fb, ib = methods[FERL]["behaviour"], methods[MEIRL]["behaviour"]
    if fb and ib:
        result["H4_behaviour"] = {
            "holds": fb["regret"]["mean"] < ib["regret"]["mean"],
            "ferl_regret": fb["regret"]["mean"],
            "meirl_regret": ib["regret"]["mean"],
        }
    return result


def study_document(scored: list[Scored], gt_behaviour: Behaviour | None) -> dict[str, Any]:
    """report.json's numbers (provenance is added by the caller)."""
    methods = _summaries(scored)
    return {
        "schema": "ferlctl.reward-report",
        "schema_version": 2,
        "rewards": [
            {
                "path": str(s.path),
                "method": s.described.method,
                "amount": s.described.amount,
                "seed": s.described.seed,
                "reward_mse": s.mse,
                "behaviour": s.behaviour.summary() if s.behaviour is not None else None,
            }
            for s in scored
        ],
        "methods": methods,
        "ground_truth_behaviour": gt_behaviour.summary() if gt_behaviour is not None else None,
        "hypotheses": hypotheses(methods),
        "reward_mse": "MSE between the min-max normalised learned and ground-truth costs over the test states",
        "regret": "(ground-truth cost of the plan - best found) / (straight line - best found), per pair; "
        "0 = the best plan known for the pair, 1 = no better than the straight line",
    }
