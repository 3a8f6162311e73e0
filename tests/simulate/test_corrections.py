"""The simulated person on the paper's tasks: unexplained pushes, expansion, and the weights reached."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ferlctl.kinematics.model import RobotModel
from ferlctl.recordings.corrections import read_correction
from ferlctl.reward.correct import correct
from ferlctl.reward.tasks import initial_reward, true_reward
from ferlctl.scene import load_scene
from ferlctl.simulate.corrections import simulate_corrections, teach, worst_plans
from ferlctl.tasks import TASKS
from tests.reward.make_feature import LAPTOP_SCENE

SCENE = load_scene(LAPTOP_SCENE)


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel.load()


def test_task_1_push_is_unexplained_until_the_laptop_feature_is_added(model: RobotModel, tmp_path: Path) -> None:
    task = TASKS[1]
    (sim,) = simulate_corrections(tmp_path, model, SCENE, 1, 1, seed=0)
    (push,) = read_correction(sim.path).pushes
    step = correct(
        initial_reward(task), SCENE.objects, push, model=model, feature="laptop", ground_truth=true_reward(task)
    )
    assert not step.explained
    assert (step.confidence.beta < 1.0).all()  # coffee and table cannot explain it
    assert step.expanded == "laptop"
    assert step.before["laptop"] == 0.0
    assert step.after["laptop"] > 0
    assert step.after["table"] == 10.0
    assert step.ground_truth_after is not None
    assert step.ground_truth_before is not None
    assert step.ground_truth_after < step.ground_truth_before


@pytest.mark.slow
@pytest.mark.parametrize("task", [1, 2, 3])
def test_sessions_reach_known_to_learned_near_one_and_every_update_lowers_the_true_objective(
    model: RobotModel, tmp_path: Path, task: int
) -> None:
    chosen = TASKS[task]
    for seed in (0, 1, 2):
        plans = worst_plans(model, SCENE.objects, chosen, 3, seed=seed, candidates=16)
        lesson = teach(tmp_path / str(seed), model, SCENE.objects, chosen, plans, seed=seed)
        assert lesson.steps
        assert not lesson.steps[0].explained
        assert lesson.steps[0].expanded == chosen.unknown
        moved = [s for s in lesson.steps if s.before != s.after]
        # the person's cost as the robot would minimise it under their reward (the featurize sum may rise)
        assert all(s.objective_after < s.objective_before for s in moved), [  # type: ignore[operator]
            (s.objective_before, s.objective_after) for s in moved
        ]
        weights = lesson.reward.weights()
        ratio = weights[chosen.known] / weights[chosen.unknown]
        assert 0.5 <= ratio <= 2.0, (seed, weights)
        assert weights["coffee"] < 1.0, (seed, weights)  # irrelevant, as the authors' pushes left it
        assert np.isfinite(list(weights.values())).all()
