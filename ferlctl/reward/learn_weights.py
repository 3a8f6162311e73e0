"""learn-reward, FERL's divide and conquer: features fixed (known ones and learned FEATURE_DIRs), only theta
learned from demonstrations by MaxEnt IRL with the same planner samples as :mod:`ferlctl.reward.irl`.

The cost is linear, C(s) = sum_k theta_k phi_k(s) / range_k, so the MaxEnt gradient per pair is
Phi(demo) - mean Phi(induced) with Phi the feature sums over the 41 waypoints; one Adam step per pair in
shuffled order, theta kept >= 0 (a cost weight), and the planner replans under the new theta. The
planner's fixed efficiency term (0.22, TrajOpt's ``joint_vel``) sets the scale, so theta itself, not only
its ratios, is identifiable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.errors import UsageError
from ferlctl.planning.optimizer import Planner
from ferlctl.progress import SILENT
from ferlctl.reward.irl import MaxEntOptions, maxent_loop, states_of
from ferlctl.reward.terms import EFFICIENCY, Reward, make_reward, make_term

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from ferlctl.kinematics.model import RobotModel
    from ferlctl.progress import Progress
    from ferlctl.reward.demos import Demos


@dataclass(frozen=True)
class WeightOptions:
    """Adam's step on theta, the starting theta of every term, and the MaxEnt loop."""

    lr: float = 0.5
    initial: float = 1.0
    maxent: MaxEntOptions = field(default_factory=MaxEntOptions)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise UsageError("must be positive", parameter="lr", value=self.lr)
        if not (math.isfinite(self.initial) and self.initial >= 0):
            raise UsageError("must be finite and not negative", parameter="initial", value=self.initial)


@dataclass
class LearnedWeights:
    """The reward with learned theta, theta after every iteration (I, K) and the mean loss per iteration."""

    reward: Reward
    history: np.ndarray
    losses: list[float]


def learn_weights(
    demos: Demos,
    features: Sequence[str | Path],
    *,
    model: RobotModel,
    options: WeightOptions | None = None,
    progress: Progress = SILENT,
) -> LearnedWeights:
    """Learn theta of fixed features (ground-truth names or feature folders) from demonstrations."""
    options = options or WeightOptions()
    terms = [make_term(str(f), options.initial) for f in features]
    if not terms or any(t.kind == EFFICIENCY for t in terms):
        raise UsageError("name state features (not efficiency) to weigh", parameter="features", value=list(features))
    planner = Planner(make_reward(terms), demos.objects, model=model)
    theta = torch.nn.Parameter(planner.cost.state_weights.clone())
    optimiser = torch.optim.Adam([theta], lr=options.lr)
    with torch.no_grad():
        demo_states = states_of(planner.builder, demos.objects, demos.waypoints, planner.dtype)
        demo_sums = planner.cost.features(demo_states.reshape(-1, demo_states.shape[-1]))
        demo_sums = demo_sums.reshape(*demo_states.shape[:2], -1).sum(1)
    history: list[np.ndarray] = []

    def update(pair: int, sampled: torch.Tensor) -> float:
        with torch.no_grad():
            sums = planner.cost.features(sampled.reshape(-1, sampled.shape[-1]))
            gap = demo_sums[pair] - sums.reshape(*sampled.shape[:2], -1).sum(1).mean(0)
        loss = theta @ gap
        optimiser.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        optimiser.step()
        with torch.no_grad():
            theta.clamp_(min=0.0)
            planner.cost.state_weights.copy_(theta)  # the planner's next induced samples use the new theta
        return float(loss.detach())

    def record() -> None:
        history.append(theta.detach().numpy().astype(np.float64).copy())

    losses = maxent_loop(planner, demos, options.maxent, update, progress, "reward iterations", record)
    weights = theta.detach().numpy().astype(np.float64)
    learned = [replace(t, weight=float(w)) for t, w in zip(terms, weights, strict=True)]
    reward = make_reward(learned, {"stage": "learn-reward", "demos": list(demos.ids), "lr": options.lr})
    return LearnedWeights(reward, np.asarray(history), losses)
