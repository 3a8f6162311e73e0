"""Feature quality on a test set: the paper's MSE_norm, and the numbers that keep it honest.

MSE_norm = MSE(learned, GT) / mean MSE of 10 untrained networks of the same architecture, each
normalised by its own min/max over the feature's training states (stored in feature.json).
Alone it misleads: with one short trace the untrained normalisers explode and MSE_norm looks good
while the raw MSE is poor, and a feature non-zero on 2% of the test set is "learned" best by a
constant 0. So every score comes with the raw MSE, the constant-0 and constant-mean predictors,
and the same on the test states with the end effector above the table.

The balanced MSE is the mean of the MSE on the states where the ground truth is > 0 and on the
rest (where it is 0, or below for ``table``), so a sparse feature's few non-zero states weigh as
much as the many zero ones: predicting 0 scores half the mean squared truth where it is > 0. When
one part is empty it is the MSE.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.features.network import forward_raw, init_member

if TYPE_CHECKING:
    from ferlctl.features.store import LoadedFeature


def _mse(prediction: torch.Tensor, truth: torch.Tensor) -> float:
    return float(((prediction.double() - truth.double()) ** 2).mean()) if len(truth) else float("nan")


def _balanced(prediction: torch.Tensor, truth: torch.Tensor) -> float:
    positive = truth > 0
    if bool(positive.all()) or not bool(positive.any()):
        return _mse(prediction, truth)
    return 0.5 * (_mse(prediction[positive], truth[positive]) + _mse(prediction[~positive], truth[~positive]))


def _normalised(raw: torch.Tensor, low: float, high: float, clip: bool) -> torch.Tensor:
    value = (raw - low) / (high - low)
    return value.clamp(0.0, 1.0) if clip else value


def score_feature(
    feature: LoadedFeature, test_x: torch.Tensor, truth: torch.Tensor, above: torch.Tensor, *, clip: bool
) -> dict[str, Any]:
    """All metrics of one feature; ``test_x`` holds the feature's input columns, ``truth`` GT in [0, 1]."""
    arch = feature.architecture
    x = test_x.to(torch.float32)
    with torch.no_grad():
        learned = _normalised(feature.module.raw(x), *feature.normaliser, clip)
        baseline = feature.document["baseline"]
        randoms = [
            _normalised(forward_raw(init_member(arch, int(seed)), x), lo, hi, clip)
            for seed, lo, hi in zip(baseline["seeds"], baseline["min"], baseline["max"], strict=True)
        ]
    scores: dict[str, Any] = {}
    for subset, mask in (("all", torch.ones_like(above)), ("above_table", above)):
        g = truth[mask]
        mse = _mse(learned[mask], g)
        random = float(np.mean([_mse(r[mask], g) for r in randoms]))
        zero, mean = torch.zeros_like(g), torch.full_like(g, float(g.mean())) if len(g) else g
        scores[subset] = {
            "states": int(mask.sum()),
            "mse": mse,
            "mse_random": random,
            "mse_norm": mse / random if random > 0 else float("nan"),
            "mse_zero": _mse(zero, g),
            "mse_mean": _mse(mean, g),
            "mse_balanced": _balanced(learned[mask], g),
            "mse_balanced_zero": _balanced(zero, g),
            "mse_balanced_mean": _balanced(mean, g),
        }
    return scores


def aggregate(values: list[float]) -> dict[str, float]:
    """Mean and standard error across seeds."""
    array = np.asarray(values, dtype=float)
    sem = float(array.std(ddof=1) / np.sqrt(len(array))) if len(array) > 1 else 0.0
    return {"mean": float(array.mean()), "sem": sem, "n": len(array)}


def best_constant(mse_zero: float, mse_mean: float) -> tuple[str, float]:
    """The better constant predictor, named for a reader ("predicting 0"), and its MSE: the bar a feature must clear."""
    return min((("predicting 0", mse_zero), ("predicting the test-set mean", mse_mean)), key=lambda c: c[1])


def loses_to_constant(metrics: dict[str, Any]) -> bool:
    """Whether a feature's MSE on a subset (one of :func:`score_feature`'s entries) is above the better constant's."""
    return bool(metrics["mse"] > best_constant(metrics["mse_zero"], metrics["mse_mean"])[1])
