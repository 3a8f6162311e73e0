"""Deep MaxEnt IRL: one run of the authors' settings (50 iterations, 10 demonstrations), one thread.

Demonstrations are simulated for task 1 (coffee 0, table 10, laptop 10; known table and coffee).
Reported per setting: wall and CPU seconds, reward accuracy (min-max MSE to the ground truth on 10,000
uniform test states) and the authors' induced-trajectory distance to the demonstrations. Settings: the
authors' one induced sample per pair, and 3 samples per pair from restarts.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import torch

from ferlctl.evaluate.rewards import demo_distance, reward_accuracy
from ferlctl.evaluate.testset import make_testset
from ferlctl.kinematics.model import RobotModel
from ferlctl.reward.demos import Demos, resample
from ferlctl.reward.irl import IrlOptions, MaxEntOptions, deep_maxent_irl, write_irl_rewards
from ferlctl.reward.terms import read_reward
from ferlctl.scene import load_scene
from ferlctl.simulate.corrections import TASKS
from ferlctl.simulate.demos import demonstrate
from tests.reward.make_feature import LAPTOP_SCENE

DEMOS = 10


def run() -> None:
    """Print the IRL figures."""
    torch.set_num_threads(1)
    model = RobotModel.load()
    scene = load_scene(LAPTOP_SCENE)
    simulated = demonstrate(model, scene, 1, DEMOS, seed=0)
    waypoints = torch.stack([torch.as_tensor(resample(d)) for d in simulated.demos]).numpy()
    demos = Demos(waypoints, list(range(DEMOS)), list(model.joint_names), scene.objects, "simulated")
    states, layout = make_testset(model, scene.objects, 10_000, seed=0)
    truth = TASKS[1].ground_truth()
    print(f"{'setting':<36}{'wall s':>8}{'cpu s':>8}{'reward MSE':>12}{'demo dist m':>13}")
    for label, maxent in (
        ("1 induced sample (authors')", MaxEntOptions()),
        ("3 samples per pair (restarts)", MaxEntOptions(samples=3)),
    ):
        wall, cpu = time.perf_counter(), time.process_time()
        result = deep_maxent_irl(demos, ["table", "coffee"], model=model, options=IrlOptions(maxent=maxent))
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        with tempfile.TemporaryDirectory() as tmp:
            reward = read_reward(write_irl_rewards(Path(tmp) / "reward", [result], {"stage": "benchmark"})[0])
            mse = reward_accuracy(reward, truth, states, layout)
            distance = demo_distance(reward, demos, model=model)
        print(f"{label:<36}{wall:>8.1f}{cpu:>8.1f}{mse:>12.4f}{distance:>13.3f}")
