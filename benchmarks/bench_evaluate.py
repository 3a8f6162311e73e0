"""Scoring a learned feature on 10,000 uniform test states: what ``ferlctl evaluate`` computes per feature.

The ground truth on every state (normalised by its maximum), the learned feature, the 10 untrained
networks of MSE_norm and all metrics, batched. Beside it the same arithmetic state by state, as the
authors' per-waypoint feature functions do it (networks built once; timed on the first 1,000
states, scaled). One thread. The feature: a laptop feature trained briefly on simulated traces.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.table import Row
from ferlctl.evaluate.scoring import evaluate_features
from ferlctl.evaluate.testset import make_testset
from ferlctl.features import load_feature
from ferlctl.features.network import forward_raw, init_member
from ferlctl.groundtruth import resolve
from ferlctl.kinematics.model import RobotModel
from ferlctl.kinematics.states import States
from ferlctl.scene import load_scene
from tests.reward.make_feature import LAPTOP_SCENE, make_feature

STATES = 10_000
LOOPED = 1_000


def _per_state(feature_dir: Path, test_x: np.ndarray, states: States) -> float:
    """Seconds for MSE and MSE_norm of the first LOOPED states, one state at a time."""
    feature = load_feature(feature_dir)
    columns = [states.layout.columns.index(c) for c in feature.columns]
    baseline = feature.document["baseline"]
    randoms = [init_member(feature.architecture, int(s)) for s in baseline["seeds"]]
    truth_of = resolve("laptop")
    start = time.process_time()
    truth, learned, untrained = [], [], []
    with torch.no_grad():
        for row in test_x[:LOOPED]:
            state = torch.as_tensor(row).unsqueeze(0)
            truth.append(float(truth_of(state, states.layout)[0]))
            x = state[:, columns].float()
            learned.append(float(feature.module.raw(x)[0]))
            untrained.append([float(forward_raw(p, x)[0]) for p in randoms])
    g = np.array(truth) / max(truth) if max(truth) > 0 else np.array(truth)
    lo, hi = feature.module.minimum.item(), feature.module.maximum.item()
    mse = float(np.mean(((np.array(learned) - lo) / (hi - lo) - g) ** 2))
    values = np.array(untrained)
    norms = [
        np.mean(((values[:, i] - a) / (b - a) - g) ** 2)
        for i, (a, b) in enumerate(zip(baseline["min"], baseline["max"], strict=True))
    ]
    assert np.isfinite(mse / np.mean(norms))
    return time.process_time() - start


def run() -> list[Row]:
    """States/s of the batched scoring beside the per-state loop."""
    torch.set_num_threads(1)
    model = RobotModel.load()
    objects = load_scene(LAPTOP_SCENE).objects
    test_x, layout = make_testset(model, objects, STATES, seed=0)
    states = States(test_x, layout, np.zeros(STATES, np.int32), np.arange(STATES, dtype=np.int32), {}, "bench")
    with tempfile.TemporaryDirectory() as tmp:
        feature_dir = make_feature(Path(tmp) / "laptop", 0, epochs=10)
        feature = load_feature(feature_dir)
        evaluate_features([feature], "laptop", states, clip=False)  # warm-up
        start = time.process_time()
        evaluate_features([feature], "laptop", states, clip=False)
        ours = time.process_time() - start
        looped = _per_state(feature_dir, test_x, states)
    figure = f"evaluate: score a feature on {STATES:,} test states"
    note = f"GT, feature, 10 untrained networks, metrics; loop timed on {LOOPED:,} states"
    return [
        Row(
            "evaluate",
            figure,
            STATES / ours,
            "states/s",
            "the same state by state (authors' per-waypoint style)",
            LOOPED / looped,
            note,
        )
    ]
