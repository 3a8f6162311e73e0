"""What a correction step produced: per push, the update (:class:`Step`) and the belief beside beta-hat.

Plain records that :mod:`ferlctl.reward.correct` and :mod:`ferlctl.reward.beliefs` fill and the pages
render; they sit apart from both so that neither imports the other for them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from ferlctl.planning.optimizer import PlanResult
    from ferlctl.reward.confidence import Belief, Confidence
    from ferlctl.reward.terms import Reward


@dataclass
class PushBelief:
    """The belief after one push over the features ``names`` (the reward's state terms) and beta-hat beside it."""

    names: list[str]
    belief: Belief
    beta_hat: np.ndarray  # per feature, reward term order restricted to ``names``
    threshold: float
    human: np.ndarray  # Phi(tau_H) (k,)
    samples: np.ndarray  # Phi of the samples (T + 1, k): the plans of the grid, then the executed plan
    scale: float

    @property
    def explained(self) -> bool:
        """The belief's verdict: E[beta] at or above the threshold."""
        return self.belief.beta_mean >= self.threshold

    def document(self) -> dict[str, Any]:
        """The JSON form of the comparison."""
        b = self.belief
        return {
            "features": self.names,
            "beta_hat": dict(zip(self.names, map(float, self.beta_hat), strict=True)),
            "beta_hat_explained": bool((self.beta_hat >= self.threshold).any()),
            "belief_explained": self.explained,
            "threshold": self.threshold,
            "betas": b.betas.tolist(),
            "beta_marginal": b.beta_marginal.tolist(),
            "beta_mean": b.beta_mean,
            "beta_map": float(b.betas[int(b.beta_marginal.argmax())]),
            "thetas": b.thetas.tolist(),
            "theta_marginal": b.theta_marginal.tolist(),
            "theta_mean": dict(zip(self.names, map(float, b.theta_mean), strict=True)),
            "samples": len(self.samples),
            "sample_scale": self.scale,
            "phi_human": dict(zip(self.names, map(float, self.human), strict=True)),
        }


@dataclass
class Step:
    """What one push did: weights before/after, dPhi per sample (S, K), beta-hat, the trajectories, and with a
    ground truth the person's cost of the executed and the replanned trajectory twice: as the authors'
    ``featurize`` sum (``ground_truth_*``, the statistic the update uses) and as the planning objective the
    robot would minimise under the person's reward (``objective_*``: efficiency and segment-weighted features)."""

    reward: Reward
    before: dict[str, float]
    after: dict[str, float]
    names: list[str]
    change: np.ndarray
    confidence: Confidence
    expanded: str | None
    executed: np.ndarray
    replanned: PlanResult
    ground_truth_before: float | None
    ground_truth_after: float | None
    objective_before: float | None
    objective_after: float | None
    beliefs: list[PushBelief] = field(default_factory=list)  # the robot's features, then after an expansion

    @property
    def explained(self) -> bool:
        """Whether the features before any expansion explained the push."""
        return self.confidence.explained
