"""Reward artefacts (REWARD.json): weighted, range-normalised features and the per-state cost they define.

cost(s) = sum_k theta_k phi_k(s) / range_k and reward = -cost. A term's feature is a ground-truth task
feature by name (divided by the authors' range, e.g. laptop 0.3), a FEATURE_DIR, or an ensemble folder
of ``seed-*/`` FEATURE_DIRs whose normalised outputs are averaged (learned features are in [0, 1], range
1), or an IRL folder (``irl.json`` + safetensors, :mod:`ferlctl.reward.irl`): a deep MaxEnt IRL cost
network, unnormalised as the authors plan with it. ``efficiency`` is a path term, sum ||q_t - q_{t-1}||^2 / 0.22
over consecutive configurations: it
is not a function of one state, so :class:`RewardCost` carries its coefficient for the planner and the
scorer to apply. See schemas/reward.schema.json.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from ferlctl.artefacts import provenance, read_json, write_json
from ferlctl.errors import ArtefactError, FerlError, UsageError
from ferlctl.features.network import forward_raw
from ferlctl.features.store import ensemble_members, is_feature_dir, load_feature
from ferlctl.groundtruth import BUILTIN, ENTRY_POINT_GROUP, resolve
from ferlctl.kinematics.layout import StateLayout

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, Sequence

    from ferlctl.features.store import LoadedFeature
    from ferlctl.kinematics.layout import ColumnPicker

REWARD_SCHEMA = "ferlctl.reward"
REWARD_FILE = "REWARD.json"
EFFICIENCY = "efficiency"
#: The authors' normalising ranges (``FEAT_RANGE`` in their config), under ferlctl's feature names.
AUTHORS_RANGES = {
    "table": 0.98,
    "coffee": 1.0,
    "laptop": 0.3,
    "human": 0.3,
    EFFICIENCY: 0.22,
    "proxemics": 0.3,
    "between_objects": 0.2,
}
LEARNED_RANGE = 1.0
KINDS = ("ground_truth", "efficiency", "feature", "ensemble", "irl")
#: Kinds whose feature is a folder (``path``).
FOLDER_KINDS = ("feature", "ensemble", "irl")
#: Objects each built-in ground truth reads; ``between_objects`` takes object1/object2 or the first two.
_NEEDS_OBJECTS: dict[str, tuple[str, ...]] = {"laptop": ("laptop",), "human": ("human",), "proxemics": ("human",)}


@dataclass(frozen=True)
class Term:
    """One weighted feature: ``feature`` is a ground-truth name (or ``efficiency``); ``path`` a feature folder."""

    name: str
    kind: str
    weight: float
    range: float
    feature: str | None = None
    path: Path | None = None

    def describe(self) -> str:
        """The feature in one phrase, for listings."""
        if self.kind == "ground_truth":
            return f"ground truth {self.feature}"
        if self.kind == EFFICIENCY:
            return "efficiency (sum of squared joint steps)"
        if self.kind == "irl":
            return f"deep MaxEnt IRL cost {self.path}"
        return f"{'ensemble' if self.kind == 'ensemble' else 'feature'} {self.path}"


@dataclass(frozen=True)
class Reward:
    """The terms of a reward (names unique) and the provenance REWARD.json records."""

    terms: tuple[Term, ...]
    provenance: dict[str, Any]

    def weights(self) -> dict[str, float]:
        """Term name -> theta."""
        return {t.name: t.weight for t in self.terms}


def _finite_weight(weight: float, where: str) -> float:
    try:
        value = float(weight)
    except (TypeError, ValueError):
        msg = f"{where}: weight {weight!r} is not a number"
        raise UsageError(msg) from None
    if not math.isfinite(value):
        msg = f"{where}: weight {value} is not finite"
        raise UsageError(msg)
    return value


def _positive_range(value: float, where: str) -> float:
    if not (math.isfinite(value) and value > 0):
        msg = f"{where}: range {value} must be finite and positive"
        raise UsageError(msg)
    return float(value)


def _folder_kind(folder: Path, where: str) -> str:
    from ferlctl.reward.irl import is_irl_dir

    if is_feature_dir(folder):
        return "feature"
    if ensemble_members(folder):
        return "ensemble"
    if is_irl_dir(folder):
        return "irl"
    msg = (
        f"{where}: {folder} is neither a FEATURE_DIR (feature.json), an ensemble folder (seed-*/feature.json) "
        "nor an IRL folder (irl.json)"
    )
    raise ArtefactError(msg)


def _is_ground_truth(name: str) -> bool:
    if name in BUILTIN or ":" in name:
        return True
    from importlib.metadata import entry_points

    return name in {e.name for e in entry_points(group=ENTRY_POINT_GROUP)}


def make_term(feature: str, weight: float, *, name: str | None = None, range_: float | None = None) -> Term:
    """A term from what a user names: an existing folder (a FEATURE_DIR or an ensemble), ``efficiency``,
    or a ground-truth feature (built in, registered, or ``module:function``); an existing folder wins."""
    where = f"reward term {name or feature!r}"
    value = _finite_weight(weight, where)
    folder = Path(feature)
    if folder.is_dir():
        kind = _folder_kind(folder, where)
        rng = _positive_range(LEARNED_RANGE if range_ is None else range_, where)
        return Term(name or folder.resolve().name, kind, value, rng, path=folder)
    if feature == EFFICIENCY:
        rng = _positive_range(AUTHORS_RANGES[EFFICIENCY] if range_ is None else range_, where)
        return Term(name or EFFICIENCY, EFFICIENCY, value, rng, feature=EFFICIENCY)
    if not _is_ground_truth(feature):
        msg = (
            f"{where}: {feature!r} is no feature folder, not 'efficiency' and no ground-truth feature "
            f"(built in: {', '.join(BUILTIN)}; or module.path:function)"
        )
        raise UsageError(msg)
    _ground_truth(feature, where)
    rng = _positive_range(AUTHORS_RANGES.get(feature, 1.0) if range_ is None else range_, where)
    return Term(name or feature, "ground_truth", value, rng, feature=feature)


def _ground_truth(name: str, where: str) -> Callable[[torch.Tensor, StateLayout], torch.Tensor]:
    try:
        return resolve(name)
    except FerlError as err:
        msg = f"{where}: ground truth {name!r} cannot be loaded ({err})"
        raise UsageError(msg) from None


def make_reward(terms: Sequence[Term], parameters: dict[str, Any] | None = None) -> Reward:
    """A reward of distinct term names, with provenance hashing every feature folder it reads."""
    if not terms:
        msg = "a reward needs at least one term"
        raise UsageError(msg)
    seen: set[str] = set()
    for term in terms:
        if term.name in seen:
            msg = f"reward term name {term.name!r} is used twice; name terms apart"
            raise UsageError(msg)
        seen.add(term.name)
    inputs = [t.path for t in terms if t.path is not None]
    record = {"terms": [_term_json(t, None) for t in terms], **(parameters or {})}
    return Reward(tuple(terms), provenance("reward", inputs, record))


def _term_json(term: Term, base: Path | None) -> dict[str, Any]:
    doc: dict[str, Any] = {"name": term.name, "kind": term.kind, "weight": term.weight, "range": term.range}
    if term.path is not None:
        path = term.path if base is None else Path(os.path.relpath(term.path.resolve(), base.resolve()))
        doc["path"] = path.as_posix()
    else:
        doc["feature"] = term.feature
    return doc


def reward_document(reward: Reward, base: Path) -> dict[str, Any]:
    """The REWARD.json document; feature folders are stored relative to ``base`` (the file's folder)."""
    return {
        "schema": REWARD_SCHEMA,
        "schema_version": 1,
        "cost": "sum_k weight_k * phi_k(s) / range_k; reward = -cost",
        "terms": [_term_json(t, base) for t in reward.terms],
        "provenance": reward.provenance,
    }


def write_reward(path: Path, reward: Reward) -> None:
    """Write REWARD.json atomically."""
    write_json(path, reward_document(reward, Path(path).parent))


def write_rewards(output: Path, rewards: Mapping[int, Reward]) -> None:
    """One seed's reward as the file ``output``; several as ``output/seed-<s>/REWARD.json``, atomically."""
    from ferlctl.artefacts import atomic_directory

    if len(rewards) == 1:
        write_reward(output, next(iter(rewards.values())))
        return
    with atomic_directory(output) as tmp:  # a sibling of output: relative feature paths stay right
        for seed, reward in rewards.items():
            (tmp / f"seed-{seed}").mkdir()
            write_reward(tmp / f"seed-{seed}" / REWARD_FILE, reward)


def seed_members(path: Path) -> list[Path]:
    """The ``seed-<s>/`` folders of a folder of runs, by seed (empty if ``path`` holds none)."""

    def by_seed(member: Path) -> tuple[int, str]:
        suffix = member.name[len("seed-") :]
        return (int(suffix), "") if suffix.isdigit() else (1 << 30, suffix)

    return sorted((p for p in Path(path).glob("seed-*") if (p / REWARD_FILE).is_file()), key=by_seed)


def reward_files(path: Path) -> list[Path]:
    """The REWARD.json files a path names: the file itself, a REWARD_DIR's, or every seed's of a folder of runs."""
    path = Path(path)
    if path.is_dir():
        if (path / REWARD_FILE).is_file():
            return [path / REWARD_FILE]
        members = seed_members(path)
        if not members:
            msg = f"{path}: neither a REWARD_DIR nor a folder of seed-<s>/ rewards"
            raise ArtefactError(msg)
        return [m / REWARD_FILE for m in members]
    return [path]


def read_reward(path: Path) -> Reward:
    """Read and validate REWARD.json; relative feature folders resolve against the file's folder."""
    path = Path(path)
    doc = read_json(path, "reward file")
    if doc.get("schema") != REWARD_SCHEMA:
        msg = f"{path}: not a ferlctl reward (schema {doc.get('schema')!r})"
        raise ArtefactError(msg)
    raw_terms = doc.get("terms")
    if not isinstance(raw_terms, list) or not raw_terms:
        msg = f"{path}: 'terms' must be a non-empty list"
        raise ArtefactError(msg)
    terms = [_read_term(raw, path, i) for i, raw in enumerate(raw_terms)]
    names = [t.name for t in terms]
    duplicate = next((n for n in names if names.count(n) > 1), None)
    if duplicate is not None:
        msg = f"{path}: term name {duplicate!r} is used twice"
        raise ArtefactError(msg)
    record = doc.get("provenance")
    return Reward(tuple(terms), record if isinstance(record, dict) else {})


def _read_term(raw: Any, path: Path, index: int) -> Term:
    where = f"{path}: term {index}"
    if not isinstance(raw, dict) or raw.get("kind") not in KINDS or not isinstance(raw.get("name"), str):
        msg = f"{where}: needs a string 'name' and a 'kind' of {', '.join(KINDS)}"
        raise ArtefactError(msg)
    where = f"{path}: term {raw['name']!r}"
    numbers = {}
    for key in ("weight", "range"):
        value = raw.get(key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            msg = f"{where}: {key} {value!r} is not a finite number"
            raise ArtefactError(msg)
        numbers[key] = float(value)
    if numbers["range"] <= 0:
        msg = f"{where}: range {numbers['range']} must be positive"
        raise ArtefactError(msg)
    kind = raw["kind"]
    if kind in FOLDER_KINDS:
        if not isinstance(raw.get("path"), str):
            msg = f"{where}: a {kind} term needs a 'path'"
            raise ArtefactError(msg)
        folder = Path(raw["path"])
        folder = folder if folder.is_absolute() else path.parent / folder
        if not folder.is_dir():
            msg = f"{where}: feature folder {folder} does not exist"
            raise ArtefactError(msg)
        if _folder_kind(folder, where) != kind:
            msg = f"{where}: {folder} is not {_FOLDER_NAMES[kind]}"
            raise ArtefactError(msg)
        return Term(raw["name"], kind, numbers["weight"], numbers["range"], path=folder)
    feature = raw.get("feature")
    if not isinstance(feature, str) or (kind == EFFICIENCY) != (feature == EFFICIENCY):
        msg = f"{where}: a {kind} term needs a 'feature' name"
        raise ArtefactError(msg)
    return Term(raw["name"], kind, numbers["weight"], numbers["range"], feature=feature)


_FOLDER_NAMES = {"feature": "a FEATURE_DIR", "ensemble": "an ensemble folder", "irl": "an IRL folder"}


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


class RewardCost(torch.nn.Module):
    """The state terms of a reward on the raw states of one layout, differentiable in the states.

    ``features(s)`` is (B, K) of phi_k(s) / range_k in ``state_names`` order; ``forward(s)`` is
    ``features(s) @ state_weights``. ``path_weights`` holds theta / range of efficiency terms
    (``path_names``), applied to squared joint steps by the planner and the scorer.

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
        self._given = dict(modules or {})
        state = [t for t in reward.terms if t.kind != EFFICIENCY]
        path = [t for t in reward.terms if t.kind == EFFICIENCY]
        self.state_names = [t.name for t in state]
        self.path_names = [t.name for t in path]
        self.state_weights: torch.Tensor
        self.path_weights: torch.Tensor
        self.scales: torch.Tensor
        self.register_buffer("state_weights", torch.tensor([t.weight for t in state], dtype=dtype))
        self.register_buffer("path_weights", torch.tensor([t.weight / t.range for t in path], dtype=dtype))
        self.register_buffer("scales", torch.tensor([1.0 / t.range for t in state], dtype=dtype))
        self.member_weights: torch.Tensor
        self.register_buffer("member_weights", self.state_weights.repeat(members or 0, 1))
        #: Which state terms are learned (the authors' planner takes |sum of their costs| per segment).
        self.learned_mask = [t.kind in ("feature", "ensemble") for t in state]
        self._functions: list[Callable[[torch.Tensor], torch.Tensor]] = []
        self.learned = torch.nn.ModuleList()
        for term in state:
            self._functions.append(self._term_function(term, dtype))

    def _term_function(self, term: Term, dtype: torch.dtype) -> Callable[[torch.Tensor], torch.Tensor]:
        where = f"reward term {term.name!r}"
        if term.kind == "ground_truth":
            assert term.feature is not None
            self._check_objects(term.feature, where)
            function = _ground_truth(term.feature, where)
            layout = self.layout
            return lambda states: function(states, layout)
        if term.name in self._given or term.kind == "irl":
            module = self._given[term.name] if term.name in self._given else self._irl(term, dtype)
            self.learned.append(module)
            return module
        assert term.path is not None
        paths = [term.path] if term.kind == "feature" else ensemble_members(term.path)
        members = [load_feature(p) for p in paths]
        shapes: dict[str, list[LoadedFeature]] = {}  # members that read the same columns with one architecture
        for member in members:
            shapes.setdefault(json.dumps([member.columns, member.document["architecture"]]), []).append(member)
        parts = [self._learned_part(group, term, where, dtype) for group in shapes.values()]
        module = parts[0] if len(parts) == 1 else _MixedEnsemble(parts, [len(g) for g in shapes.values()], dtype)
        self.learned.append(module)
        return module

    def _learned_part(self, members: list[LoadedFeature], term: Term, where: str, dtype: torch.dtype) -> _LearnedTerm:
        """Members sharing columns and architecture, batched; refused if the scene's states lack their columns."""
        columns = members[0].columns
        missing = self.layout.missing(columns)
        if missing:
            derived = StateLayout.from_json(members[0].document["layout"]).derived_sources  # the feature's own layout
            stored = [s for c in missing for s in derived.get(c, (c,))]
            objects = sorted({c.rsplit(".", 1)[0] for c in stored} - set(self.layout.frames))
            what = f"object(s) {', '.join(objects)}" if objects else f"column(s) {', '.join(missing[:3])}"
            msg = (
                f"{where} ({term.path}) needs {what}, which the scene's raw state lacks "
                f"(objects: {', '.join(self.layout.objects) or 'none'})"
            )
            raise ArtefactError(msg)
        return _LearnedTerm(members, self.layout.picker(columns), dtype)

    def _irl(self, term: Term, dtype: torch.dtype) -> torch.nn.Module:
        from ferlctl.reward.irl import IrlCost, load_irl

        assert term.path is not None
        return IrlCost(load_irl(term.path), self.layout, dtype=dtype)

    def _check_objects(self, feature: str, where: str) -> None:
        have = self.layout.objects
        needed = _NEEDS_OBJECTS.get(feature, ())
        missing = [o for o in needed if o not in have]
        if feature == "between_objects" and len(have) < 2:
            missing = ["two objects (object1, object2)"]
        if missing:
            msg = f"{where} needs {', '.join(missing)}, which the scene lacks (objects: {', '.join(have) or 'none'})"
            raise ArtefactError(msg)
        if feature not in BUILTIN:  # a user's function: try it on one state of this layout
            probe = torch.zeros(1, len(self.layout.columns), dtype=torch.float64)
            try:
                _ground_truth(feature, where)(probe, self.layout)
            except FerlError as err:
                msg = f"{where}: ground truth {feature!r} cannot run on the scene's states ({err})"
                raise ArtefactError(msg) from None

    def features(self, states: torch.Tensor, groups: torch.Tensor | None = None) -> torch.Tensor:
        """(B, K) range-normalised state features (``groups``: each state's member of a grouped cost)."""
        if not self._functions:
            return states.new_zeros(states.shape[0], 0)
        values = torch.stack([self._call(f, states, groups) for f in self._functions], 1)
        return values.to(self.scales.dtype) * self.scales

    def _call(
        self, function: Callable[..., torch.Tensor], states: torch.Tensor, groups: torch.Tensor | None
    ) -> torch.Tensor:
        if not getattr(function, "grouped", False):
            return function(states)
        if groups is None:
            raise UsageError("a grouped reward term needs each state's member index", parameter="groups")
        return function(states, groups)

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
