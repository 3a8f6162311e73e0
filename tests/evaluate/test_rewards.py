"""Reward accuracy (min-max normalised MSE on a test set), behaviour regret and the authors' demo distance."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ferlctl.evaluate.rewards import behaviour_accuracy, demo_distance, reward_accuracy
from ferlctl.evaluate.testset import make_testset
from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.pairs import generate_pairs, pairs_from_arrays
from ferlctl.planning.problem import Solver
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.demos import Demos
from ferlctl.reward.tasks import initial_reward, true_reward
from ferlctl.reward.terms import make_reward, make_term
from ferlctl.scene import load_scene
from ferlctl.simulate.corrections import worst_plans
from ferlctl.tasks import TASKS
from tests.reward.make_feature import LAPTOP_SCENE

MODEL = RobotModel.load()
OBJECTS = load_scene(LAPTOP_SCENE).objects
TRUTH = true_reward(TASKS[1])


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def test_reward_accuracy_is_zero_for_a_rescaled_truth_and_grows_with_a_missing_feature() -> None:
    states, layout = make_testset(MODEL, OBJECTS, 2000, seed=0)
    scaled = make_reward([make_term("table", 3.0), make_term("laptop", 3.0)])
    missing = initial_reward(TASKS[1])
    assert reward_accuracy(scaled, TRUTH, states, layout) == pytest.approx(0.0, abs=1e-12)
    assert reward_accuracy(missing, TRUTH, states, layout) > 1e-3


def test_behaviour_regret_is_lower_for_the_truth_than_without_the_unknown_feature() -> None:
    plans = worst_plans(MODEL, OBJECTS, TASKS[1], 4, seed=0, candidates=16)  # initial plans over the laptop
    pairs = pairs_from_arrays(MODEL, plans[:, 0], plans[:, -1])
    report = behaviour_accuracy(
        {"initial": initial_reward(TASKS[1])}, TRUTH, OBJECTS, pairs, model=MODEL, solver=Solver(iterations=30)
    )
    truth, initial = report["ground truth"].summary(), report["initial"].summary()
    assert initial["pairs_counted"] == truth["pairs_counted"] > 0
    assert min(np.nanmin(report["ground truth"].regret), np.nanmin(report["initial"].regret)) == 0.0
    assert 0.0 <= truth["regret_mean"] < initial["regret_mean"]


def test_demo_distance_is_zero_for_demonstrations_planned_under_the_reward() -> None:
    pairs = generate_pairs(MODEL, 3, seed=4)
    solver = Solver(iterations=20)
    waypoints = reward_planner(TRUTH, OBJECTS, model=MODEL).plan(pairs.starts, pairs.goals, solver).waypoints
    demos = Demos(waypoints, [0, 1, 2], list(MODEL.joint_names), OBJECTS, "planned")
    assert demo_distance(TRUTH, demos, model=MODEL, solver=solver) == pytest.approx(0.0, abs=1e-5)
    assert demo_distance(initial_reward(TASKS[1]), demos, model=MODEL, solver=solver) > 1e-3
