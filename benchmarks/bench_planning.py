"""Trajectory optimisation: 100 start-goal pairs under a reward with a learned feature, one thread.

The reward is task 1 of the paper with the unknown feature learned (coffee 0, table 10, a laptop
feature trained on simulated traces 10). Reported: the batched planner (the authors' 50 iterations,
no restarts), the same solver in a per-pair Python loop, restarts, and the straight line, with the
mean objective and the share of pairs that hold the table at every upsampled waypoint.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.optimizer import Planner, Solver, straight_line
from ferlctl.planning.pairs import generate_pairs
from ferlctl.reward.terms import make_reward, make_term
from ferlctl.scene import load_scene
from tests.reward.make_feature import LAPTOP_SCENE, make_feature

PAIRS = 100


def run() -> None:
    """Print the planning figures."""
    torch.set_num_threads(1)
    model = RobotModel.load()
    objects = load_scene(LAPTOP_SCENE).objects
    with tempfile.TemporaryDirectory() as tmp:
        feature = make_feature(Path(tmp) / "laptop", 0, epochs=30)
        reward = make_reward([make_term("coffee", 0), make_term("table", 10), make_term(str(feature), 10)])
        planner = Planner(reward, objects, model=model)
    pairs = generate_pairs(model, PAIRS, seed=0)
    planner.plan(pairs.starts[:2], pairs.goals[:2])  # warm-up
    print(f"{'method':<44}{'seconds':>9}{'mean objective':>16}{'holds table':>13}")
    start = time.perf_counter()
    with torch.no_grad():
        line = straight_line(torch.as_tensor(pairs.starts), torch.as_tensor(pairs.goals), 5).to(planner.dtype)
        cost, _ = planner.objective(line)
    seconds = time.perf_counter() - start
    print(f"{'straight joint-space line':<44}{seconds:>9.3f}{float(cost.mean()):>16.3f}{'':>13}")
    for label, solver in (
        ("batched, 50 iterations (default)", Solver()),
        ("batched, 100 iterations x 9 starts", Solver(iterations=100, restarts=8)),
    ):
        start = time.perf_counter()
        plan = planner.plan(pairs.starts, pairs.goals, solver)
        seconds = time.perf_counter() - start
        held = float((plan.violation == 0).mean())
        print(f"{label:<44}{seconds:>9.2f}{plan.objective.mean():>16.3f}{held:>13.0%}")
    start = time.perf_counter()
    looped = [planner.plan(pairs.starts[i : i + 1], pairs.goals[i : i + 1]).objective[0] for i in range(PAIRS)]
    seconds = time.perf_counter() - start
    print(f"{'per-pair Python loop, 50 iterations':<44}{seconds:>9.2f}{np.mean(looped):>16.3f}")
