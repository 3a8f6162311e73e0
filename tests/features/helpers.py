"""Trace sets, toy states and the shared coffee states that the feature tests learn from."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch

from ferlctl.artefacts import provenance
from ferlctl.features import LearnOptions, StatesData, learn_features, load_feature, write_features
from ferlctl.features.tuples import TraceSpec
from ferlctl.kinematics.states import read_states

ROOT = Path(__file__).resolve().parents[2]


def specs_of(lengths: list[int]) -> list[TraceSpec]:
    starts = np.cumsum([0, *lengths[:-1]])
    return [TraceSpec(np.arange(s, s + n)) for s, n in zip(starts, lengths, strict=True)]


def line_states(tmp_path: Path, traces: list[np.ndarray], labels: list[tuple[float | None, float | None]]) -> Path:
    """A states artefact over a 1-D 'positions' group (x, y, z of one frame) where phi = x."""
    rows, ids, steps = [], [], []
    for k, xs in enumerate(traces):
        rows.append(np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)]))
        ids += [k] * len(xs)
        steps += list(range(len(xs)))
    x = np.concatenate(rows)
    layout = {
        "joints": [],
        "frames": ["ee"],
        "objects": [],
        "ee_frame": "ee",
        "columns": [
            "ee.r00",
            "ee.r01",
            "ee.r02",
            "ee.r10",
            "ee.r11",
            "ee.r12",
            "ee.r20",
            "ee.r21",
            "ee.r22",
            "ee.x",
            "ee.y",
            "ee.z",
        ],
    }
    layout["groups"] = {
        "angles": [],
        "rotations": layout["columns"][:9],
        "ee_rotation": layout["columns"][:9],
        "positions": layout["columns"][9:],
        "ee_position": layout["columns"][9:],
        "objects": [],
    }
    cols = {"trace": pa.array(np.array(ids, np.int32)), "step": pa.array(np.array(steps, np.int32))}
    eye = np.tile(np.eye(3).reshape(1, 9), (len(x), 1))
    for i, c in enumerate(layout["columns"]):
        cols[c] = pa.array(eye[:, i] if i < 9 else x[:, i - 9])
    meta = {
        b"ferlctl.states": json.dumps({"layout": layout, "robot": None}).encode(),
        b"ferlctl.dataset": json.dumps({"order": "increasing"}).encode(),
        b"ferlctl.traces": json.dumps(
            [{"trace": k, "start_label": s, "end_label": e} for k, (s, e) in enumerate(labels)]
        ).encode(),
    }
    path = tmp_path / "line.parquet"
    pq.write_table(pa.table(cols).replace_schema_metadata(meta), path)
    return path


def phi_at(feature_dir: Path, value: float) -> float:
    feature = load_feature(feature_dir)
    with torch.no_grad():
        return float(feature.module(torch.tensor([[value, 0.0, 0.0]])))


def quality(states: Path, gt: str, subspace: str | None, seeds: tuple[int, ...]) -> float:
    """Mean MSE_norm (unclipped, like the authors' evaluation) on 10,000 uniform test states."""
    from ferlctl.evaluate.metrics import score_feature
    from ferlctl.evaluate.testset import make_testset
    from ferlctl.groundtruth import evaluate_gt
    from ferlctl.kinematics.model import RobotModel

    data = StatesData.from_states(read_states(states))
    objects = {n: tuple(v) for n, v in data.meta["traces"][0]["objects"].items()}
    test_x, layout = make_testset(RobotModel.load(), objects, 10_000, seed=0)
    truth = evaluate_gt(gt, torch.as_tensor(test_x), layout)
    above = torch.as_tensor(test_x[:, layout.columns.index(f"{layout.ee_frame}.z")] > 0)
    options = LearnOptions(subspace=[subspace] if subspace else None, traces=10, seeds=seeds)
    scores = []
    for feature in learn_features(data, options):
        path = states.parent / f"q-{gt}-{feature.member.seed}"
        write_features(path, [feature], data, options, 1, provenance("learn-feature", [], {}))
        loaded = load_feature(path)
        idx = [layout.columns.index(c) for c in loaded.columns]
        scores.append(
            score_feature(loaded, torch.as_tensor(test_x[:, idx]), truth, above, clip=False)["all"]["mse_norm"]
        )
    return float(np.mean(scores))
