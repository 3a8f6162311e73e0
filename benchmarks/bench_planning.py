"""Trajectory optimisation: 100 start-goal pairs, one thread; speed, and quality against a many-restart reference.

Speed: the reward is task 1 of the paper with the unknown feature learned (coffee 0, table 10, a laptop
feature trained on simulated traces). Beside the batched planner (the authors' 50 iterations, no
restarts): the same solver in a per-pair Python loop (timed on the first 20 pairs, scaled to 100).

Quality, per task 1 and 3 under the true reward: the share of the best known improvement over the
straight line, sum (straight - plan) / sum (straight - best), over the first 20 pairs, of the default
``plan`` solver and of the authors' setting, from the same run. The best known is the lowest cost of a
plan that holds the table at all 41 waypoints among every plan of the run and an independent reference:
32 starts per pair (the straight line and 31 normal(0, 1 rad) restarts) solved 200 iterations in
float64, each pair's best then polished by scipy's L-BFGS-B (float64, its own line search and stopping).
A plan that breaks the table counts as no improvement.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from benchmarks.table import Row
from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.pairs import generate_pairs
from ferlctl.planning.problem import AUTHORS, PLAN, Solver
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.tasks import true_reward
from ferlctl.reward.terms import make_reward, make_term
from ferlctl.scene import load_scene
from ferlctl.tasks import TASKS
from tests.reward.make_feature import LAPTOP_SCENE, make_feature

if TYPE_CHECKING:
    from ferlctl.planning.optimizer import Planner, PlanResult
    from ferlctl.planning.pairs import Pairs
    from ferlctl.scene import Objects

PAIRS = 100
LOOPED = 20
QUALITY_PAIRS = 20
REFERENCE = Solver(iterations=200, restarts=31, seed=7)


def run() -> list[Row]:
    """Seconds for 100 pairs (default and the authors' setting, batched and looped); quality per task."""
    torch.set_num_threads(1)
    model = RobotModel.load()
    objects = load_scene(LAPTOP_SCENE).objects
    with tempfile.TemporaryDirectory() as tmp:
        feature = make_feature(Path(tmp) / "laptop", 0, epochs=30)
        reward = make_reward([make_term("coffee", 0), make_term("table", 10), make_term(str(feature), 10)])
        planner = reward_planner(reward, objects, model=model)
    pairs = generate_pairs(model, PAIRS, seed=0)
    planner.plan(pairs.starts[:2], pairs.goals[:2])  # warm-up
    seconds, plans = {}, {}
    for name, solver in (("authors", AUTHORS), ("default", PLAN), ("authors", AUTHORS), ("default", PLAN)):
        start = time.process_time()
        plans[name] = planner.plan(pairs.starts, pairs.goals, solver)
        seconds[name] = min(seconds.get(name, np.inf), time.process_time() - start)  # interleaved, best of 2
    start = time.process_time()
    looped = [planner.plan(pairs.starts[i : i + 1], pairs.goals[i : i + 1]).objective[0] for i in range(LOOPED)]
    per_pair = (time.process_time() - start) * PAIRS / LOOPED
    authors, default = plans["authors"], plans["default"]
    rows = [
        Row(
            "planning",
            f"plan {PAIRS} pairs, the authors' 50 iterations, batched",
            seconds["authors"],
            "s",
            "the same solver, pair by pair",
            per_pair,
            f"objective {authors.objective.mean():.3f} (loop {np.mean(looped):.3f})",
        ),
        Row(
            "planning",
            f"plan {PAIRS} pairs, default (3 starts + 3 restarts, keep 2, 70 iterations)",
            seconds["default"],
            "s",
            "the authors' setting",
            seconds["authors"],
            f"objective {default.objective.mean():.3f} against {authors.objective.mean():.3f}, "
            f"holds table {(default.violation == 0).mean():.0%}",
        ),
    ]
    return rows + [_quality(task, model, objects, pairs) for task in (1, 3)]


def _quality(task: int, model: RobotModel, objects: Objects, pairs: Pairs) -> Row:
    """The default's and the authors' share of the best known improvement on the first pairs of one task."""
    reward = true_reward(TASKS[task])
    planner = reward_planner(reward, objects, model=model)
    starts, goals = pairs.starts[:QUALITY_PAIRS], pairs.goals[:QUALITY_PAIRS]
    costs = {name: _feasible(planner.plan(starts, goals, s)) for name, s in (("default", PLAN), ("authors", AUTHORS))}
    reference = reward_planner(reward, objects, model=model, dtype=torch.float64)
    start = time.process_time()
    best = np.fmin(_reference(reference, starts, goals), np.fmin(costs["default"], costs["authors"]))
    spent = time.process_time() - start
    straight = reference.plan(starts, goals, Solver(iterations=0)).straight_objective
    share = {
        name: float(np.sum(straight - np.where(np.isfinite(c), c, straight)) / np.sum(straight - best))
        for name, c in costs.items()
    }
    return Row(
        "planning",
        f"task {task}: share of the best known improvement over the straight line, default plan",
        share["default"],
        "",
        "the authors' setting",
        share["authors"],
        f"{QUALITY_PAIRS} pairs; reference 32 starts x 200 iterations + L-BFGS-B polish, {spent:.0f} s",
        higher_is_better=True,
    )


def _feasible(plan: PlanResult) -> np.ndarray:
    """Objective per pair of plans that hold the table at every waypoint, NaN for the others."""
    return np.where(plan.violation == 0, plan.objective, np.nan)


def _reference(planner: Planner, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Best feasible objective per pair: 32 starts in float64, the best polished by L-BFGS-B (scipy)."""
    from scipy.optimize import minimize

    plan = planner.plan(starts, goals, REFERENCE)
    start, goal = torch.as_tensor(starts), torch.as_tensor(goals)
    shape = plan.knots[:, 1:-1].shape

    def total(x: np.ndarray) -> tuple[float, np.ndarray]:
        inner = torch.tensor(x.reshape(len(starts), -1), requires_grad=True)
        cost, penalty = planner.objective(planner.knots_of(start, goal, inner))
        value = (cost + penalty).sum()
        (grad,) = torch.autograd.grad(value, inner)
        return float(value.detach()), grad.numpy().reshape(-1)

    polished = minimize(total, plan.knots[:, 1:-1].reshape(-1), jac=True, method="L-BFGS-B", options={"maxiter": 500})
    knots = plan.knots.copy()
    knots[:, 1:-1] = polished.x.reshape(shape)
    again = planner.plan(starts, goals, Solver(iterations=0), seed=knots)
    return np.fmin(_feasible(plan), _feasible(again))
