"""The balanced MSE beside the raw one: the mean of the errors where the ground truth is > 0 and where it is 0."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from ferlctl.evaluate.metrics import score_feature
from ferlctl.features.network import Architecture, FeatureModule, init_member
from ferlctl.features.store import LoadedFeature


def _feature(inputs: int) -> LoadedFeature:
    arch = Architecture(inputs, 2, 8)
    document = {
        "architecture": {"inputs": inputs, "layers": 2, "units": 8},
        "normaliser": {"min": 0.0, "max": 1.0},
        "baseline": {"seeds": [5, 6], "min": [0.0, 0.0], "max": [1.0, 2.0]},
    }
    return LoadedFeature(Path("f"), document, FeatureModule(init_member(arch, 0), 0.0, 1.0, clip=True))


def test_balanced_mse_weighs_the_rare_positive_states_as_much_as_the_zeros() -> None:
    feature = _feature(3)
    x = torch.as_tensor(np.random.default_rng(0).normal(size=(200, 3)), dtype=torch.float32)
    truth = torch.zeros(200, dtype=torch.float64)
    truth[:10] = torch.linspace(0.1, 1.0, 10, dtype=torch.float64)  # sparse, like laptop on uniform states
    above = torch.arange(200) % 2 == 0
    scores = score_feature(feature, x, truth, above, clip=True)["all"]
    with torch.no_grad():
        learned = feature.module(x).double().numpy()
    g, positive = truth.numpy(), truth.numpy() > 0
    errors = (learned - g) ** 2
    assert scores["mse"] == pytest.approx(errors.mean())
    assert scores["mse_balanced"] == pytest.approx(0.5 * (errors[positive].mean() + errors[~positive].mean()))
    assert scores["mse_balanced_zero"] == pytest.approx(0.5 * float(np.mean(g[positive] ** 2)))
    mean = g.mean()
    assert scores["mse_balanced_mean"] == pytest.approx(
        0.5 * (np.mean((mean - g[positive]) ** 2) + np.mean((mean - g[~positive]) ** 2))
    )
    # predicting 0 looks good raw (few positives) and poor balanced
    assert scores["mse_zero"] < 0.02 < scores["mse_balanced_zero"]


def test_balanced_mse_is_the_mse_when_the_truth_is_positive_everywhere() -> None:
    x = torch.ones(4, 2)
    truth = torch.tensor([0.2, 0.4, 0.6, 0.8], dtype=torch.float64)
    scores = score_feature(_feature(2), x, truth, torch.ones(4, dtype=torch.bool), clip=False)["above_table"]
    assert scores["mse_balanced"] == pytest.approx(scores["mse"])
    assert scores["mse_balanced_zero"] == pytest.approx(scores["mse_zero"])
