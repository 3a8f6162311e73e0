"""Start-goal pairs: uniform joint configurations kept when the end effector moves far enough.

The authors' ``generate_rand_start_goal`` draws start and goal uniformly in [0, 2pi)^7 and keeps the
pair when the EE positions of start and goal are more than 0.7 m apart. Here candidates are drawn in
fixed-size batches from ``numpy.random.default_rng(seed)`` and tested at once, so the pairs depend
only on (robot, seed, filters) and the first n of a larger request are the n of a smaller one. By
default both ends must also satisfy the table constraint (EE z >= -0.1016 m): a plan cannot hold the
constraint at an end that violates it (``min_height=None`` keeps the authors' unfiltered draw).
Angles are in ferlctl's joint convention (see :mod:`ferlctl.planning.optimizer`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import torch

from ferlctl import runtime
from ferlctl.artefacts import read_table, write_table
from ferlctl.errors import ArtefactError, KinematicsError, UsageError
from ferlctl.planning.problem import JOINT_CONVENTION, TABLE_LIMIT

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.kinematics.model import RobotModel

PAIRS_SCHEMA = "ferlctl.pairs"
MIN_DISTANCE = 0.7
_BATCH = 1024
_MAX_DRAWS = 1 << 22


@dataclass
class Pairs:
    """Start and goal configurations (B, J) in rad, joint names, and the EE distance of each pair (m)."""

    starts: np.ndarray
    goals: np.ndarray
    joints: list[str]
    distance: np.ndarray

    def __post_init__(self) -> None:
        for name, q in (("starts", self.starts), ("goals", self.goals)):
            if q.ndim != 2 or q.shape[1] != len(self.joints):
                msg = f"pairs: {name} must have shape (B, {len(self.joints)}), got {q.shape}"
                raise KinematicsError(msg)
            if not np.isfinite(q).all():
                msg = f"pairs: {name} row {int(np.argwhere(~np.isfinite(q))[0][0])} holds a non-finite angle"
                raise KinematicsError(msg)
        if self.starts.shape != self.goals.shape:
            msg = f"pairs: {len(self.starts)} starts but {len(self.goals)} goals"
            raise KinematicsError(msg)


def ee_positions(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """(B, 3) end-effector positions in float64."""
    with torch.no_grad():
        _, positions = model.frames(torch.as_tensor(q, dtype=torch.float64), [model.ee_frame])
    result: np.ndarray = positions[:, 0].numpy()
    return result


def pairs_from_arrays(model: RobotModel, starts: np.ndarray, goals: np.ndarray, *, table: bool = True) -> Pairs:
    """Pairs from given configurations (rad), with their EE distances; every end must lie within the robot's
    joint limits and, with ``table``, keep the EE above the table limit (a plan cannot hold it at its ends)."""
    s, g = np.atleast_2d(np.asarray(starts, np.float64)), np.atleast_2d(np.asarray(goals, np.float64))
    Pairs(s, g, list(model.joint_names), np.zeros(len(s)))  # shapes and finiteness, before the kinematics
    ends = {"starts": ee_positions(model, s), "goals": ee_positions(model, g)}
    for name, q in (("starts", s), ("goals", g)):
        model.check_limits(q, name)
        low = np.flatnonzero(ends[name][:, 2] < TABLE_LIMIT)
        if table and len(low):
            z = ends[name][low[0], 2]
            msg = f"{name} row {low[0]}: the end effector is at z = {z:.3f} m, below the table limit {TABLE_LIMIT} m"
            raise KinematicsError(msg)
    distance = np.linalg.norm(ends["starts"] - ends["goals"], axis=1)
    return Pairs(s, g, list(model.joint_names), distance)


#: Peak memory per pair while pairs are drawn and checked (measured 1.9 kB for 7 joints: both ends' kinematics,
#: with a margin).
BYTES_PER_PAIR = 4096


def generate_pairs(
    model: RobotModel,
    count: int,
    *,
    seed: int,
    min_distance: float = MIN_DISTANCE,
    min_height: float | None = TABLE_LIMIT,
    low: float = 0.0,
    high: float = 2.0 * math.pi,
) -> Pairs:
    """``count`` uniform pairs whose EE moves more than ``min_distance`` m, both ends at z >= ``min_height``."""
    if count < 1:
        msg = f"count {count}: generate at least one pair"
        raise UsageError(msg)
    runtime.ensure_fits(count, BYTES_PER_PAIR, "start-goal pairs", parameter="count")
    if not (math.isfinite(min_distance) and min_distance >= 0 and math.isfinite(low) and high > low):
        msg = f"min_distance {min_distance}, joint range [{low}, {high}): need min_distance >= 0 and high > low"
        raise UsageError(msg)
    rng = np.random.default_rng(seed)
    joints = len(model.joint_names)
    kept: list[np.ndarray] = []
    have = drawn = 0
    while have < count:
        if drawn >= _MAX_DRAWS:
            msg = f"only {have} of {count} pairs after {drawn} draws: min_distance {min_distance} m is too strict"
            raise UsageError(msg)
        draw = rng.uniform(low, high, size=(_BATCH, 2, joints))
        drawn += _BATCH
        ends = ee_positions(model, draw.reshape(-1, joints)).reshape(_BATCH, 2, 3)
        keep = np.linalg.norm(ends[:, 0] - ends[:, 1], axis=1) > min_distance
        if min_height is not None:
            keep &= (ends[:, :, 2] >= min_height).all(1)
        kept.append(draw[keep])
        have += int(keep.sum())
    chosen = np.concatenate(kept)[:count]
    return pairs_from_arrays(model, chosen[:, 0], chosen[:, 1], table=min_height is not None)


def _columns(joints: list[str]) -> list[str]:
    return [f"start.{j}" for j in joints] + [f"goal.{j}" for j in joints]


def write_pairs(path: Path, pairs: Pairs, record: dict[str, Any]) -> None:
    """The pairs Parquet (schemas/trajectories.md): ``pair``, ``start.<joint>``, ``goal.<joint>``,
    ``distance``; ``record`` is the provenance (``ferlctl.artefacts.provenance("pairs", ...)``)."""
    columns: dict[str, Any] = {"pair": pa.array(np.arange(len(pairs.starts), dtype=np.int32))}
    values = np.concatenate([pairs.starts, pairs.goals], axis=1)
    for i, name in enumerate(_columns(pairs.joints)):
        columns[name] = pa.array(values[:, i])
    columns["distance"] = pa.array(pairs.distance)
    meta = {
        "pairs": {
            "schema": PAIRS_SCHEMA,
            "schema_version": 1,
            "joints": pairs.joints,
            "units": "rad",
            "convention": JOINT_CONVENTION,
            "count": len(pairs.starts),
        },
        "provenance": record,
    }
    write_table(path, pa.table(columns), meta)


def read_pairs(path: Path) -> Pairs:
    """Read a pairs Parquet back (checks columns and finiteness)."""
    table, meta = read_table(path, "pairs", "pairs")
    joints = [str(j) for j in meta["pairs"]["joints"]]
    if meta["pairs"]["count"] != table.num_rows:
        msg = f"{path}: pairs.count: expected {table.num_rows} (the rows), got {meta['pairs']['count']}"
        raise ArtefactError(msg)
    starts = np.column_stack([table.column(f"start.{j}").to_numpy() for j in joints]).astype(np.float64)
    goals = np.column_stack([table.column(f"goal.{j}").to_numpy() for j in joints]).astype(np.float64)
    try:
        return Pairs(starts, goals, joints, table.column("distance").to_numpy().astype(np.float64))
    except KinematicsError as err:
        msg = f"{path}: {err}"
        raise ArtefactError(msg) from None
