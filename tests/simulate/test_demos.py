"""Simulated demonstrations: written as a recording that ``ingest --kind demos`` and read_demos take."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
import torch

from ferlctl.errors import UsageError
from ferlctl.kinematics.model import RobotModel
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.demos import read_demos
from ferlctl.reward.tasks import true_reward
from ferlctl.scene import load_scene
from ferlctl.simulate.demos import DemoStyle, simulate_demos
from ferlctl.tasks import TASKS
from tests.reward.demo_data import ingest_demos
from tests.reward.make_feature import LAPTOP_SCENE

if TYPE_CHECKING:
    from pathlib import Path

MODEL = RobotModel.load()
SCENE = load_scene(LAPTOP_SCENE)
STYLE = DemoStyle(iterations=30, restarts=1)


def test_simulated_demos_round_trip_and_are_near_optimal(tmp_path: Path) -> None:
    torch.set_num_threads(1)
    simulated = simulate_demos(tmp_path / "d.mcap", MODEL, SCENE, 1, 3, seed=5, style=STYLE)
    demos = read_demos(ingest_demos(tmp_path / "d.mcap", tmp_path / "d.parquet"), MODEL)
    assert demos.waypoints.shape == (3, 41, 7)
    assert demos.objects == SCENE.objects
    assert all(STYLE.states[0] <= len(d) <= STYLE.states[1] for d in simulated.demos)
    np.testing.assert_allclose(demos.starts, simulated.starts, atol=1e-9)
    np.testing.assert_allclose(demos.goals, simulated.goals, atol=1e-9)
    scorer = reward_planner(true_reward(TASKS[1]), SCENE.objects, model=MODEL)
    line = np.linspace(simulated.starts, simulated.goals, 41, axis=1)
    assert np.all(scorer.score(demos.waypoints).total < scorer.score(line).total)
    again = simulate_demos(tmp_path / "e.mcap", MODEL, SCENE, 1, 3, seed=5, style=STYLE)
    for a, b in zip(simulated.demos, again.demos, strict=True):
        np.testing.assert_array_equal(a, b)


def test_an_unknown_task_is_refused(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="task"):
        simulate_demos(tmp_path / "d.mcap", MODEL, SCENE, 7, 3, seed=0)
