"""The paper's tasks (:mod:`ferlctl.tasks`) as rewards: the robot's initial one and the person's."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ferlctl.reward.terms import make_reward, make_term

if TYPE_CHECKING:
    from ferlctl.reward.terms import Reward
    from ferlctl.tasks import Task


def _reward(task: Task, weights: dict[str, float]) -> Reward:
    return make_reward([make_term(feature, weight) for feature, weight in weights.items()], {"task": task.number})


def initial_reward(task: Task) -> Reward:
    """The robot's reward before corrections: coffee 0 and the known feature at its true 10."""
    return _reward(task, task.initial_weights())


def true_reward(task: Task) -> Reward:
    """The person's reward: coffee 0, known 10, unknown 10."""
    return _reward(task, task.true_weights())
