"""The evaluate stage's numbers: learned features x ground truth x test set -> report.json's document, every
score grouped by trace count (:func:`score`); the page is drawn from them in :mod:`ferlctl.evaluate.report`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.artefacts import provenance
from ferlctl.errors import EvaluationError
from ferlctl.evaluate.metrics import aggregate, best_constant, loses_to_constant, score_feature
from ferlctl.evaluate.pages.numbers import number as significant
from ferlctl.features.store import LoadedFeature, load_features
from ferlctl.groundtruth import evaluate_gt, resolve
from ferlctl.kinematics.states import States, read_states

if TYPE_CHECKING:
    from collections.abc import Callable

    from ferlctl.kinematics.layout import StateLayout


REPORT_SCHEMA = "ferlctl.report"
#: The per-feature numbers aggregated by trace count (metrics.score_feature computes them).
METRICS = (
    "mse",
    "mse_norm",
    "mse_random",
    "mse_zero",
    "mse_mean",
    "mse_balanced",
    "mse_balanced_zero",
    "mse_balanced_mean",
)

#: 2-D projection of the paper's figures per ground truth: EE position axes, or EE rotation-matrix entries
PROJECTIONS = {"table": ("y", "z"), "coffee": ("r00", "r20")}
DEFAULT_PROJECTION = ("x", "y")
#: the coffee plane: the EE x-axis (the cup's axis) projected onto the world xz plane
ROTATION_LABELS = {"r00": "EE x-axis, x component", "r20": "EE x-axis, z component"}


@dataclass
class FeatureResult:
    """One evaluated feature: where it came from, its metrics, and its values on the test set."""

    feature: LoadedFeature
    scores: dict[str, Any]
    values: np.ndarray

    @property
    def traces(self) -> int:
        """Number of training traces (the report's grouping key)."""
        return len(self.feature.document["traces"]["ids"])

    @property
    def seed(self) -> int:
        """The member's training seed."""
        return int(self.feature.document["training"]["seed"])


@dataclass(frozen=True)
class Projection:
    """The figure's 2-D plane: axis labels, test-set column indices, and the EE axes if it is a position plane."""

    labels: tuple[str, str]
    columns: np.ndarray
    position_axes: tuple[str, str] | None


def projection(gt: str, layout: StateLayout) -> Projection:
    """The paper's 2-D projection for a ground truth: xy, yz for table, the EE x-axis on xz for coffee."""
    axes = PROJECTIONS.get(gt, DEFAULT_PROJECTION)
    positional = all(a in "xyz" for a in axes)
    ee = layout.ee_frame
    index = np.array([layout.columns.index(f"{ee}.{a}") for a in axes])
    labels = tuple(f"EE {a} (m)" if positional else ROTATION_LABELS[a] for a in axes)
    return Projection((labels[0], labels[1]), index, (axes[0], axes[1]) if positional else None)


def by_traces(results: list[FeatureResult]) -> dict[int, list[FeatureResult]]:
    """Results grouped by number of training traces, in increasing order."""
    groups: dict[int, list[FeatureResult]] = {}
    for result in sorted(results, key=lambda r: r.traces):
        groups.setdefault(result.traces, []).append(result)
    return groups


def median_member(members: list[FeatureResult]) -> FeatureResult:
    """The representative member of a group: median MSE on all test states (the lower median for even counts)."""
    return sorted(members, key=lambda r: r.scores["all"]["mse"])[(len(members) - 1) // 2]


def evaluate_features(
    features: list[LoadedFeature], gt: str, testset: States, *, clip: bool
) -> tuple[list[FeatureResult], np.ndarray, dict[str, Any]]:
    """Score every feature against the normalised ground truth; group by number of training traces."""
    states = torch.as_tensor(testset.x)
    truth = evaluate_gt(gt, states, testset.layout)
    above = states[:, testset.layout.columns.index(f"{testset.layout.ee_frame}.z")] > 0
    results = []
    for feature in features:
        missing = testset.layout.missing(feature.columns)
        if missing:
            msg = f"{feature.path}: the test set lacks the feature's column(s) {', '.join(missing[:4])}"
            raise EvaluationError(msg)
        x = testset.layout.picker(feature.columns)(states)
        scores = score_feature(feature, x, truth, above, clip=clip)
        with torch.no_grad():
            values = feature.module(x.to(torch.float32)).double().numpy()
        results.append(FeatureResult(feature, scores, values))
    summary = {
        str(n): {
            subset: {metric: aggregate([r.scores[subset][metric] for r in members]) for metric in METRICS}
            for subset in ("all", "above_table")
        }
        for n, members in by_traces(results).items()
    }
    return results, truth.numpy(), summary


def feature_summary(result: FeatureResult) -> dict[str, Any]:
    """What report.json says of one feature."""
    doc = result.feature.document
    return {
        "path": str(result.feature.path),
        "seed": doc["training"]["seed"],
        "traces": result.traces,
        "subspace": "+".join(doc["subspace"]["groups"]),
        "subspace_mode": doc["subspace"]["mode"],
        "labelled_traces": sorted(int(t) for t in doc["traces"].get("labels", {})),
        "contradictions": _contradictions(doc),
        "metrics": result.scores,
    }


def _contradictions(document: dict[str, Any]) -> dict[str, Any] | None:
    """What feature.json says of the traces that contradict the others: the action and the flagged ids."""
    found = document["traces"].get("contradictions")
    if not found:
        return None
    reasons = {str(c["trace"]): c["reasons"] for c in found["checks"] if c["reasons"]}
    return {"action": found["action"], "flagged": found["flagged"], "reasons": reasons}


#: what learning did with flagged traces, in words
ACTIONS = {
    "warn": "kept as recorded",
    "drop": "left out of training",
    "flip": "trained reversed",
    "relabel": "trained with estimated start/end labels",
}


def contradiction_notes(document: dict[str, Any]) -> list[str]:
    """One sentence per member whose traces were checked and found to contradict each other; and the labels used."""
    notes = []
    for f in document["features"]:
        found = f.get("contradictions")
        if found and found["flagged"]:
            why = "; ".join(f"{t} {' and '.join(r)}" for t, r in found["reasons"].items())
            notes.append(
                f"seed {f['seed']} ({f['traces']} traces): trace(s) {', '.join(map(str, found['flagged']))} contradict "
                f"the others ({why}); {ACTIONS[found['action']]}."
            )
    labelled = [f for f in document["features"] if f.get("labelled_traces")]
    if labelled:
        notes.append(
            f"{len(labelled)} of {len(document['features'])} members were trained with start/end labels (ratings) "
            "on some or all of their traces."
        )
    return notes


def constant_warnings(document: dict[str, Any], number: Callable[[float], str] = significant) -> list[str]:
    """One plain sentence per trace count where the learned feature, or some members, lose to a constant predictor;
    numbers spelled by ``number`` (significant digits, for the terminal and the page alike unless told)."""

    def mean_se(summary: dict[str, float]) -> str:
        return f"{number(summary['mean'])} ± {number(summary['sem'])}"

    sentences = []
    for n, group in document["groups"].items():
        g = group["all"]
        name, bar = best_constant(g["mse_zero"]["mean"], g["mse_mean"]["mean"])
        members = [f for f in document["features"] if str(f["traces"]) == n]
        losers = sum(loses_to_constant(f["metrics"]["all"]) for f in members)
        worse = f"{losers} of {len(members)} members {'is' if losers == 1 else 'are'} worse"
        worst = max(members, key=lambda f: f["metrics"]["all"]["mse"])
        worst_text = f"worst: seed {worst['seed']}, MSE {number(worst['metrics']['all']['mse'])}"
        if g["mse"]["mean"] > bar:
            sentences.append(
                f"{n} traces: the learned feature is worse than a constant. Mean MSE {mean_se(g['mse'])} against "
                f"{number(bar)} for {name}; {worse} ({worst_text})."
                + (
                    f" Its MSE_norm ({number(g['mse_norm']['mean'])}) is below 1 only because untrained networks are "
                    "worse still."
                    if g["mse_norm"]["mean"] < 1
                    else ""
                )
            )
        elif losers:
            sentences.append(
                f"{n} traces: the mean MSE {number(g['mse']['mean'])} beats {name} ({number(bar)}), but {worse} "
                f"({worst_text})."
            )
    return sentences


@dataclass
class Scored:
    """An evaluation's numbers: report.json's document, every result, the ground truth and the test set."""

    document: dict[str, Any]
    results: list[FeatureResult]
    truth: np.ndarray
    testset: States


def score(feature_paths: list[Path], gt: str, testset_path: Path, *, clip: bool, parameters: dict[str, Any]) -> Scored:
    """Score FEATURE_DIRs and ensembles against a ground truth on a test set: report.json's document."""
    resolve(gt)
    tests = read_states(testset_path, "test set")
    if not len(tests.x):
        msg = f"{testset_path}: the test set holds no states"
        raise EvaluationError(msg)
    features = load_features(feature_paths, clip=clip)
    results, truth, groups = evaluate_features(features, gt, tests, clip=clip)
    z = tests.column(f"{tests.layout.ee_frame}.z")
    document = {
        "schema": REPORT_SCHEMA,
        "schema_version": 1,
        "ground_truth": gt,
        "clip": clip,
        "testset": {"path": str(testset_path), "states": len(tests.x), "above_table": int((z > 0).sum())},
        "features": [feature_summary(r) for r in results],
        "groups": groups,
        "provenance": provenance("evaluate", [testset_path, *feature_paths], parameters),
    }
    return Scored(document, results, truth, tests)
