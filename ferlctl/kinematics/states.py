"""The states stage (traces -> raw states) and the URDF check against recorded frames."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import torch

from ferlctl.errors import KinematicsError
from ferlctl.kinematics.layout import RawStateBuilder, StateLayout

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    from ferlctl.kinematics.model import RobotModel
    from ferlctl.scene import Scene

STATES_SCHEMA = "ferlctl.states"


@dataclass
class StatesResult:
    """Raw states with their keys, and the metadata every later stage reads."""

    table: pa.Table
    metadata: dict[str, Any]


def check_joints(model: RobotModel, joints: list[str], where: str) -> None:
    """The traces' joints must be exactly the chain's joints (order may differ)."""
    missing = [j for j in model.joint_names if j not in joints]
    extra = [j for j in joints if j not in model.joint_names]
    if missing or extra:
        parts = [
            f"missing {', '.join(missing)}" if missing else "",
            f"not in the URDF {', '.join(extra)}" if extra else "",
        ]
        msg = f"{where}: joints do not match {model.source}: {'; '.join(p for p in parts if p)}"
        raise KinematicsError(msg)


def object_positions(
    traces: list[dict[str, Any]], scene: Scene | None, dataset_objects: list[str], where: str
) -> tuple[list[str], np.ndarray]:
    """Object order (scene first) and per-trace positions (N, O, 3): the traces' overrides win."""
    first = list(scene.objects) if scene else list(dataset_objects)
    names = list(dict.fromkeys([*first, *(n for t in traces for n in t.get("objects", {}))]))
    positions = np.empty((len(traces), len(names), 3))
    for k, trace in enumerate(traces):
        merged = {**(scene.objects if scene else {}), **{n: tuple(v) for n, v in trace.get("objects", {}).items()}}
        lacking = [n for n in names if n not in merged]
        if lacking:
            msg = f"{where}: trace {trace['trace']} has no position for {', '.join(lacking)}; give --scene"
            raise KinematicsError(msg)
        positions[k] = [merged[n] for n in names]
    return names, positions


def build_states(
    table: pa.Table,
    meta: dict[str, Any],
    model: RobotModel,
    scene: Scene | None,
    *,
    where: str,
    dtype: torch.dtype = torch.float64,
    progress: Callable[[int], None] | None = None,
) -> StatesResult:
    """Raw states of every row of a traces table, keyed by its trace/step columns."""
    dataset, traces = meta["dataset"], meta["traces"]
    check_joints(model, list(dataset["joints"]), where)
    frame = table.select(["trace", "step", *model.joint_names])
    q = np.column_stack([frame.column(j).to_numpy() for j in model.joint_names]).astype(np.float64)
    if not np.isfinite(q).all():
        row = int(np.argwhere(~np.isfinite(q))[0][0])
        msg = f"{where}: row {row} has a non-finite joint angle"
        raise KinematicsError(msg)
    names, per_trace = object_positions(traces, scene, dataset.get("objects", []), where)
    trace_ids = frame.column("trace").to_numpy()
    known = np.array([int(t["trace"]) for t in traces], dtype=np.int64)
    unknown = sorted(set(np.unique(trace_ids).tolist()) - set(known.tolist()))
    if unknown:
        msg = f"{where}: rows of trace(s) {unknown} have no entry in the traces metadata"
        raise KinematicsError(msg)
    order = np.argsort(known)
    entry = order[np.searchsorted(known, trace_ids, sorter=order)]  # metadata entry of every row
    objects = per_trace[entry] if len(trace_ids) else None
    builder = RawStateBuilder(model, names)
    states = builder.build(q, objects, dtype=dtype, progress=progress)
    columns = {"trace": frame.column("trace"), "step": frame.column("step")}
    columns |= {name: pa.array(states[:, i]) for i, name in enumerate(builder.layout.columns)}
    metadata = {
        "states": {
            "schema": STATES_SCHEMA,
            "schema_version": 1,
            "layout": builder.layout.to_json(),
            "robot": robot_json(model),
            "dtype": str(dtype).removeprefix("torch."),
            "scene": {n: list(p) for n, p in (scene.objects.items() if scene else [])},
        },
        "dataset": dataset,
        "traces": traces,
    }
    return StatesResult(pa.table(columns), metadata)


def robot_json(model: RobotModel) -> dict[str, Any]:
    """How a robot model is recorded in artefacts."""
    return {"name": model.name, "source": model.source, "urdf_sha256": model.urdf_sha256, "ee_frame": model.ee_frame}


@dataclass
class FrameError:
    """Largest error of one frame against recorded frames."""

    frame: str
    rotation: float
    position: float


def check_against(model: RobotModel, recorded: np.ndarray, dtype: torch.dtype) -> list[FrameError]:
    """Per-frame max abs error of the model against rows laid out as angles, rotations, positions."""
    joints, frames = len(model.joint_names), len(model.frame_names)
    needed = joints + 12 * frames
    if recorded.ndim != 2 or recorded.shape[1] < needed:
        msg = f"recorded rows need {needed} columns (angles, 9 rotation and 3 position entries per frame)"
        raise KinematicsError(msg)
    with torch.no_grad():
        rotations, positions = model.frames(torch.as_tensor(recorded[:, :joints], dtype=dtype))
    rot_err = np.abs(
        rotations.double().numpy().reshape(len(recorded), frames, 9)
        - recorded[:, joints : joints + 9 * frames].reshape(-1, frames, 9)
    ).max(axis=(0, 2))
    pos_err = np.abs(positions.double().numpy() - recorded[:, joints + 9 * frames : needed].reshape(-1, frames, 3))
    return [
        FrameError(f, float(r), float(p))
        for f, r, p in zip(model.frame_names, rot_err, pos_err.max(axis=(0, 2)), strict=True)
    ]


def load_recorded_frames(path: Path, model: RobotModel) -> np.ndarray:
    """Recorded frames from a FERL ``.npz`` (rows: angles, rotations, positions[, objects]) or a states Parquet."""
    from ferlctl.artefacts import read_table

    needed = len(model.joint_names) + 12 * len(model.frame_names)
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as archive:
                rows = np.concatenate([np.atleast_2d(archive[k]) for k in sorted(archive.files)])
        except (OSError, ValueError) as err:
            msg = f"{path}: not a readable .npz of recorded frames ({err})"
            raise KinematicsError(msg) from None
        if rows.shape[1] < needed:
            need = f"{model.source} needs {needed} (angles, rotations, positions)"
            msg = f"{path}: rows have {rows.shape[1]} columns; {need}"
            raise KinematicsError(msg)
        return rows[:, :needed]
    table, meta = read_table(path, "states", ("states",))
    layout = StateLayout.from_json(meta["states"]["layout"])
    if list(layout.joints) != model.joint_names or list(layout.frames) != model.frame_names:
        msg = f"{path}: its joints/frames differ from {model.source}"
        raise KinematicsError(msg)
    columns = layout.columns[: len(layout.joints) + 12 * len(layout.frames)]
    return np.column_stack([table.column(c).to_numpy() for c in columns])
