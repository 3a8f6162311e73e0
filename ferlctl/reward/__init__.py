"""Reward artefacts (REWARD.json terms and their differentiable cost); corrections and IRL to come."""

from __future__ import annotations

from ferlctl._lazy import lazy

__all__ = ["Reward", "RewardCost", "Term", "build_cost", "make_reward", "make_term", "read_reward", "write_reward"]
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
    },
)
