"""Reward artefacts (REWARD.json terms, their differentiable cost) and learning from corrections; IRL to come."""

from __future__ import annotations

from ferlctl._lazy import lazy

__all__ = [
    "Belief",
    "Confidence",
    "CorrectOptions",
    "Deformation",
    "FeatureSums",
    "Gradient",
    "Reward",
    "RewardCost",
    "Rule",
    "Step",
    "Term",
    "belief",
    "build_cost",
    "confidence",
    "correct",
    "correct_recording",
    "expand",
    "make_reward",
    "make_term",
    "read_reward",
    "simplex_grid",
    "update_weights",
    "write_reward",
]
__getattr__ = lazy(
    __name__,
    {
        "Reward": "terms",
        "RewardCost": "terms",
        "Term": "terms",
        "build_cost": "terms",
        "make_reward": "terms",
        "make_term": "terms",
        "read_reward": "terms",
        "write_reward": "terms",
        "CorrectOptions": "correct",
        "Step": "correct",
        "correct": "correct",
        "correct_recording": "correct",
        "expand": "correct",
        "Rule": "corrections",
        "Deformation": "corrections",
        "FeatureSums": "corrections",
        "update_weights": "corrections",
        "Confidence": "confidence",
        "Gradient": "confidence",
        "Belief": "confidence",
        "belief": "confidence",
        "confidence": "confidence",
        "simplex_grid": "confidence",
    },
)
