"""A reward made into the differentiable cost the planner is handed: cost(s) = sum_k theta_k phi_k(s) / range_k.

:class:`RewardCost` holds a reward's state terms (:mod:`ferlctl.reward.state_terms`; an IRL network,
:mod:`ferlctl.reward.irl_network`, is one more state term) and its weights. ``efficiency`` is a path
term: it is not a function of one state, so the cost carries its coefficient for the planner and the
scorer to apply. The cost is built once; :meth:`RewardCost.update` takes new weights (and terms added at
the end) without rebuilding or reloading what it holds, as ``correct`` does push after push.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import torch

from ferlctl.errors import UsageError
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.optimizer import Planner
from ferlctl.reward.irl_network import IrlCost, load_irl
from ferlctl.reward.state_terms import TermFeatures, ground_truth_term, learned_term
from ferlctl.reward.terms import EFFICIENCY, LEARNED_KINDS

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from ferlctl.kinematics.layout import StateLayout
    from ferlctl.planning.problem import Problem
    from ferlctl.reward.state_terms import StateFunction
    from ferlctl.reward.terms import Reward, Term
    from ferlctl.scene import Objects


class RewardCost(torch.nn.Module):
    """The terms of a reward on the raw states of one layout, differentiable in the states.

    ``features(s)`` is (B, K) of phi_k(s) / range_k in ``state_names`` order; ``forward(s)`` is
    ``features(s) @ state_weights``. ``path_weights`` holds theta / range of efficiency terms
    (``path_names``), applied to squared joint steps by the planner and the scorer; ``path_scales``
    their 1 / range. ``names`` is every term in the reward's order, ``terms`` the terms with their weights.

    A grouped cost (``members`` = G) holds G rewards of one shape, so G independent runs (seeds) plan in
    one batch: ``member_weights`` (G, K) gives each member its own theta, and a given module with
    ``grouped = True`` is called as ``module(states, groups)`` with each state's member index.
    """

    def __init__(
        self,
        reward: Reward,
        layout: StateLayout,
        *,
        dtype: torch.dtype = torch.float32,
        modules: Mapping[str, torch.nn.Module] | None = None,
        members: int | None = None,
    ) -> None:
        super().__init__()
        self.layout = layout
        self.members = members
        self.dtype = dtype
        self._given = dict(modules or {})
        #: The reward's terms the cost holds, with their current weights.
        self.terms: tuple[Term, ...] = ()
        self.names: list[str] = []
        self.state_names: list[str] = []
        self.path_names: list[str] = []
        #: Which state terms are learned (the authors' planner takes |sum of their costs| per segment).
        self.learned_mask: list[bool] = []
        self.state_features = TermFeatures(dtype)
        self.state_weights: torch.Tensor
        self.path_weights: torch.Tensor
        self.path_scales: torch.Tensor
        self.member_weights: torch.Tensor
        for term in reward.terms:
            self._add(term)
        self._set_weights(reward.terms)
        self.register_buffer("member_weights", self.state_weights.repeat(members or 0, 1))

    def _add(self, term: Term) -> None:
        self.names.append(term.name)
        if term.kind == EFFICIENCY:
            self.path_names.append(term.name)
            return
        self.state_names.append(term.name)
        self.learned_mask.append(term.kind in LEARNED_KINDS)
        self.state_features.append(self._term_function(term), term.range)

    def _term_function(self, term: Term) -> StateFunction:
        if term.kind == "ground_truth":
            return ground_truth_term(term, self.layout)
        if term.name in self._given:
            return self._given[term.name]
        if term.kind == "irl":
            assert term.path is not None
            return IrlCost(load_irl(term.path), self.layout, dtype=self.dtype)
        return learned_term(term, self.layout, self.dtype)

    def _set_weights(self, terms: Sequence[Term]) -> None:
        self.terms = tuple(terms)
        state = [t for t in terms if t.kind != EFFICIENCY]
        path = [t for t in terms if t.kind == EFFICIENCY]
        self.register_buffer("state_weights", torch.tensor([t.weight for t in state], dtype=self.dtype))
        self.register_buffer("path_weights", torch.tensor([t.weight / t.range for t in path], dtype=self.dtype))
        self.register_buffer("path_scales", torch.tensor([1.0 / t.range for t in path], dtype=self.dtype))

    def update(self, reward: Reward) -> None:
        """Take ``reward``'s weights: its terms are this cost's, in order, then any new ones, which are built
        (only they are loaded). The planners holding this cost plan under the new weights from then on."""
        held = len(self.terms)
        if self.members is not None or [_unweighted(t) for t in reward.terms[:held]] != list(
            map(_unweighted, self.terms)
        ):
            msg = "a cost takes the weights of a reward of its own terms, in order, plus new ones at the end"
            raise UsageError(msg, parameter="reward")
        for term in reward.terms[held:]:
            self._add(term)
        self._set_weights(reward.terms)

    def features(self, states: torch.Tensor, groups: torch.Tensor | None = None) -> torch.Tensor:
        """(B, K) range-normalised state features (``groups``: each state's member of a grouped cost)."""
        features: torch.Tensor = self.state_features(states, groups)
        return features

    def weights(self, groups: torch.Tensor | None = None) -> torch.Tensor:
        """theta (K,), or each problem's member theta (P, K) for member indices ``groups`` (P,)."""
        if groups is None:
            return self.state_weights
        if self.members is None:
            raise UsageError("member indices given to a reward that is not grouped", parameter="groups")
        return self.member_weights[groups]

    def forward(self, states: torch.Tensor, groups: torch.Tensor | None = None) -> torch.Tensor:
        """(B,) per-state cost sum_k theta_k phi_k(s) / range_k (efficiency terms excluded)."""
        if groups is None:
            return self.features(states) @ self.state_weights
        return (self.features(states, groups) * self.weights(groups)).sum(1)


def _unweighted(term: Term) -> Term:
    return dataclasses.replace(term, weight=0.0)


def build_cost(
    reward: Reward,
    layout: StateLayout,
    *,
    dtype: torch.dtype = torch.float32,
    modules: Mapping[str, torch.nn.Module] | None = None,
    members: int | None = None,
) -> RewardCost:
    """A reward's differentiable per-state cost on raw states of ``layout`` (checks objects and columns);
    ``modules`` gives in-memory state modules (states (B, D) -> (B,)) by term name, e.g. a network in training;
    ``members`` makes it a grouped cost of that many runs (see :class:`RewardCost`)."""
    return RewardCost(reward, layout, dtype=dtype, modules=modules, members=members)


def scene_layout(model: RobotModel, objects: Objects) -> StateLayout:
    """The raw-state layout of a robot in a scene (what a planner in that scene builds its states in)."""
    return RawStateBuilder(model, list(objects)).layout


def reward_planner(
    reward: Reward,
    objects: Objects,
    *,
    model: RobotModel | None = None,
    problem: Problem | None = None,
    dtype: torch.dtype = torch.float32,
    modules: Mapping[str, torch.nn.Module] | None = None,
    members: int | None = None,
) -> Planner[RewardCost]:
    """A planner in a scene handed the reward's cost, built on the scene's raw-state layout (see
    :func:`build_cost` for ``modules`` and ``members``); its cost is ``planner.cost``."""
    model = model or RobotModel.load(None, None)
    cost = build_cost(reward, scene_layout(model, objects), dtype=dtype, modules=modules, members=members)
    return Planner(cost, objects, model=model, problem=problem, dtype=dtype)
