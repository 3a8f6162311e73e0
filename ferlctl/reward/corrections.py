"""Learning reward weights from physical corrections (FERL Sec. 3.3, after Bajcsy et al. 2017).

A push u_H (joint torques, N m) at time t deforms the executed trajectory tau (the authors'
``Trajectory.deform``): A is the (n+2) x n second-difference matrix (1, -2, 1 down each column),
R = A^T A, H = R^-1 e_1 rescaled to norm sqrt(n), and the n waypoints from index int(t / dt) + 1 move
by alpha * H * u_H per joint (alpha = -0.01, n = 5); a window that runs past the end leaves tau
unchanged. The deformation is linear in u: tau_H = tau + g u^T with g the (N,) deformation row.

Phi(tau) is the authors' ``featurize`` sum: range-normalised state features at waypoints 1..N-1 (the
start is skipped), efficiency terms as sum ||q_t - q_{t-1}||^2 / range. The update per torque sample is
theta' = max(theta - step * (Phi(tau_H) - Phi(tau)), 0), moving only the feature of largest |dPhi|
(rule ``max``) or all of them (``all``), every sample against the same pre-push tau, as the authors do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.errors import UsageError

if TYPE_CHECKING:
    from ferlctl.planning.optimizer import Planner
    from ferlctl.reward.cost import RewardCost

ALPHA = -0.01
WIDTH = 5
STEP = 1.0


class Rule(StrEnum):
    """Which weights one torque sample moves: the feature of largest |dPhi| (the authors') or all."""

    max = "max"
    all = "all"


@dataclass(frozen=True)
class Deformation:
    """The deformation's gain ``alpha`` (rad per N m) and window ``width`` n (waypoints)."""

    alpha: float = ALPHA
    width: int = WIDTH

    def __post_init__(self) -> None:
        if self.width < 1 or not math.isfinite(self.alpha):
            msg = f"alpha {self.alpha} and width {self.width}: need a finite alpha and a width of at least 1"
            raise UsageError(msg)

    def shape(self) -> np.ndarray:
        """H = R^-1 e_1 * sqrt(n) / ||R^-1 e_1||, R = A^T A of the (1, -2, 1) difference matrix A."""
        n = self.width
        a = np.zeros((n + 2, n))
        columns = np.arange(n)
        a[columns, columns], a[columns + 1, columns], a[columns + 2, columns] = 1.0, -2.0, 1.0
        h = np.linalg.solve(a.T @ a, np.eye(n)[0])
        shape: np.ndarray = h * math.sqrt(n) / np.linalg.norm(h)
        return shape

    def index(self, times: np.ndarray, timestep: float) -> np.ndarray:
        """First deformed waypoint int(t / dt) + 1 of each push time (s since the plan started)."""
        # 1e-9 keeps a time stored in nanoseconds (2.9999999999 s) on the waypoint it names (3 s).
        index: np.ndarray = np.floor(np.asarray(times, dtype=np.float64) / timestep + 1e-9).astype(np.int64) + 1
        return index

    def rows(self, times: np.ndarray, timestep: float, waypoints: int) -> np.ndarray:
        """(S, N) deformation rows g: tau_H = tau + g u^T; zero where the window runs past the end."""
        index = self.index(times, timestep)
        rows = np.zeros((len(index), waypoints))
        fits = (index >= 0) & (index + self.width <= waypoints)
        columns = index[fits, None] + np.arange(self.width)
        rows[np.flatnonzero(fits)[:, None], columns] = self.alpha * self.shape()
        return rows


def deform(waypoints: torch.Tensor, rows: torch.Tensor, torques: torch.Tensor) -> torch.Tensor:
    """Deformed trajectories tau + g u^T: waypoints (N, J), rows (S, N), torques (S, ..., J) -> (S, ..., N, J)."""
    extra = torques.ndim - 2
    g = rows.reshape(rows.shape[0], *([1] * extra), rows.shape[1], 1)
    return waypoints + g * torques.unsqueeze(-2)


class FeatureSums:
    """Phi of trajectories under a planner's reward cost: (..., N, J) waypoints -> (..., K) in reward term
    order, differentiable in the waypoints (the authors' ``featurize`` summed over waypoints 1..N-1). The
    terms and ranges are read from the cost at each call, so a cost's update shows at once."""

    def __init__(self, planner: Planner[RewardCost]) -> None:
        self.planner = planner

    @property
    def names(self) -> list[str]:
        """The terms, in reward order."""
        return list(self.planner.cost.names)

    def __call__(self, waypoints: torch.Tensor) -> torch.Tensor:
        """(..., K) feature sums."""
        cost = self.planner.cost
        names = cost.names
        computed = cost.state_names + cost.path_names
        lead, (n, j) = waypoints.shape[:-2], waypoints.shape[-2:]
        flat = waypoints.reshape(-1, n, j).to(self.planner.dtype)
        states = self.planner.builder(flat[:, 1:].reshape(-1, j), self.planner.objects)
        state = cost.features(states).reshape(len(flat), n - 1, -1).sum(1)
        steps = flat[:, 1:] - flat[:, :-1]
        path = (steps * steps).sum((1, 2)).unsqueeze(1) * cost.path_scales.to(self.planner.dtype)
        order = [computed.index(name) for name in names]
        return torch.cat([state, path], 1)[:, order].reshape(*lead, len(names))


def feature_change(
    sums: FeatureSums, waypoints: torch.Tensor, rows: torch.Tensor, torques: torch.Tensor
) -> torch.Tensor:
    """dPhi = Phi(tau_H) - Phi(tau) of each torque sample: (S, K)."""
    with torch.no_grad():
        return sums(deform(waypoints, rows, torques)) - sums(waypoints)


def update_weights(weights: np.ndarray, change: np.ndarray, rule: Rule = Rule.max, step: float = STEP) -> np.ndarray:
    """theta after one update per sample, theta_s = max(theta_{s-1} - step * m_s * dPhi_s, 0), m_s the rule's mask.

    Each weight follows its own clipped walk, so the result is Lindley's closed form
    max(theta_0 + c_S, max_s (c_S - c_s)) with c_s the cumulative increments: no loop over samples.
    """
    delta = np.atleast_2d(np.asarray(change, dtype=np.float64))
    theta = np.asarray(weights, dtype=np.float64)
    if delta.shape[1] != len(theta) or not np.isfinite(delta).all():
        msg = f"feature changes of shape {delta.shape} do not fit {len(theta)} weights, or are not finite"
        raise UsageError(msg)
    mask = np.ones_like(delta)
    if rule is Rule.max:
        mask = np.zeros_like(delta)
        mask[np.arange(len(delta)), np.abs(delta).argmax(1)] = 1.0
    walk = np.cumsum(np.vstack([np.zeros(len(theta)), -step * mask * delta]), axis=0)
    updated: np.ndarray = np.maximum(theta + walk[-1], (walk[-1] - walk).max(0))
    return updated


def knots_of(waypoints: np.ndarray, times: np.ndarray, knots: int) -> np.ndarray:
    """(K, J) knots at uniform times over a trajectory's span, by linear interpolation (``downsample``)."""
    at = np.linspace(times[0], times[-1], knots)
    upper = np.clip(np.searchsorted(times, at, side="right"), 1, len(times) - 1)
    lower = upper - 1
    fraction = np.clip((at - times[lower]) / np.maximum(times[upper] - times[lower], 1e-12), 0.0, 1.0)
    result: np.ndarray = waypoints[lower] + fraction[:, None] * (waypoints[upper] - waypoints[lower])
    return result
