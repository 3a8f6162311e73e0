"""The planner optimises the cost it is handed: any PlanningCost, not only a reward's."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ferlctl.errors import UsageError
from ferlctl.kinematics.layout import RawStateBuilder, StateLayout
from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.optimizer import Planner
from ferlctl.planning.pairs import ee_positions, generate_pairs
from ferlctl.planning.problem import Solver


class Height:
    """A cost of one state term, the end effector's height, with weight ``weight`` and no path term."""

    def __init__(self, layout: StateLayout, weight: float) -> None:
        self.layout = layout
        self.names = ["height"]
        self.state_names = ["height"]
        self.path_names: list[str] = []
        self.learned_mask = [False]
        self.members = None
        self.state_weights = torch.tensor([weight])
        self.path_weights = torch.zeros(0)
        self._column = layout.columns.index(f"{layout.ee_frame}.z")

    def features(self, states: torch.Tensor, groups: torch.Tensor | None = None) -> torch.Tensor:
        return states[:, self._column : self._column + 1] - states.new_tensor(-1.0)

    def weights(self, groups: torch.Tensor | None = None) -> torch.Tensor:
        return self.state_weights


@pytest.fixture(scope="module")
def model() -> RobotModel:
    torch.set_num_threads(1)
    return RobotModel.load()


def test_a_cost_of_ones_own_is_planned_and_scored(model: RobotModel) -> None:
    layout = RawStateBuilder(model, []).layout
    pairs = generate_pairs(model, 4, seed=3)
    solver = Solver(iterations=20)
    flat = Planner(Height(layout, 0.0), {}, model=model).plan(pairs.starts, pairs.goals, solver)
    low = Planner(Height(layout, 20.0), {}, model=model)
    plan = low.plan(pairs.starts, pairs.goals, solver)
    height = [ee_positions(model, p.waypoints.reshape(-1, 7))[:, 2].mean() for p in (flat, plan)]
    assert height[1] < height[0]  # weighting the height lowers the hand
    scores = low.score(plan.waypoints)
    assert scores.names == ["height"]
    np.testing.assert_allclose(scores.total, scores.costs[:, 0])
    # weights read at each call: the same planner under a new weight plans as a new planner would
    low.cost.state_weights = torch.tensor([0.0])
    again = low.plan(pairs.starts, pairs.goals, solver)
    np.testing.assert_array_equal(again.waypoints, flat.waypoints)


def test_a_cost_of_another_scene_is_refused(model: RobotModel) -> None:
    other = RawStateBuilder(model, ["laptop"]).layout
    with pytest.raises(UsageError, match="other than the scene's"):
        Planner(Height(other, 1.0), {}, model=model)
