"""Trajectory optimisation: 100 start-goal pairs under a reward with a learned feature, one thread.

The reward is task 1 of the paper with the unknown feature learned (coffee 0, table 10, a laptop
feature trained on simulated traces). Beside the batched planner (the authors' 50 iterations, no
restarts): the same solver in a per-pair Python loop (timed on the first 20 pairs, scaled to 100;
it takes about 25 times as long as the batch). Also restarts and the straight line, with the mean
objective and the share of pairs that hold the table at every upsampled waypoint.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.table import Row
from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.pairs import generate_pairs
from ferlctl.planning.problem import Solver, straight_line
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.terms import make_reward, make_term
from ferlctl.scene import load_scene
from tests.reward.make_feature import LAPTOP_SCENE, make_feature

PAIRS = 100
LOOPED = 20


def run() -> list[Row]:
    """Seconds for 100 pairs: batched beside the per-pair loop; restarts and the straight line."""
    torch.set_num_threads(1)
    model = RobotModel.load()
    objects = load_scene(LAPTOP_SCENE).objects
    with tempfile.TemporaryDirectory() as tmp:
        feature = make_feature(Path(tmp) / "laptop", 0, epochs=30)
        reward = make_reward([make_term("coffee", 0), make_term("table", 10), make_term(str(feature), 10)])
        planner = reward_planner(reward, objects, model=model)
    pairs = generate_pairs(model, PAIRS, seed=0)
    planner.plan(pairs.starts[:2], pairs.goals[:2])  # warm-up
    start = time.process_time()
    plan = planner.plan(pairs.starts, pairs.goals, Solver())
    batched = time.process_time() - start
    start = time.process_time()
    looped = [planner.plan(pairs.starts[i : i + 1], pairs.goals[i : i + 1]).objective[0] for i in range(LOOPED)]
    per_pair = (time.process_time() - start) * PAIRS / LOOPED
    held = (plan.violation == 0).mean()
    note = f"objective {plan.objective.mean():.3f} (loop {np.mean(looped):.3f}), holds table {held:.0%}"
    rows = [
        Row(
            "planning",
            f"plan {PAIRS} pairs, 50 iterations, batched",
            batched,
            "s",
            "the same solver, pair by pair",
            per_pair,
            note,
        )
    ]
    start = time.process_time()
    restarts = planner.plan(pairs.starts, pairs.goals, Solver(iterations=100, restarts=8))
    seconds = time.process_time() - start
    note = f"objective {restarts.objective.mean():.3f}, holds table {(restarts.violation == 0).mean():.0%}"
    rows.append(Row("planning", f"plan {PAIRS} pairs, 100 iterations x 9 starts, batched", seconds, "s", note=note))
    start = time.process_time()
    with torch.no_grad():
        line = straight_line(torch.as_tensor(pairs.starts), torch.as_tensor(pairs.goals), 5).to(planner.dtype)
        cost, _ = planner.objective(line)
    note = f"objective {float(cost.mean()):.3f}"
    rows.append(
        Row(
            "planning",
            f"straight joint-space line, {PAIRS} pairs (scored)",
            time.process_time() - start,
            "s",
            note=note,
        )
    )
    return rows
