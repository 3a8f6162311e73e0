"""Learn, look and ask for one task: the library's own stages on the session's recording.

``learn`` runs what ``ferlctl ingest`` -> ``states`` -> ``learn-feature`` run (same library calls, same
defaults), writing the artefacts into ``<session>/<task>/``; ``view`` applies the feature to the
workspace (test-set states spread over the reachable space) and, for a ground truth, scores it as
``evaluate`` does; ``slice_states`` builds the states of a plane the person moves (the arm reaching each
cell of it by IK, from the nearest workspace state) and ``on_slice`` applies the feature to them; ``ask``
runs suggest-starts on the task's ensemble over the same workspace.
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
from ferlctl.kinematics import RawStateBuilder, States, build_states, read_states
from ferlctl.progress import SILENT
from ferlctl.recordings import IngestOptions, ingest

if TYPE_CHECKING:
    from ferlctl.features import LoadedFeature
    from ferlctl.kinematics import RobotModel
    from ferlctl.progress import Progress
    from ferlctl.scene import Scene
    from ferlctl.teach.session import TeachSession

WORKSPACE_FILE = "workspace.parquet"
WORKSPACE_STATES = 3000
WORKSPACE_SEED = 0
SLICE_CELLS = 40  # a slice is a SLICE_CELLS x SLICE_CELLS grid over the workspace's extent
SLICE_REACH = 0.005  # metres: a cell the IK brings the hand closer than this to is reachable, else left out
AXES = "xyz"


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
        parameters = {"n": WORKSPACE_STATES, "seed": WORKSPACE_SEED, "above_table": True, "robot": session.model.source}
        write_table(path, result.table, {**result.metadata, "provenance": provenance("testset", [], parameters)})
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


def features(session: TeachSession, task: str) -> list[LoadedFeature] | None:
    """The task's learned feature (every member of an ensemble), or None before it is learned."""
    path = feature_path(session, task)
    return load_features([path], clip=True) if path.exists() else None


def workspace_states(session: TeachSession) -> States:
    """The session's workspace states, read back."""
    return read_states(workspace(session), "workspace")


def _values(loaded: list[LoadedFeature], states: States) -> np.ndarray:
    """The members' mean value on every state, clipped to [0, 1]."""
    mean = np.mean([apply_feature(f, states).column("value").to_numpy() for f in loaded], axis=0)
    clipped: np.ndarray = np.clip(mean, 0.0, 1.0)
    return clipped


def _ee(states: States) -> np.ndarray:
    """The end effector's positions (N, 3) of states."""
    ee = states.layout.ee_frame
    points: np.ndarray = states.select([f"{ee}.{a}" for a in AXES])
    return points


def view(loaded: list[LoadedFeature], states: States, truth_of: str | None) -> FeatureView:
    """A learned feature over the workspace ``states``, with the ground truth ``truth_of`` and its MSE when given
    (normalised and clipped as ``evaluate`` scores it)."""
    points, learned = _ee(states), _values(loaded, states)
    if truth_of is None:
        return FeatureView(points, learned, None, None, len(loaded))
    x = torch.as_tensor(states.x)
    truth = evaluate_gt(truth_of, x, states.layout)
    above = x[:, states.layout.columns.index(f"{states.layout.ee_frame}.z")] > 0
    errors = [
        score_feature(f, states.layout.picker(f.columns)(x), truth, above, clip=True)["all"]["mse"] for f in loaded
    ]
    return FeatureView(points, learned, truth.numpy(), float(np.mean(errors)), len(loaded))


@dataclass(frozen=True)
class SliceStates:
    """The states of a slice, the plane ``axis`` = ``offset``: a grid of ``shape`` cells of side ``cell`` (m) from
    the corner ``low`` along the plane's two other axes (in xyz order); the states the arm has in the cells it
    reaches, and those cells' grid indices (N, 2)."""

    axis: str
    offset: float
    states: States
    cells: np.ndarray
    shape: tuple[int, int]
    low: np.ndarray
    cell: float


def slice_states(session: TeachSession, workspace: States, axis: str, offset: float) -> SliceStates:
    """The states of the plane ``axis`` = ``offset`` over the workspace's extent: each cell's centre reached by IK
    from the workspace state whose hand is nearest (cells it cannot reach are left out), built as any states."""
    from ferlctl.teach.ik import solve_ik_batch

    k = AXES.index(axis)
    ee = _ee(workspace)
    across = [a for a in range(3) if a != k]
    low, high = ee[:, across].min(axis=0), ee[:, across].max(axis=0)
    cell = float((high - low).max()) / SLICE_CELLS
    grids = [np.arange(lo + cell / 2, hi, cell) for lo, hi in zip(low, high, strict=True)]
    u, v = (g.ravel() for g in np.meshgrid(*grids, indexing="ij"))
    shape = (len(grids[0]), len(grids[1]))
    cells = np.column_stack(np.unravel_index(np.arange(len(u)), shape))
    targets = np.empty((len(u), 3))
    targets[:, across[0]], targets[:, across[1]], targets[:, k] = u, v, offset
    nearest = torch.cdist(torch.as_tensor(targets), torch.as_tensor(ee)).argmin(dim=1).numpy()
    joints = workspace.select(session.model.joint_names)
    q = solve_ik_batch(session.model, joints[nearest], targets)
    builder = RawStateBuilder(session.model, list(session.objects))
    positions = np.array(list(session.objects.values()), dtype=np.float64).reshape(len(session.objects), 3)
    x = builder.build(q, positions if len(session.objects) else None)
    states = States(x, builder.layout, np.zeros(len(x), np.int32), np.arange(len(x), dtype=np.int32), {}, "slice")
    reached = np.linalg.norm(_ee(states) - targets, axis=1) < SLICE_REACH
    kept = States(x[reached], builder.layout, states.trace[reached], states.step[reached], {}, "slice")
    return SliceStates(axis, offset, kept, cells[reached], shape, low, cell)


def on_slice(loaded: list[LoadedFeature], cut: SliceStates, truth_of: str | None) -> FeatureView:
    """A learned feature on a slice's reachable cells (and the ground truth ``truth_of`` there when given)."""
    points, learned = _ee(cut.states), _values(loaded, cut.states)
    truth = None if truth_of is None else evaluate_gt(truth_of, torch.as_tensor(cut.states.x), cut.states.layout)
    return FeatureView(points, learned, None if truth is None else truth.numpy(), None, len(loaded))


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
