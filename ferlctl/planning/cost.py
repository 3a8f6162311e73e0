"""What the planner optimises: a differentiable cost of raw states, handed to it (it builds none itself).

The authors' objective weighs per-state features segment by segment (the learned ones' part as its
absolute value) and adds path terms on squared joint steps, so a cost shows the planner its features,
their weights and its path weights rather than only a total. A grouped cost holds several members
(e.g. one IRL network per seed) planned in one batch, each state costed by its own member.
:class:`ferlctl.reward.cost.RewardCost` is the implementation a REWARD.json turns into.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import torch

    from ferlctl.kinematics.layout import StateLayout


class PlanningCost(Protocol):
    """A differentiable cost of raw states of one layout, as the planner and the scorer read it."""

    @property
    def layout(self) -> StateLayout:
        """The raw-state layout the cost reads (the planner builds its states in it)."""
        ...

    @property
    def names(self) -> list[str]:
        """Every term, in the order scores are reported."""
        ...

    @property
    def state_names(self) -> list[str]:
        """The per-state terms, in the order of :meth:`features`' columns."""
        ...

    @property
    def path_names(self) -> list[str]:
        """The path terms (on squared joint steps), in the order of ``path_weights``."""
        ...

    @property
    def learned_mask(self) -> list[bool]:
        """Per state term, whether it enters a segment's cost as the absolute value of the learned terms' sum."""
        ...

    @property
    def members(self) -> int | None:
        """How many members a grouped cost holds (None: not grouped)."""
        ...

    @property
    def state_weights(self) -> torch.Tensor:
        """(S,) weights of the state terms."""
        ...

    @property
    def path_weights(self) -> torch.Tensor:
        """(P,) weights of the path terms on sum ||q_t - q_{t-1}||^2."""
        ...

    def features(self, states: torch.Tensor, groups: torch.Tensor | None = None) -> torch.Tensor:
        """(B, S) state features of raw states (B, D); ``groups`` (B,): each state's member of a grouped cost."""
        ...

    def weights(self, groups: torch.Tensor | None = None) -> torch.Tensor:
        """The state weights (S,), or each problem's member weights (P, S) for member indices ``groups`` (P,)."""
        ...
