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
    robot = {"name": "line", "source": "test", "urdf_sha256": "0" * 64, "ee_frame": "ee"}
    states = {"schema": "ferlctl.states", "schema_version": 1, "layout": layout, "robot": robot, "dtype": "float64"}
    dataset = {
        "schema": "ferlctl.traces",
        "schema_version": 1,
        "kind": "traces",
        "order": "increasing",
        "order_source": "default",
        "joints": ["j"],
        "units": "rad",
        "time_basis": "log",
        "topics": [],
        "trim_threshold_rad": 0.0,
        "objects": [],
        "trace_count": len(traces),
        "state_count": len(x),
    }
    entries = [
        {
            "trace": k,
            "source": "line",
            "source_index": 0,
            "source_trace": k,
            "states": max(len(traces[k]) if k < len(traces) else 2, 2),
            "start_ns": 0,
            "end_ns": 0,
            "duration_s": 0.0,
            "start_label": s,
            "end_label": e,
            "trimmed_start": 0,
            "trimmed_end": 0,
            "objects": {},
        }
        for k, (s, e) in enumerate(labels)
    ]
    record = {"stage": "states", "ferlctl_version": "test", "inputs": [], "parameters": {}}
    meta = {
        f"ferlctl.{key}".encode(): json.dumps(value).encode()
        for key, value in {
            "states": {**states, "scene": {}},
            "dataset": dataset,
            "traces": entries,
            "provenance": record,
        }.items()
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
