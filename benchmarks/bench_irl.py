"""Deep MaxEnt IRL: the authors' settings (50 iterations, 10 demonstrations, one induced sample), one thread.

Demonstrations are simulated for task 1 (coffee 0, table 10, laptop 10; known table and coffee).
One run alone, with its reward accuracy (min-max MSE to the ground truth on 10,000 uniform test
states) and the authors' induced-trajectory distance to the demonstrations; then 10 seeds on the
same demonstrations side by side (``deep_maxent_irl_runs``: their induced trajectories planned in
one batch), per run; and that batch beside the same batch with the authors' cold starts (every iteration
plans from the straight line for 50 solver iterations) instead of warm starts. Each once.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import torch

from benchmarks.table import Row
from ferlctl.artefacts import provenance
from ferlctl.evaluate.rewards import demo_distance, reward_accuracy
from ferlctl.evaluate.testset import make_testset
from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.problem import Solver
from ferlctl.reward.demos import Demos, resample
from ferlctl.reward.irl import (
    INDUCED,
    IrlOptions,
    MaxEntOptions,
    Run,
    deep_maxent_irl,
    deep_maxent_irl_runs,
    write_irl_rewards,
)
from ferlctl.reward.tasks import true_reward
from ferlctl.reward.terms import read_reward
from ferlctl.scene import load_scene
from ferlctl.simulate.demos import demonstrate
from ferlctl.tasks import TASKS
from tests.reward.make_feature import LAPTOP_SCENE

DEMOS = 10
SEEDS = 10


def run() -> list[Row]:
    """Seconds per ME-IRL run: alone, and among 10 seeds side by side."""
    torch.set_num_threads(1)
    model = RobotModel.load()
    scene = load_scene(LAPTOP_SCENE)
    simulated = demonstrate(model, scene, 1, DEMOS, seed=0)
    waypoints = torch.stack([torch.as_tensor(resample(d)) for d in simulated.demos]).numpy()
    demos = Demos(waypoints, list(range(DEMOS)), list(model.joint_names), scene.objects, "simulated")
    known = ["table", "coffee"]
    start = time.process_time()
    result = deep_maxent_irl(demos, known, model=model, options=IrlOptions())
    alone = time.process_time() - start
    states, layout = make_testset(model, scene.objects, 10_000, seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        reward = read_reward(
            write_irl_rewards(Path(tmp) / "reward", [result], provenance("irl", [], {"benchmark": "irl"}))[0]
        )
        mse = reward_accuracy(reward, true_reward(TASKS[1]), states, layout)
        distance = demo_distance(reward, demos, model=model)
    batch = {}
    for warm in (True, False):
        options = IrlOptions(maxent=MaxEntOptions(warm=warm, solver=INDUCED if warm else Solver()))
        start = time.process_time()
        deep_maxent_irl_runs([Run(seed, demos) for seed in range(SEEDS)], known, model=model, options=options)
        batch[warm] = time.process_time() - start
    note = f"reward MSE {mse:.4f}, induced-to-demo distance {distance:.3f} m"
    figure = f"ME-IRL run, 50 iterations, {DEMOS} demonstrations"
    return [
        Row("irl", f"{figure}, alone", alone, "s", note=note),
        Row("irl", f"{figure}, {SEEDS} seeds side by side (per run)", batch[True] / SEEDS, "s", "one run alone", alone),
        Row(
            "irl",
            f"{figure}, {SEEDS} seeds side by side (the batch), warm-started plans",
            batch[True],
            "s",
            "plans from the straight line, 50 solver iterations (the authors')",
            batch[False],
        ),
    ]
