"""The evaluate stage: learned features x ground truth x test set -> every number, grouped by trace count."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.errors import EvaluationError
from ferlctl.evaluate.metrics import aggregate, score_feature
from ferlctl.groundtruth import evaluate_gt
from ferlctl.features.learn import LoadedFeature, load_feature
from ferlctl.kinematics.layout import StateLayout

if TYPE_CHECKING:
    import pyarrow as pa

#: 2-D projection of the paper's figures per ground truth: (label x, label y, column x, column y)
PROJECTIONS = {
    "table": ("EE y (m)", "EE z (m)", "{ee}.y", "{ee}.z"),
    "coffee": ("EE x-axis, x component", "EE x-axis, z component", "{ee}.r00", "{ee}.r20"),
}
DEFAULT_PROJECTION = ("EE x (m)", "EE y (m)", "{ee}.x", "{ee}.y")


@dataclass
class TestSet:
    """Raw test states with their layout."""

    x: np.ndarray
    layout: StateLayout
    meta: dict[str, Any]

    @classmethod
    def from_table(cls, table: pa.Table, meta: dict[str, Any]) -> TestSet:
        """Read a test set (or any states artefact)."""
        layout = StateLayout.from_json(meta["states"]["layout"])
        x = np.column_stack([table.column(c).to_numpy() for c in layout.columns]).astype(np.float64)
        return cls(x, layout, meta)

    def column(self, name: str) -> np.ndarray:
        """One column by name."""
        return self.x[:, self.layout.columns.index(name)]


@dataclass
class FeatureResult:
    """One evaluated feature: where it came from, its metrics, and its values on the test set."""

    feature: LoadedFeature
    scores: dict[str, Any]
    values: np.ndarray


def projection(gt: str, layout: StateLayout) -> tuple[str, str, np.ndarray]:
    """Axis labels and column indices of the figure's 2-D projection for a ground truth."""
    label_x, label_y, col_x, col_y = PROJECTIONS.get(gt, DEFAULT_PROJECTION)
    ee = layout.ee_frame
    columns = [col_x.format(ee=ee), col_y.format(ee=ee)]
    return label_x, label_y, np.array([layout.columns.index(c) for c in columns])


def evaluate_features(
    feature_dirs: list[Path], gt: str, testset: TestSet, *, clip: bool
) -> tuple[list[FeatureResult], np.ndarray, dict[str, Any]]:
    """Score every feature against the normalised ground truth; group by number of training traces."""
    states = torch.as_tensor(testset.x)
    truth = evaluate_gt(gt, states, testset.layout)
    above = states[:, testset.layout.columns.index(f"{testset.layout.ee_frame}.z")] > 0
    results = []
    for directory in feature_dirs:
        feature = load_feature(directory, clip=clip)
        missing = [c for c in feature.columns if c not in testset.layout.columns]
        if missing:
            msg = f"{directory}: the test set lacks the feature's column(s) {', '.join(missing[:4])}"
            raise EvaluationError(msg)
        idx = [testset.layout.columns.index(c) for c in feature.columns]
        x = states[:, idx]
        scores = score_feature(feature, x, truth, above, clip=clip)
        with torch.no_grad():
            values = feature.module(x.to(torch.float32)).double().numpy()
        results.append(FeatureResult(feature, scores, values))
    groups: dict[int, list[FeatureResult]] = {}
    for result in results:
        groups.setdefault(len(result.feature.document["traces"]["ids"]), []).append(result)
    summary = {
        str(n): {
            subset: {
                metric: aggregate([r.scores[subset][metric] for r in members])
                for metric in ("mse", "mse_norm", "mse_random", "mse_zero", "mse_mean")
            }
            for subset in ("all", "above_table")
        }
        for n, members in sorted(groups.items())
    }
    return results, truth.numpy(), summary


def feature_summary(result: FeatureResult) -> dict[str, Any]:
    """What report.json says of one feature."""
    doc = result.feature.document
    return {
        "path": str(result.feature.path),
        "seed": doc["training"]["seed"],
        "traces": len(doc["traces"]["ids"]),
        "subspace": "+".join(doc["subspace"]["groups"]),
        "subspace_mode": doc["subspace"]["mode"],
        "metrics": result.scores,
    }


def training_traces(feature: LoadedFeature) -> list[np.ndarray] | None:
    """EE positions of the feature's training traces, from the states file it was trained on (if still there)."""
    from ferlctl.artefacts import read_table, sha256_path
    from ferlctl.errors import FerlError

    inputs = feature.document.get("provenance", {}).get("inputs", [])
    if not inputs:
        return None
    source = Path(inputs[0]["path"])
    if not source.is_file() or sha256_path(source) != inputs[0]["sha256"]:
        return None
    try:
        table, meta = read_table(source, "states", ("states",))
    except FerlError:
        return None
    layout = StateLayout.from_json(meta["states"]["layout"])
    ee = layout.ee_frame
    trace = table.column("trace").to_numpy()
    step = table.column("step").to_numpy()
    xyz = np.column_stack([table.column(f"{ee}.{a}").to_numpy() for a in "xyz"])
    lines = []
    for t in feature.document["traces"]["ids"]:
        rows = np.flatnonzero(trace == t)
        lines.append(xyz[rows[np.argsort(step[rows])]])
    return lines
