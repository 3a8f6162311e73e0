"""Can the robot's features explain a push? The authors' beta-hat per feature, and the paper's belief.

beta-hat (``PHRILearner.learn_betas``): for each feature i, u* = argmin_u ||u||^2 + lambda (Phi_i(tau(u))
- Phi_i(tau(u_H)))^2 (lambda = 5000) is the cheapest push changing feature i as much as u_H does, and
beta_i = k ||u*||^2 / (2 | ||u_H||^2 - ||u*||^2 |), k the number of features (``num_features``, their
"F"). A push all of whose features give beta_i < epsilon = 1 is unexplained: a feature is missing.
The authors minimise with L-BFGS-B from u_H but pass the gradient of ||u||^2 only (``jac = 2u``);
:func:`confidence` solves with the true gradient by default (``Gradient.authors`` reproduces theirs).

The belief (Sec. 3.4): b(theta, beta) propto P(tau_H | theta, beta) b with the Boltzmann likelihood
P = exp(-beta theta.Phi(tau_H)) / sum_j exp(-beta theta.Phi(tau_j)), the partition sum over sample
trajectories (plans under the grid's weights) and tau_H itself, as the authors' ``demo_learner`` does.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.errors import UsageError
from ferlctl.reward.corrections import deform

if TYPE_CHECKING:
    from ferlctl.reward.corrections import FeatureSums

LAMBDA = 5000.0
THRESHOLD = 1.0
BETAS = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0)


class Gradient(StrEnum):
    """How u* is found: the objective's true gradient (batched Levenberg-Marquardt over features) or the
    authors' L-BFGS-B given only the gradient of ||u||^2."""

    true = "true"
    authors = "authors"


@dataclass
class Confidence:
    """beta-hat per feature (reward term order), the optimal pushes u* (K, J), and the verdict."""

    names: list[str]
    beta: np.ndarray
    optimal: np.ndarray
    objective: np.ndarray
    threshold: float

    @property
    def explained(self) -> bool:
        """Whether some feature explains the push (beta-hat at or above the threshold)."""
        return bool((self.beta >= self.threshold).any())


def beta_hat(push: np.ndarray, optimal: np.ndarray) -> np.ndarray:
    """k ||u*||^2 / (2 | ||u_H||^2 - ||u*||^2 |) per row of ``optimal`` (K, J); infinite when they tie."""
    k = len(optimal)
    star = (optimal * optimal).sum(1)
    gap = 2.0 * np.abs(float(push @ push) - star)
    with np.errstate(divide="ignore", invalid="ignore"):
        beta: np.ndarray = np.where(gap > 0, k * star / np.where(gap > 0, gap, 1.0), np.inf)
    return beta


def _residuals(sums: FeatureSums, waypoints: torch.Tensor, row: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Phi_i(tau(u_i)) for each feature i and its own push u_i (K, J) -> (K,)."""
    return torch.diagonal(sums(deform(waypoints, row.unsqueeze(0), u.unsqueeze(0))[0]))


def _levenberg_marquardt(
    sums: FeatureSums,
    waypoints: torch.Tensor,
    row: torch.Tensor,
    start: torch.Tensor,
    target: torch.Tensor,
    lam: float,
    iterations: int,
) -> torch.Tensor:
    """Minimise ||u_i||^2 + lam r_i(u_i)^2 for all features at once; the Gauss-Newton system
    ((1 + mu) I + lam J J^T) d = -(u + lam r J) is solved in closed form (Sherman-Morrison)."""

    def evaluate(u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        u = u.detach().requires_grad_(True)
        with torch.enable_grad():
            r = _residuals(sums, waypoints, row, u) - target
            (jac,) = torch.autograd.grad(r.sum(), u)
        r = r.detach()
        return (u.detach() ** 2).sum(1) + lam * r * r, r, jac

    u = start.clone()
    f, r, jac = evaluate(u)
    mu = torch.full_like(f, 1e-3)
    for _ in range(iterations):
        v = u + lam * r.unsqueeze(1) * jac
        a = (1.0 + mu).unsqueeze(1)
        jv, jj = (jac * v).sum(1, keepdim=True), (jac * jac).sum(1, keepdim=True)
        step = -(v - lam * jac * jv / (a + lam * jj)) / a
        f_new, r_new, jac_new = evaluate(u + step)
        better = f_new < f
        keep = better.unsqueeze(1)
        u = torch.where(keep, u + step, u)
        decrease = torch.where(better, f - f_new, torch.zeros_like(f))
        f, r, jac = torch.where(better, f_new, f), torch.where(better, r_new, r), torch.where(keep, jac_new, jac)
        mu = torch.where(better, mu / 3.0, mu * 4.0)
        if bool(((decrease <= 1e-13 * (1.0 + f)) & (better | (mu > 1e10))).all()):
            break
    return u


def _authors_lbfgsb(
    sums: FeatureSums,
    waypoints: torch.Tensor,
    row: torch.Tensor,
    start: torch.Tensor,
    target: torch.Tensor,
    lam: float,
) -> torch.Tensor:
    """The authors' call per feature: scipy L-BFGS-B from u_H with ``jac = 2u`` (the penalty's gradient left out)."""
    from scipy.optimize import minimize

    solutions = []
    for i in range(len(target)):

        def objective(x: np.ndarray, i: int = i) -> float:
            u = torch.as_tensor(x, dtype=waypoints.dtype).expand(len(target), -1)
            with torch.no_grad():
                r = float(_residuals(sums, waypoints, row, u)[i] - target[i])
            return float(x @ x) + lam * r * r

        result = minimize(objective, start[i].numpy(), method="L-BFGS-B", jac=lambda x: 2.0 * x)
        solutions.append(result.x)
    return torch.as_tensor(np.asarray(solutions), dtype=waypoints.dtype)


def confidence(
    sums: FeatureSums,
    waypoints: torch.Tensor,
    row: torch.Tensor,
    push: torch.Tensor,
    *,
    lam: float = LAMBDA,
    threshold: float = THRESHOLD,
    gradient: Gradient = Gradient.true,
    iterations: int = 200,
) -> Confidence:
    """beta-hat of each feature for one torque sample ``push`` (J,) deforming ``waypoints`` (N, J) by ``row`` (N,)."""
    if not (lam > 0 and threshold > 0):
        msg = f"lambda {lam} and threshold {threshold} must be positive"
        raise UsageError(msg)
    k = len(sums.names)
    start = push.to(waypoints.dtype).unsqueeze(0).expand(k, -1).clone()
    with torch.no_grad():
        target = _residuals(sums, waypoints, row, start)
    if gradient is Gradient.true:
        optimal = _levenberg_marquardt(sums, waypoints, row, start, target, lam, iterations)
    else:
        optimal = _authors_lbfgsb(sums, waypoints, row, start, target, lam)
    with torch.no_grad():
        r = _residuals(sums, waypoints, row, optimal) - target
    objective = ((optimal**2).sum(1) + lam * r * r).numpy()
    star = optimal.numpy().astype(np.float64)
    return Confidence(list(sums.names), beta_hat(push.numpy().astype(np.float64), star), star, objective, threshold)


def simplex_grid(dimensions: int, divisions: int) -> np.ndarray:
    """(M, k) weights on the simplex with coordinates in multiples of 1 / ``divisions``."""
    if dimensions < 1 or divisions < 1:
        msg = f"a simplex grid needs at least one dimension and one division, got {dimensions}, {divisions}"
        raise UsageError(msg)
    points = [p for p in itertools.product(range(divisions + 1), repeat=dimensions) if sum(p) == divisions]
    grid: np.ndarray = np.asarray(points, dtype=np.float64) / divisions
    return grid


@dataclass
class Belief:
    """Posterior over the (beta, theta) grid (B, T), its marginals, and the posterior means."""

    betas: np.ndarray
    thetas: np.ndarray
    posterior: np.ndarray

    @property
    def beta_marginal(self) -> np.ndarray:
        """P(beta) (B,)."""
        marginal: np.ndarray = self.posterior.sum(1)
        return marginal

    @property
    def theta_marginal(self) -> np.ndarray:
        """P(theta) (T,)."""
        marginal: np.ndarray = self.posterior.sum(0)
        return marginal

    @property
    def beta_mean(self) -> float:
        """E[beta]: the paper's beta-hat from the belief."""
        return float(self.beta_marginal @ self.betas)

    @property
    def theta_mean(self) -> np.ndarray:
        """E[theta] (k,)."""
        mean: np.ndarray = self.theta_marginal @ self.thetas
        return mean


def belief(
    human: np.ndarray,
    samples: np.ndarray,
    thetas: np.ndarray,
    betas: np.ndarray | tuple[float, ...] = BETAS,
    prior: np.ndarray | None = None,
) -> Belief:
    """b'(theta, beta) propto P(tau_H | theta, beta) b(theta, beta) from Phi(tau_H) (k,) and the samples' Phi (M, k)."""
    phi_h = np.asarray(human, dtype=np.float64)
    phi = np.vstack([np.asarray(samples, dtype=np.float64).reshape(-1, len(phi_h)), phi_h])
    beta = np.asarray(betas, dtype=np.float64)
    grid = np.asarray(thetas, dtype=np.float64)
    if grid.ndim != 2 or grid.shape[1] != len(phi_h) or (beta <= 0).any():
        msg = f"thetas of shape {grid.shape} do not fit {len(phi_h)} features, or a beta is not positive"
        raise UsageError(msg)
    start = np.full((len(beta), len(grid)), 1.0 / (len(beta) * len(grid))) if prior is None else np.asarray(prior)
    if start.shape != (len(beta), len(grid)) or (start < 0).any() or start.sum() <= 0:
        msg = f"prior of shape {start.shape}: expected non-negative weights of shape ({len(beta)}, {len(grid)})"
        raise UsageError(msg)
    rewards = -beta[:, None, None] * (grid @ phi.T)[None]  # (B, T, M + 1), the last column tau_H
    top = rewards.max(2, keepdims=True)
    log_partition = top[..., 0] + np.log(np.exp(rewards - top).sum(2))
    log_posterior = rewards[..., -1] - log_partition + np.log(np.maximum(start, 1e-300))
    posterior = np.exp(log_posterior - log_posterior.max()) * (start > 0)
    return Belief(beta, grid, posterior / posterior.sum())
