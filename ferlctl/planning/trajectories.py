"""The trajectories Parquet (schemas/trajectories.md): one row per (pair, waypoint), per-pair costs alongside.

Columns: ``pair`` and ``waypoint`` (int32), ``t`` (s), one column per joint (rad, ferlctl convention),
then per-pair values repeated on each of the pair's rows (run-length encoded by Parquet, so nearly
free): ``cost.<term>`` for every reward term, ``total``, ``objective``, ``violation_m``, ``iterations``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from ferlctl.artefacts import read_table, write_table
from ferlctl.errors import ArtefactError
from ferlctl.planning.problem import JOINT_CONVENTION

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.planning.optimizer import PlanResult, Scores

TRAJECTORIES_SCHEMA = "ferlctl.trajectories"


@dataclass
class Trajectories:
    """Trajectories read back: waypoints (B, N, J), times (N,), per-term costs (B, K) and totals (B,)."""

    waypoints: np.ndarray
    times: np.ndarray
    joints: list[str]
    terms: list[str]
    costs: np.ndarray
    total: np.ndarray
    objective: np.ndarray
    violation: np.ndarray
    meta: dict[str, Any]


def write_trajectories(
    path: Path, joints: list[str], plan: PlanResult, scores: Scores, details: dict[str, Any], record: dict[str, Any]
) -> None:
    """Write plans and their scores; ``details`` (reward terms, problem, solver) goes into the metadata,
    ``record`` is the provenance."""
    b, n, j = plan.waypoints.shape
    columns: dict[str, Any] = {
        "pair": pa.array(np.repeat(np.arange(b, dtype=np.int32), n)),
        "waypoint": pa.array(np.tile(np.arange(n, dtype=np.int32), b)),
        "t": pa.array(np.tile(plan.times, b)),
    }
    flat = plan.waypoints.reshape(b * n, j)
    for i, name in enumerate(joints):
        columns[name] = pa.array(flat[:, i])
    for k, name in enumerate(scores.names):
        columns[f"cost.{name}"] = pa.array(np.repeat(scores.costs[:, k], n))
    columns["total"] = pa.array(np.repeat(scores.total, n))
    columns["objective"] = pa.array(np.repeat(plan.objective, n))
    columns["violation_m"] = pa.array(np.repeat(plan.violation, n))
    columns["iterations"] = pa.array(np.repeat(plan.iterations.astype(np.int32), n))
    meta = {
        "trajectories": {
            "schema": TRAJECTORIES_SCHEMA,
            "schema_version": 1,
            "joints": joints,
            "units": "rad",
            "convention": JOINT_CONVENTION,
            "pairs": b,
            "waypoints": n,
            "terms": scores.names,
            **details,
        },
        "provenance": record,
    }
    write_table(path, pa.table(columns), meta)


def read_trajectories(path: Path) -> Trajectories:
    """Read a trajectories Parquet back into arrays (rows may come in any order)."""
    table, meta = read_table(path, "trajectories", "trajectories")
    info = meta["trajectories"]
    joints, terms = [str(x) for x in info["joints"]], [str(x) for x in info["terms"]]
    b, n = int(info["pairs"]), int(info["waypoints"])
    if table.num_rows != b * n:  # the schema requires the columns; it cannot count rows
        msg = f"{path}: expected {b * n} rows"
        raise ArtefactError(msg)
    order = np.lexsort((table.column("waypoint").to_numpy(), table.column("pair").to_numpy()))

    def column(name: str) -> np.ndarray:
        values: np.ndarray = table.column(name).to_numpy()[order]
        return values

    waypoints = np.stack([column(j) for j in joints], axis=1).reshape(b, n, len(joints))
    first = np.arange(b) * n
    costs = np.stack([column(f"cost.{t}")[first] for t in terms], axis=1) if terms else np.zeros((b, 0))
    return Trajectories(
        waypoints,
        column("t")[:n],
        joints,
        terms,
        costs,
        column("total")[first],
        column("objective")[first],
        column("violation_m")[first],
        meta,
    )
