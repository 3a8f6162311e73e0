"""The states artefact: building it from traces (the states stage), writing it, and reading it back.

Every later stage reads raw states through :func:`read_states` (learning, test sets, apply,
evaluation, the URDF check), so the matrix, its layout and its trace keys are decoded in one place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import torch

from ferlctl.errors import ArtefactError, KinematicsError
from ferlctl.kinematics.layout import RawStateBuilder, StateLayout
from ferlctl.progress import SILENT
from ferlctl.vocabulary import Precision

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.kinematics.model import RobotModel
    from ferlctl.progress import Progress
    from ferlctl.scene import Objects, Scene

STATES_SCHEMA = "ferlctl.states"


@dataclass
class StatesResult:
    """Raw states with their keys, and the metadata every later stage reads."""

    table: pa.Table
    metadata: dict[str, Any]


@dataclass
class States:
    """A states artefact read back: the (N, D) float64 matrix in layout order, its trace keys and metadata."""

    x: np.ndarray
    layout: StateLayout
    trace: np.ndarray
    step: np.ndarray
    meta: dict[str, Any]
    where: str

    def column(self, name: str) -> np.ndarray:
        """One column by name."""
        return self.x[:, self.layout.columns.index(name)]

    def select(self, columns: list[str]) -> np.ndarray:
        """The named columns (N, len(columns)), stored or derived, with a one-line error when one is missing."""
        missing = self.layout.missing(columns)
        if missing:
            msg = f"{self.where}: lacks column(s) {', '.join(missing[:5])}"
            raise ArtefactError(msg)
        return self.layout.picker(columns).array(self.x)


def states_document(layout: StateLayout, model: RobotModel, dtype: Precision, objects: Objects) -> dict[str, Any]:
    """The ``states`` metadata entry: schema, layout, robot, precision and scene."""
    return {
        "schema": STATES_SCHEMA,
        "schema_version": 1,
        "layout": layout.to_json(),
        "robot": robot_json(model),
        "dtype": str(dtype),
        "scene": {n: list(p) for n, p in objects.items()},
    }


def states_table(
    layout: StateLayout, x: np.ndarray, trace: pa.Array | np.ndarray, step: pa.Array | np.ndarray
) -> pa.Table:
    """Rows of raw states keyed by trace and step, one column per layout column."""
    columns = {"trace": trace, "step": step}
    columns |= {name: pa.array(x[:, i]) for i, name in enumerate(layout.columns)}
    return pa.table(columns)


def read_states(path: Path, kind: str = "states") -> States:
    """Read a states artefact (or a test set), validated: every layout column present and finite."""
    from ferlctl.artefacts import column_array, read_table, require_columns

    table, meta = read_table(path, kind, "testset")  # a test set's schema: a states artefact's, traces optional
    layout = StateLayout.from_json(meta["states"]["layout"])
    if layout.columns != meta["states"]["layout"]["columns"]:
        msg = f"{path}: states.layout.columns: expected the columns of its joints, frames and objects"
        raise ArtefactError(msg)
    require_columns(table, [*layout.columns, "trace", "step"], path, kind)
    x = np.column_stack([column_array(table, c, path) for c in layout.columns]).astype(np.float64)
    if "dataset" in meta and meta["dataset"]["state_count"] != table.num_rows:
        msg = f"{path}: dataset.state_count: expected {table.num_rows} (the rows), got {meta['dataset']['state_count']}"
        raise ArtefactError(msg)
    return States(x, layout, column_array(table, "trace", path), column_array(table, "step", path), meta, str(path))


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
    if not names:  # a robot with no scene objects: states without object columns
        return names, positions
    for k, trace in enumerate(traces):
        merged = {**(scene.objects if scene else {}), **{n: tuple(v) for n, v in trace.get("objects", {}).items()}}
        lacking = [n for n in names if n not in merged]
        if lacking:
            msg = f"{where}: trace {trace['trace']} has no position for {', '.join(lacking)}; give a `scene`"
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
    dtype: Precision = Precision.float64,
    progress: Progress = SILENT,
) -> StatesResult:
    """Raw states of every row of a traces table, keyed by its trace/step columns."""
    dataset, traces = meta["dataset"], meta["traces"]
    check_joints(model, list(dataset["joints"]), where)
    if not table.num_rows:  # an empty states file would only fail later, far from its cause
        msg = f"{where}: holds no rows; there are no states to compute"
        raise KinematicsError(msg)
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
    progress.start("kinematics", len(q))
    states = builder.build(q, objects, dtype=getattr(torch, dtype), progress=progress.advance)
    metadata = {
        "states": states_document(builder.layout, model, dtype, scene.objects if scene else {}),
        "dataset": dataset,
        "traces": traces,
    }
    return StatesResult(states_table(builder.layout, states, frame.column("trace"), frame.column("step")), metadata)


def robot_json(model: RobotModel) -> dict[str, Any]:
    """How a robot model is recorded in artefacts."""
    return {"name": model.name, "source": model.source, "urdf_sha256": model.urdf_sha256, "ee_frame": model.ee_frame}
