"""The corrections artefact (schemas/corrections.md): what ``ingest`` of kind corrections writes.

A Parquet of every push's torque samples, with its plans, the tracked ends and the recording's hash
in the metadata; :func:`load_correction` reads either the artefact or the recording itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from ferlctl.errors import ArtefactError
from ferlctl.recordings.corrections import Correction, Plan, Push, no_push, read_correction

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.recordings.options import CorrectionOptions

#: Schema name of the corrections artefact's facts (metadata ``ferlctl.corrections``).
CORRECTIONS_SCHEMA = "ferlctl.corrections"
CORRECTIONS_VERSION = 1


@dataclass
class CorrectionsArtefact:
    """A correction recording as an artefact: one row per torque sample, the facts and the plans (metadata)."""

    table: pa.Table
    facts: dict[str, Any]
    plans: list[dict[str, Any]]
    inputs: list[Path]


def corrections_artefact(path: Path, options: CorrectionOptions | None = None) -> CorrectionsArtefact:
    """Read one correction recording into the corrections artefact; a recording without a push is refused."""
    correction = read_correction(path, options)
    if not correction.pushes:
        raise no_push(path)
    index = {id(p): i for i, p in enumerate(correction.plans)}
    sizes = [len(p.times) for p in correction.pushes]
    columns: dict[str, Any] = {
        "push": pa.array(np.repeat(np.arange(len(sizes), dtype=np.int32), sizes)),
        "plan": pa.array(
            np.repeat([index[id(p.plan)] if p.plan is not None else -1 for p in correction.pushes], sizes).astype(
                np.int32
            )
        ),
        "stamp_ns": pa.array(
            np.concatenate(
                [p.start_ns + np.round((p.times - p.times[0]) * 1e9).astype(np.int64) for p in correction.pushes]
            )
        ),
        "time_s": pa.array(np.concatenate([p.times for p in correction.pushes])),
    }
    torques = np.concatenate([p.torques for p in correction.pushes])
    columns.update({name: pa.array(torques[:, j]) for j, name in enumerate(correction.joints)})
    facts = {
        "schema": CORRECTIONS_SCHEMA,
        "schema_version": CORRECTIONS_VERSION,
        "source": str(path),
        "joints": list(correction.joints),
        "units": {"torque": "N m", "angle": "rad", "time_s": "s since the push's plan started"},
        "baseline": correction.baseline.tolist(),
        "epsilon": correction.epsilon.tolist(),
        "push_count": len(sizes),
        "sample_count": int(sum(sizes)),
        "push_starts_ns": [p.start_ns for p in correction.pushes],
        "tracked": {
            "start_ns": int(correction.times_ns[0]),
            "end_ns": int(correction.times_ns[-1]),
            "start": correction.positions[0].tolist(),
            "end": correction.positions[-1].tolist(),
        },
        "session": correction.session,
    }
    plans = [
        {"start_ns": p.start_ns, "times": p.times.tolist(), "waypoints": p.waypoints.tolist()} for p in correction.plans
    ]
    return CorrectionsArtefact(pa.table(columns), facts, plans, [path])


def _artefact_plan(raw: Any, joints: int, where: str) -> Plan:
    try:
        plan = Plan(
            np.asarray(raw["waypoints"], dtype=np.float64),
            np.asarray(raw["times"], dtype=np.float64),
            int(raw["start_ns"]),
        )
    except (KeyError, TypeError, ValueError):
        msg = f"{where}: a plan needs start_ns, times and waypoints"
        raise ArtefactError(msg) from None
    if plan.waypoints.shape != (len(plan.times), joints) or len(plan.times) < 2 or np.any(np.diff(plan.times) <= 0):
        msg = f"{where}: a plan needs 2+ waypoints of {joints} joints at increasing times"
        raise ArtefactError(msg)
    return plan


def read_corrections(path: Path) -> Correction:
    """A corrections artefact read back as the :class:`Correction` it was made from (the tracked arm reduced
    to its first and last configurations, which is what a push without a plan needs)."""
    from ferlctl.artefacts import read_table

    table, meta = read_table(path, "corrections", "corrections")
    facts, raw_plans = meta["corrections"], meta["plans"]
    if not isinstance(facts, dict) or facts.get("schema") != CORRECTIONS_SCHEMA or not isinstance(raw_plans, list):
        msg = f"{path}: not a ferlctl corrections artefact"
        raise ArtefactError(msg)
    joints = [str(j) for j in facts["joints"]]  # the schema requires them and their columns
    plans = [_artefact_plan(p, len(joints), str(path)) for p in raw_plans]
    push, owner = table["push"].to_numpy(), table["plan"].to_numpy()
    times, stamps = table["time_s"].to_numpy(), table["stamp_ns"].to_numpy()
    torques = np.stack([table[j].to_numpy() for j in joints], 1).astype(np.float64)
    if len(push) == 0 or np.any(np.diff(push) < 0) or not np.isfinite(torques).all() or owner.max() >= len(plans):
        msg = f"{path}: the corrections table holds no push, pushes out of order, unknown plans or non-finite torques"
        raise ArtefactError(msg)
    starts = np.flatnonzero(np.diff(push, prepend=-1))
    pushes = [
        Push(times[run], torques[run], int(stamps[run[0]]), plans[int(owner[run[0]])] if owner[run[0]] >= 0 else None)
        for run in np.split(np.arange(len(push)), starts[1:])
    ]
    tracked = facts.get("tracked", {})
    try:
        ends = np.asarray([tracked["start"], tracked["end"]], dtype=np.float64).reshape(2, len(joints))
        ends_ns = np.asarray([tracked["start_ns"], tracked["end_ns"]], dtype=np.int64)
        baseline = np.asarray(facts["baseline"], dtype=np.float64).reshape(len(joints))
        epsilon = np.asarray(facts["epsilon"], dtype=np.float64).reshape(len(joints))
    except (KeyError, TypeError, ValueError):
        msg = f"{path}: the corrections facts need the tracked start and end, the baseline and the thresholds"
        raise ArtefactError(msg) from None
    session = facts.get("session") if isinstance(facts.get("session"), dict) else {}
    efforts = np.empty((0, len(joints)))
    return Correction(path, joints, ends_ns, ends, efforts, baseline, plans, pushes, session or {}, epsilon)


def is_corrections_artefact(path: Path) -> bool:
    """Whether ``path`` is a Parquet file holding corrections facts (rather than a recording)."""
    import pyarrow.parquet as pq

    if not (path.is_file() and path.suffix == ".parquet"):
        return False
    try:
        metadata = pq.read_schema(path).metadata or {}
    except (OSError, pa.ArrowException):
        return False
    return b"ferlctl.corrections" in metadata


def load_correction(path: Path, options: CorrectionOptions | None = None) -> Correction:
    """A correction from a corrections artefact (``ingest`` of kind corrections) or straight from a recording."""
    if path.suffix == ".parquet" and path.is_file():
        if not is_corrections_artefact(path):
            msg = f"{path}: a Parquet file but no corrections artefact (ingest the recording with `kind` corrections)"
            raise ArtefactError(msg)
        return read_corrections(path)
    return read_correction(path, options)
