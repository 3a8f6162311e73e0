"""The reward artefact (REWARD.json): weighted, range-normalised terms, read, checked and written.

cost(s) = sum_k theta_k phi_k(s) / range_k and reward = -cost. A term's feature is a ground-truth task
feature by name (divided by the authors' range, e.g. laptop 0.3), a FEATURE_DIR, or an ensemble folder
of ``seed-*/`` FEATURE_DIRs whose normalised outputs are averaged (learned features are in [0, 1], range
1), or an IRL folder (``irl.json`` + safetensors, :mod:`ferlctl.reward.irl_network`): a deep MaxEnt IRL
cost network, unnormalised as the authors plan with it. ``efficiency`` is a path term, sum
||q_t - q_{t-1}||^2 / 0.22 over consecutive configurations. The differentiable cost a reward defines is
:mod:`ferlctl.reward.cost`'s. See schemas/reward.schema.json.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ferlctl.artefacts import provenance, read_json, write_json
from ferlctl.errors import ArtefactError, FerlError, UsageError
from ferlctl.features.store import FEATURE_FILE, ensemble_members, is_feature_dir
from ferlctl.groundtruth import BUILTIN, ENTRY_POINT_GROUP, resolve

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, Sequence

    import torch

    from ferlctl.kinematics.layout import StateLayout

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
#: Kinds whose feature is learned (the authors' planner takes |sum of their costs| per segment).
LEARNED_KINDS = ("feature", "ensemble")
#: The file that makes a folder an IRL cost (:mod:`ferlctl.reward.irl_network` writes it).
IRL_FILE = "irl.json"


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


def is_irl_dir(path: Path) -> bool:
    """Whether ``path`` is an IRL folder (has irl.json)."""
    return (Path(path) / IRL_FILE).is_file()


def _folder_kind(folder: Path, where: str) -> str:
    """What a term's folder is, its documents validated (a reward names only folders it can be built from)."""
    if is_feature_dir(folder):
        read_json(folder / FEATURE_FILE, "feature.json", "feature")
        return "feature"
    if ensemble_members(folder):
        for member in ensemble_members(folder):
            read_json(member / FEATURE_FILE, "feature.json", "feature")
        return "ensemble"
    if is_irl_dir(folder):
        read_json(folder / IRL_FILE, "IRL cost", "irl")
        return "irl"
    msg = (
        f"{where}: {folder} is neither a FEATURE_DIR (feature.json), an ensemble folder (seed-*/feature.json) "
        "nor an IRL folder (irl.json)"
    )
    raise ArtefactError(msg)


def _is_ground_truth(name: str) -> bool:
    if name in BUILTIN:
        return True
    from importlib.metadata import entry_points

    return name in {e.name for e in entry_points(group=ENTRY_POINT_GROUP)}


def make_term(feature: str, weight: float, *, name: str | None = None, range_: float | None = None) -> Term:
    """A term from what a user names: an existing folder (a FEATURE_DIR or an ensemble), ``efficiency``,
    or a ground-truth feature (built in or a registered entry point); an existing folder wins."""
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
    if ":" in feature:  # a reward is a file others run: it may name registered code, never import a module
        msg = (
            f"{where}: {feature!r} names code to import, and a reward never does: register the function as an "
            f"entry point (group {ENTRY_POINT_GROUP}) and name that"
        )
        raise UsageError(msg)
    if not _is_ground_truth(feature):
        msg = (
            f"{where}: {feature!r} is no feature folder, not 'efficiency' and no ground-truth feature "
            f"(built in: {', '.join(BUILTIN)}; or an entry point of {ENTRY_POINT_GROUP})"
        )
        raise UsageError(msg)
    ground_truth_function(feature, where)
    rng = _positive_range(AUTHORS_RANGES.get(feature, 1.0) if range_ is None else range_, where)
    return Term(name or feature, "ground_truth", value, rng, feature=feature)


def ground_truth_function(name: str, where: str) -> Callable[[torch.Tensor, StateLayout], torch.Tensor]:
    """The ground-truth feature function of a name; a user error naming ``where`` if it cannot be loaded."""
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
    doc = read_json(path, "reward file", "reward")
    if doc.get("schema") != REWARD_SCHEMA:
        msg = f"{path}: not a ferlctl reward (schema {doc.get('schema')!r})"
        raise ArtefactError(msg)
    raw_terms = doc.get("terms")
    if not isinstance(raw_terms, list) or not raw_terms:
        msg = f"{path}: 'terms' must be a non-empty list"
        raise ArtefactError(msg)
    terms = [_read_term(raw, path, i) for i, raw in enumerate(raw_terms)]
    counts = Counter(t.name for t in terms)  # one pass: a reward may hold 10^5 terms
    duplicate = next((t.name for t in terms if counts[t.name] > 1), None)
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
        try:
            found = folder.is_dir()
        except OSError as err:  # a name too long for the file system, a loop of links
            msg = f"{where}: path: not a folder here ({err.strerror or err})"
            raise ArtefactError(msg) from None
        if not found:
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
    if kind == "ground_truth" and ":" in feature:  # read, never imported: a file runs no code
        msg = f"{where}: ground truth {feature!r} names code to import, and a reward never does"
        raise ArtefactError(msg)
    if kind == "ground_truth" and not _is_ground_truth(feature):
        msg = f"{where}: unknown ground truth {feature!r} (built in: {', '.join(BUILTIN)}; or an entry point)"
        raise ArtefactError(msg)
    return Term(raw["name"], kind, numbers["weight"], numbers["range"], feature=feature)


_FOLDER_NAMES = {"feature": "a FEATURE_DIR", "ensemble": "an ensemble folder", "irl": "an IRL folder"}
