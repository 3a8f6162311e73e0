"""Learn, look and ask for one task: the library's own stages on the session's recording.

``learn`` runs what ``ferlctl ingest`` -> ``states`` -> ``learn-feature`` run (same library calls, same
defaults), writing the artefacts into ``<session>/<task>/``; ``view`` applies the feature to the
workspace (test-set states spread over the reachable space) and, for a ground truth, scores it as
``evaluate`` does; ``ask`` runs suggest-starts on the task's ensemble over the same workspace.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.artefacts import provenance, write_table
from ferlctl.evaluate import score_feature, testset_states
from ferlctl.features import (
    LearnOptions,
    StatesData,
    apply_feature,
    learn_features,
    load_features,
    suggest_starts,
    write_features,
)
from ferlctl.features.options import SuggestOptions
from ferlctl.groundtruth import evaluate_gt
from ferlctl.kinematics import build_states, read_states
from ferlctl.progress import SILENT
from ferlctl.recordings import IngestOptions, ingest

if TYPE_CHECKING:
    from ferlctl.kinematics import RobotModel
    from ferlctl.progress import Progress
    from ferlctl.scene import Scene
    from ferlctl.teach.session import TeachSession

WORKSPACE_FILE = "workspace.parquet"
WORKSPACE_STATES = 3000
WORKSPACE_SEED = 0


@dataclass(frozen=True)
class FeatureView:
    """A learned feature over the workspace: EE positions (N, 3), the members' mean value (N,) in [0, 1],
    the ground truth's where one is known, and the members' mean MSE to it."""

    points: np.ndarray
    learned: np.ndarray
    truth: np.ndarray | None
    mse: float | None
    members: int


def task_folder(session: TeachSession, task: str) -> Path:
    """Where a task's learning artefacts go."""
    return session.folder / task


def feature_path(session: TeachSession, task: str) -> Path:
    """The task's FEATURE_DIR (one member) or ensemble folder."""
    return task_folder(session, task) / "feature"


def workspace(session: TeachSession) -> Path:
    """The session's workspace states (written once): where features are shown and starts are suggested."""
    path = session.folder / WORKSPACE_FILE
    if not path.exists():
        result = testset_states(session.model, session.objects, WORKSPACE_STATES, seed=WORKSPACE_SEED, above_table=True)
        write_table(path, result.table, result.metadata)
    return path


def learn(session: TeachSession, scene: Scene | None, task: str, members: int, progress: Progress = SILENT) -> Path:
    """Ingest the task's recording, build its raw states and learn its feature (``members`` seeds from 0;
    several are a bootstrap ensemble, for asking); returns the feature's path."""
    folder = task_folder(session, task)
    recording = session.recording(task)
    options = IngestOptions(scene=scene)
    result = ingest([recording], options, progress)
    traces_path = folder / "traces.parquet"
    meta = {"dataset": result.dataset, "traces": result.traces}
    write_table(traces_path, result.table, {**meta, "provenance": provenance("ingest", result.inputs, {})})
    built = build_states(result.table, meta, session.model, scene, where=str(traces_path), progress=progress)
    states_path = folder / "states.parquet"
    states_record = provenance("states", [traces_path], {"robot": session.model.source})
    write_table(states_path, built.table, {**built.metadata, "provenance": states_record})
    data = StatesData.from_states(read_states(states_path))
    seeds = tuple(range(members))
    learn_options = LearnOptions(seeds=seeds, bootstrap=members > 1)
    learned = learn_features(data, learn_options, progress)
    output = feature_path(session, task)
    record = provenance("learn-feature", [states_path], {"seeds": list(seeds), "bootstrap": members > 1})
    write_features(output, learned, data, learn_options, torch.get_num_threads(), record)
    return output


def view(session: TeachSession, task: str, truth_of: str | None) -> FeatureView | None:
    """The task's learned feature over the workspace (None before it is learned), with the ground truth
    ``truth_of`` and its MSE when given (normalised and clipped as ``evaluate`` scores it)."""
    path = feature_path(session, task)
    if not path.exists():
        return None
    features = load_features([path], clip=True)
    states = read_states(workspace(session), "workspace")
    ee = states.layout.ee_frame
    points = states.select([f"{ee}.{a}" for a in "xyz"])
    learned = np.mean([apply_feature(f, states).column("value").to_numpy() for f in features], axis=0)
    if truth_of is None:
        return FeatureView(points, np.clip(learned, 0.0, 1.0), None, None, len(features))
    x = torch.as_tensor(states.x)
    truth = evaluate_gt(truth_of, x, states.layout)
    above = x[:, states.layout.columns.index(f"{ee}.z")] > 0
    errors = [
        score_feature(f, states.layout.picker(f.columns)(x), truth, above, clip=True)["all"]["mse"] for f in features
    ]
    return FeatureView(points, np.clip(learned, 0.0, 1.0), truth.numpy(), float(np.mean(errors)), len(features))


def ask(session: TeachSession, task: str, progress: Progress = SILENT) -> np.ndarray:
    """The start configuration (J,) suggest-starts picks first on the task's ensemble over the workspace."""
    suggestion = suggest_starts(
        [feature_path(session, task)], workspace(session), SuggestOptions(k=1), {"k": 1}, progress
    )
    row = suggestion.table.to_pylist()[0]
    return np.array([row[j] for j in session.model.joint_names], dtype=np.float64)


def ee_path(model: RobotModel, trace: np.ndarray) -> np.ndarray:
    """The end effector's path (n, 3) along a joint-space trace (n, J), for drawing it."""
    with torch.no_grad():
        _, position = model.frames(torch.as_tensor(trace, dtype=torch.float64), [model.ee_frame])
    path: np.ndarray = position[:, 0].numpy()
    return path
