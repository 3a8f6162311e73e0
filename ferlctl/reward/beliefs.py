"""The paper's Bayesian belief over (theta, beta) for a push, beside the authors' beta-hat.

For one push the robot asks whether its features explain tau_H (the executed plan deformed by the push's
first torque sample, as beta-hat uses). The belief b(theta, beta) propto P(tau_H | theta, beta) on a grid:
beta in the paper's {0.01, ..., 100}, theta on a simplex grid over the reward's state features, and the
partition function over sample trajectories: one plan per grid theta (the same start and goal, weights
scaled to the reward's total so they trade off against efficiency like the robot's own plan), planned
together in one batch, the executed plan tau, and tau_H itself (as the authors' ``demo_learner``).
E[beta] below the threshold says what beta-hat below it says: the features cannot explain the push.
The report page (the report of ``correct``) is drawn from these in :mod:`ferlctl.evaluate.belief_report`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.planning.problem import Solver
from ferlctl.reward.confidence import BETAS, belief, simplex_grid
from ferlctl.reward.corrections import FeatureSums, deform
from ferlctl.reward.steps import PushBelief

if TYPE_CHECKING:
    from ferlctl.planning.optimizer import Planner
    from ferlctl.reward.confidence import Confidence
    from ferlctl.reward.cost import RewardCost


@dataclass(frozen=True)
class BeliefGrid:
    """The belief's grid: beta values, theta on the simplex in steps of 1 / ``divisions``, the samples' solver."""

    betas: tuple[float, ...] = BETAS
    divisions: int = 4
    solver: Solver = field(default_factory=Solver)


def push_belief(
    planner: Planner[RewardCost],
    waypoints: torch.Tensor,
    row: torch.Tensor,
    torque: torch.Tensor,
    verdict: Confidence,
    grid: BeliefGrid,
) -> PushBelief:
    """The belief over ``planner``'s reward features for the deformation of ``waypoints`` (N, J) by one torque
    sample (J,) along ``row`` (N,); the grid's samples are planned in one batch between the plan's ends."""
    sums = FeatureSums(planner)
    names = [n for n in sums.names if n in planner.cost.state_names]
    columns = [sums.names.index(n) for n in names]
    order = [planner.cost.state_names.index(n) for n in names]
    thetas = simplex_grid(len(names), grid.divisions)
    weights = {t.name: abs(t.weight) for t in planner.cost.terms}
    scale = sum(weights[n] for n in names) or 1.0
    planned = np.zeros((len(thetas), len(planner.cost.state_names)))
    planned[:, order] = scale * thetas
    ends = waypoints.numpy()[[0, -1]]
    starts, goals = np.repeat(ends[:1], len(thetas), 0), np.repeat(ends[1:], len(thetas), 0)
    samples = planner.plan(starts, goals, grid.solver, weights=planned).waypoints
    with torch.no_grad():
        human = sums(deform(waypoints, row.unsqueeze(0), torque.unsqueeze(0))[0]).numpy()[columns]
        trajectories = torch.cat([torch.as_tensor(samples, dtype=waypoints.dtype), waypoints.unsqueeze(0)])
        phi = sums(trajectories).numpy()[:, columns]
    posterior = belief(human, phi, thetas, grid.betas)
    hat = verdict.beta[[verdict.names.index(n) for n in names]]
    return PushBelief(names, posterior, hat, verdict.threshold, human, phi, float(scale))
