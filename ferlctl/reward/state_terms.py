"""A reward's state terms as torch functions of raw states: ground truths, learned features and ensembles.

Each term maps raw states (B, D) of one layout to (B,) values; :class:`TermFeatures` stacks them and
divides by the terms' ranges. A learned feature's value is its normalised output (raw - min) / (max - min);
an ensemble's is the mean over its members, batched over members that share columns and architecture.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import TYPE_CHECKING

import torch

from ferlctl.errors import ArtefactError, FerlError, UsageError
from ferlctl.features.network import forward_raw
from ferlctl.features.store import ensemble_members, load_feature
from ferlctl.groundtruth import BUILTIN
from ferlctl.kinematics.layout import StateLayout
from ferlctl.reward.terms import ground_truth_function

if TYPE_CHECKING:
    from collections.abc import Sequence

    from ferlctl.features.store import LoadedFeature
    from ferlctl.kinematics.layout import ColumnPicker
    from ferlctl.reward.terms import Term

#: A state term: raw states (B, D) -> (B,), or with ``grouped = True`` (states, member indices (B,)) -> (B,).
StateFunction = Callable[..., torch.Tensor]
#: Objects each built-in ground truth reads; ``between_objects`` takes object1/object2 or the first two.
_NEEDS_OBJECTS: dict[str, tuple[str, ...]] = {"laptop": ("laptop",), "human": ("human",), "proxemics": ("human",)}


def ground_truth_term(term: Term, layout: StateLayout) -> Callable[[torch.Tensor], torch.Tensor]:
    """A ground-truth term on raw states of ``layout``; refused if the scene lacks the objects it reads."""
    assert term.feature is not None
    where = f"reward term {term.name!r}"
    _check_objects(term.feature, layout, where)
    function = ground_truth_function(term.feature, where)
    return lambda states: function(states, layout)


def _check_objects(feature: str, layout: StateLayout, where: str) -> None:
    have = layout.objects
    needed = _NEEDS_OBJECTS.get(feature, ())
    missing = [o for o in needed if o not in have]
    if feature == "between_objects" and len(have) < 2:
        missing = ["two objects (object1, object2)"]
    if missing:
        msg = f"{where} needs {', '.join(missing)}, which the scene lacks (objects: {', '.join(have) or 'none'})"
        raise ArtefactError(msg)
    if feature not in BUILTIN:  # a user's function: try it on one state of this layout
        probe = torch.zeros(1, len(layout.columns), dtype=torch.float64)
        try:
            ground_truth_function(feature, where)(probe, layout)
        except FerlError as err:
            msg = f"{where}: ground truth {feature!r} cannot run on the scene's states ({err})"
            raise ArtefactError(msg) from None


class _LearnedTerm(torch.nn.Module):
    """A feature or the members of an ensemble that share columns and architecture, batched over members:
    the mean of each member's (raw - min) / (max - min) on the columns it reads."""

    def __init__(self, members: list[LoadedFeature], picker: ColumnPicker, dtype: torch.dtype) -> None:
        super().__init__()
        self.picker = picker  # stored columns, or derived ones (relative:<object>) computed here
        self.minimum: torch.Tensor
        self.span: torch.Tensor
        layers = len(members[0].module.weights)
        stacked = [torch.stack([m.module.weights[i].detach() for m in members]).to(dtype) for i in range(layers)]
        self.params = torch.nn.ParameterList([torch.nn.Parameter(p, requires_grad=False) for p in stacked])
        lows = torch.tensor([float(m.document["normaliser"]["min"]) for m in members], dtype=dtype)
        highs = torch.tensor([float(m.document["normaliser"]["max"]) for m in members], dtype=dtype)
        self.register_buffer("minimum", lows.unsqueeze(1))
        self.register_buffer("span", (highs - lows).unsqueeze(1))

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """(B,) mean normalised value over members."""
        x = self.picker(states)
        raw = forward_raw(list(self.params), x.unsqueeze(0).expand(len(self.minimum), -1, -1))
        return ((raw - self.minimum) / self.span).mean(0)


class _MixedEnsemble(torch.nn.Module):
    """An ensemble whose members read different columns (selection may choose per seed): the mean over all
    members, computed as the member-count-weighted mean of batched parts that share columns."""

    def __init__(self, parts: list[_LearnedTerm], sizes: list[int], dtype: torch.dtype) -> None:
        super().__init__()
        self.parts = torch.nn.ModuleList(parts)
        self.shares: torch.Tensor
        self.register_buffer("shares", torch.tensor(sizes, dtype=dtype) / sum(sizes))

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """(B,) mean normalised value over all members."""
        return self.shares @ torch.stack([part(states) for part in self.parts])


def learned_term(term: Term, layout: StateLayout, dtype: torch.dtype) -> torch.nn.Module:
    """A FEATURE_DIR's or an ensemble folder's term, loaded from disk; refused if the scene lacks its columns."""
    assert term.path is not None
    where = f"reward term {term.name!r}"
    paths = [term.path] if term.kind == "feature" else ensemble_members(term.path)
    members = [load_feature(p) for p in paths]
    shapes: dict[str, list[LoadedFeature]] = {}  # members that read the same columns with one architecture
    for member in members:
        shapes.setdefault(json.dumps([member.columns, member.document["architecture"]]), []).append(member)
    parts = [_learned_part(group, term, layout, where, dtype) for group in shapes.values()]
    return parts[0] if len(parts) == 1 else _MixedEnsemble(parts, [len(g) for g in shapes.values()], dtype)


def _learned_part(
    members: list[LoadedFeature], term: Term, layout: StateLayout, where: str, dtype: torch.dtype
) -> _LearnedTerm:
    """Members sharing columns and architecture, batched; refused if the scene's states lack their columns."""
    columns = members[0].columns
    missing = layout.missing(columns)
    if missing:
        derived = StateLayout.from_json(members[0].document["layout"]).derived_sources  # the feature's own layout
        stored = [s for c in missing for s in derived.get(c, (c,))]
        objects = sorted({c.rsplit(".", 1)[0] for c in stored} - set(layout.frames))
        what = f"object(s) {', '.join(objects)}" if objects else f"column(s) {', '.join(missing[:3])}"
        msg = (
            f"{where} ({term.path}) needs {what}, which the scene's raw state lacks "
            f"(objects: {', '.join(layout.objects) or 'none'})"
        )
        raise ArtefactError(msg)
    return _LearnedTerm(members, layout.picker(columns), dtype)


class TermFeatures(torch.nn.Module):
    """State terms stacked: raw states (B, D) -> (B, K) of phi_k(s) / range_k; the modules among the terms
    are submodules (they move and train with it). Terms may be appended (a reward expanded by a feature)."""

    def __init__(self, dtype: torch.dtype) -> None:
        super().__init__()
        self.dtype = dtype
        self._functions: list[StateFunction] = []
        self.terms = torch.nn.ModuleList()
        self.scales: torch.Tensor
        self.register_buffer("scales", torch.zeros(0, dtype=dtype))

    def __len__(self) -> int:
        return len(self._functions)

    def append(self, function: StateFunction, range_: float) -> None:
        """Add a term of the given range after the others."""
        if isinstance(function, torch.nn.Module):
            self.terms.append(function)
        self._functions.append(function)
        self.scales = torch.cat([self.scales, torch.tensor([1.0 / range_], dtype=self.dtype)])

    def forward(self, states: torch.Tensor, groups: torch.Tensor | None = None) -> torch.Tensor:
        """(B, K) range-normalised state features (``groups``: each state's member of a grouped term)."""
        if not self._functions:
            return states.new_zeros(states.shape[0], 0)
        values = torch.stack([_call(f, states, groups) for f in self._functions], 1)
        return values.to(self.scales.dtype) * self.scales


def _call(function: StateFunction, states: torch.Tensor, groups: torch.Tensor | None) -> torch.Tensor:
    if not getattr(function, "grouped", False):
        return function(states)
    if groups is None:
        raise UsageError("a grouped reward term needs each state's member index", parameter="groups")
    return function(states, groups)


def term_features(functions: Sequence[StateFunction], ranges: Sequence[float], dtype: torch.dtype) -> TermFeatures:
    """The stacked features of state terms with their ranges."""
    features = TermFeatures(dtype)
    for function, range_ in zip(functions, ranges, strict=True):
        features.append(function, range_)
    return features
