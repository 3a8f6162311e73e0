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
from ferlctl.progress import SILENT
from ferlctl.reward.adam import Adam
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.irl import MaxEntOptions, Run, maxent_loop, shared_objects, states_of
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
    runs = [Run(options.maxent.seed, demos)]
    return learn_weights_runs(runs, features, model=model, options=options, progress=progress)[0]


def learn_weights_runs(
    runs: Sequence[Run],
    features: Sequence[str | Path],
    *,
    model: RobotModel,
    options: WeightOptions | None = None,
    progress: Progress = SILENT,
) -> list[LearnedWeights]:
    """Independent runs (seeds, each with its demonstrations) of :func:`learn_weights`, planned in one batch
    with one theta per run; a run gives the same theta as when learned alone."""
    options = options or WeightOptions()
    terms = [make_term(str(f), options.initial) for f in features]
    if not terms or any(t.kind == EFFICIENCY for t in terms):
        raise UsageError("name state features (not efficiency) to weigh", parameter="features", value=list(features))
    objects = shared_objects(runs)
    planner = reward_planner(make_reward(terms), objects, model=model, members=len(runs))
    thetas = [torch.nn.Parameter(planner.cost.state_weights.clone()) for _ in runs]
    optimisers = [Adam([theta], lr=options.lr) for theta in thetas]
    demo_sums = []
    with torch.no_grad():
        for run in runs:
            states = states_of(planner.builder, objects, run.demos.waypoints, planner.dtype)
            sums = planner.cost.features(states.reshape(-1, states.shape[-1]))
            demo_sums.append(sums.reshape(*states.shape[:2], -1).sum(1))
    histories: list[list[np.ndarray]] = [[] for _ in runs]

    def update(run: int, pair: int, sampled: torch.Tensor) -> float:
        theta = thetas[run]
        with torch.no_grad():
            sums = planner.cost.features(sampled.reshape(-1, sampled.shape[-1]))
            gap = demo_sums[run][pair] - sums.reshape(*sampled.shape[:2], -1).sum(1).mean(0)
        loss = theta @ gap
        optimisers[run].zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        optimisers[run].step()
        with torch.no_grad():
            theta.clamp_(min=0.0)
            planner.cost.member_weights[run].copy_(theta)  # this run's next induced samples use its new theta
        return float(loss.detach())

    def record() -> None:
        for history, theta in zip(histories, thetas, strict=True):
            history.append(theta.detach().numpy().astype(np.float64).copy())

    losses = maxent_loop(planner, runs, options.maxent, update, progress, "reward iterations", record)
    results = []
    for run, theta, history, loss in zip(runs, thetas, histories, losses, strict=True):
        weights = theta.detach().numpy().astype(np.float64)
        learned = [replace(t, weight=float(w)) for t, w in zip(terms, weights, strict=True)]
        parameters = {"stage": "learn-reward", "demos": list(run.demos.ids), "lr": options.lr, "seed": run.seed}
        results.append(LearnedWeights(make_reward(learned, parameters), np.asarray(history), loss))
    return results
