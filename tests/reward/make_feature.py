"""A small learned feature for reward and planning tests: simulated laptop traces, a few epochs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ferlctl.artefacts import provenance
from ferlctl.features import LearnOptions, StatesData, TrainConfig, learn_features, write_features
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from ferlctl.scene import load_scene
from ferlctl.simulate.traces import TeacherStyle, simulate_traces
from ferlctl.vocabulary import Order

ROOT = Path(__file__).resolve().parents[2]
LAPTOP_SCENE = ROOT / "examples" / "scenes" / "laptop.yaml"


def make_feature(directory: Path, seed: int, epochs: int = 3, subspace: tuple[str, ...] = ("positions",)) -> Path:
    """Train a laptop feature on 4 simulated traces (positions subspace) and write it as a FEATURE_DIR."""
    model = RobotModel.load()
    objects = load_scene(LAPTOP_SCENE).objects
    traces = simulate_traces(model, objects, "laptop", 4, seed=seed, style=TeacherStyle(candidates=1024, max_steps=15))
    builder = RawStateBuilder(model, list(objects))
    positions = np.array([objects[n] for n in objects])
    x = builder.build(np.concatenate(traces), positions)
    starts = np.cumsum([0, *(len(t) for t in traces[:-1])])
    rows = {i: np.arange(s, s + len(t)) for i, (s, t) in enumerate(zip(starts, traces, strict=True))}
    data = StatesData(x, builder.layout, Order.decreasing, rows, {}, {"states": {"robot": None}})
    options = LearnOptions(subspace=list(subspace), seeds=(seed,), config=TrainConfig(epochs=epochs))
    (feature,) = learn_features(data, options)
    write_features(directory, [feature], data, options, 1, provenance("learn-feature", [], {}))
    return directory
