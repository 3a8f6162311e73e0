"""A reward's cost is built once: new weights and an added feature change it in place, nothing is reloaded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from ferlctl.errors import UsageError
from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.pairs import generate_pairs
from ferlctl.planning.problem import Solver
from ferlctl.reward import state_terms
from ferlctl.reward.correct import expand, with_weights
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.terms import make_reward, make_term
from ferlctl.scene import load_scene
from tests.reward.make_feature import LAPTOP_SCENE, make_feature

OBJECTS = load_scene(LAPTOP_SCENE).objects


@pytest.fixture(scope="module")
def model() -> RobotModel:
    torch.set_num_threads(1)
    return RobotModel.load()


def test_an_updated_cost_plans_as_a_fresh_one_and_loads_only_the_added_feature(
    model: RobotModel, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first, second = make_feature(tmp_path / "first", 0), make_feature(tmp_path / "second", 1)
    loads: list[Path] = []
    load = state_terms.load_feature
    monkeypatch.setattr(state_terms, "load_feature", lambda path: loads.append(Path(path)) or load(path))
    reward = make_reward([make_term("coffee", 0.0), make_term("table", 10.0), make_term(str(first), 5.0)])
    planner = reward_planner(reward, OBJECTS, model=model, dtype=torch.float64)
    assert loads == [first]
    expanded = expand(reward, second)
    updated = with_weights(expanded, np.array([1.0, 8.0, 2.0, 3.0]))
    planner.cost.update(expanded)
    planner.cost.update(updated)
    assert loads == [first, second]  # the held feature is not loaded again
    pairs = generate_pairs(model, 3, seed=1)
    solver = Solver(iterations=15)
    fresh = reward_planner(updated, OBJECTS, model=model, dtype=torch.float64)
    np.testing.assert_array_equal(
        planner.plan(pairs.starts, pairs.goals, solver).waypoints,
        fresh.plan(pairs.starts, pairs.goals, solver).waypoints,
    )
    np.testing.assert_array_equal(
        planner.score(fresh.plan(pairs.starts, pairs.goals).waypoints).costs,
        fresh.score(fresh.plan(pairs.starts, pairs.goals).waypoints).costs,
    )
    assert planner.cost.names == [t.name for t in updated.terms]


def test_update_takes_only_the_cost_s_own_terms(model: RobotModel) -> None:
    planner = reward_planner(make_reward([make_term("coffee", 0.0), make_term("table", 10.0)]), OBJECTS, model=model)
    with pytest.raises(UsageError, match="its own terms"):
        planner.cost.update(make_reward([make_term("table", 10.0), make_term("coffee", 0.0)]))
    with pytest.raises(UsageError, match="its own terms"):
        planner.cost.update(make_reward([make_term("coffee", 0.0)]))
