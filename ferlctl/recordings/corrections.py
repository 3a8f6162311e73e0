"""Correction recordings (schemas/corrections.md): the tracked arm, its sensed joint torques, the plans.

A person pushes the arm while it executes a plan. The recording holds ``sensor_msgs/JointState`` with
``position`` and ``effort`` (sensed joint torques, N m), each plan the robot starts executing as a
``trajectory_msgs/JointTrajectory`` on ``/ferl/plan`` (header stamp = the moment execution starts),
and optional JSON annotations (``{"event": "correction_session", "torque_baseline": [...]}``).
A push is a run of samples whose torque minus the baseline exceeds the per-joint threshold on some
joint while a plan executes (the authors' ``INTERACTION_TORQUE_EPSILON`` test); its torque samples
are u_H. Recordings are opened through the same registry as every other; ``writers`` writes this
layout for the simulated person and the tests, ``corrections_parquet`` is the artefact ``ingest`` makes.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.errors import RecordingError, UsageError
from ferlctl.recordings.decode import LayoutError, decode_bulk
from ferlctl.recordings.joints import JOINT_STATE, extract_joints
from ferlctl.recordings.options import AUTHORS_BASELINE, AUTHORS_EPSILON, PLAN_TOPIC, CorrectionOptions
from ferlctl.recordings.registry import open_recording
from ferlctl.vocabulary import Units

__all__ = ["AUTHORS_BASELINE", "AUTHORS_EPSILON", "PLAN_TOPIC", "CorrectionOptions"]  # re-exported

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from ferlctl.recordings.recording import TopicData

SESSION_EVENT = "correction_session"


@dataclass
class Plan:
    """A plan the robot executed: waypoints (N, J) rad at ``times`` (N,) s after ``start_ns``."""

    waypoints: np.ndarray
    times: np.ndarray
    start_ns: int


@dataclass
class Push:
    """One push: torque samples u_H (S, J) N m (baseline removed) at ``times`` (S,) s after the plan started."""

    times: np.ndarray
    torques: np.ndarray
    start_ns: int
    plan: Plan | None


@dataclass
class Correction:
    """A correction recording read back: the tracked arm (M samples), its torques, plans and pushes."""

    path: Path
    joints: list[str]
    times_ns: np.ndarray
    positions: np.ndarray
    efforts: np.ndarray
    baseline: np.ndarray
    plans: list[Plan]
    pushes: list[Push]
    session: dict[str, Any] = field(default_factory=dict)
    epsilon: np.ndarray = field(default_factory=lambda: np.asarray(AUTHORS_EPSILON))


def _field(message: Any, name: str) -> Any:
    return message[name] if isinstance(message, dict) else getattr(message, name)


def _nanoseconds(stamp: Any) -> int:
    """Nanoseconds of a Time/Duration message (or its JSON dict, ``nanosec`` or ROS1's ``nsec``)."""
    if isinstance(stamp, dict):
        return int(stamp["sec"]) * 1_000_000_000 + int(stamp["nanosec"] if "nanosec" in stamp else stamp["nsec"])
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def read_efforts(data: TopicData, names: list[str], path: Path) -> np.ndarray:
    """(M, J) ``effort`` of JointState messages in the order of ``names``; raises when a message lacks them."""
    if data.info.encoding == "json":
        rows = []
        for i, raw in enumerate(data.raws):
            message = data.decode_one(raw)
            lookup = dict(zip(message["name"], message.get("effort", []), strict=False))
            if any(n not in lookup for n in names):
                msg = f"{path}: {data.info.topic} message {i} has no effort for every joint"
                raise RecordingError(msg)
            rows.append([lookup[n] for n in names])
        return np.asarray(rows, dtype=np.float64).reshape(len(data.raws), len(names))
    assert data.typestore is not None
    try:
        groups = decode_bulk(data.typestore, data.info.msgtype, data.raws, data.info.encoding)
    except LayoutError as err:
        msg = f"{path}: {data.info.topic}: {err}"
        raise RecordingError(msg) from None
    efforts = np.empty((len(data.raws), len(names)))
    for group in groups:
        own = [group.layout.strings[f"name[{i}]"] for i in range(group.layout.sequence_lengths["name"])]
        if group.layout.leaves["effort"].count != len(own):
            msg = f"{path}: {data.info.topic} message {int(group.indices[0])} has no effort for every joint"
            raise RecordingError(msg)
        efforts[group.indices] = group.values("effort")[:, [own.index(n) for n in names]]
    return efforts


def _plans(data: TopicData, names: list[str], path: Path) -> list[Plan]:
    plans = []
    for raw, logged in zip(data.raws, data.log_times.tolist(), strict=True):
        message = data.decode_one(raw)
        joints = [str(n) for n in _field(message, "joint_names")]
        if sorted(joints) != sorted(names):
            msg = f"{path}: a plan on {data.info.topic} names joints {', '.join(joints)}, not the tracked ones"
            raise RecordingError(msg)
        points = list(_field(message, "points"))
        waypoints = np.asarray([list(_field(p, "positions")) for p in points], dtype=np.float64)
        times = np.asarray([_nanoseconds(_field(p, "time_from_start")) for p in points], dtype=np.float64) / 1e9
        if len(points) < 2 or waypoints.shape[1] != len(names) or np.any(np.diff(times) <= 0):
            msg = f"{path}: a plan on {data.info.topic} needs 2+ points with increasing times and every joint"
            raise RecordingError(msg)
        stamp = _nanoseconds(_field(_field(message, "header"), "stamp"))
        plans.append(Plan(waypoints[:, [joints.index(n) for n in names]], times, stamp or int(logged)))
    return plans


def _session(data: TopicData | None) -> dict[str, Any]:
    """The ``correction_session`` annotation (the last one), or {}."""
    if data is None:
        return {}
    session: dict[str, Any] = {}
    for raw in data.raws:
        try:
            event = json.loads(str(_field(data.decode_one(raw), "data")))
        except json.JSONDecodeError:
            continue  # free-text annotations are not ours
        if isinstance(event, dict) and event.get("event") == SESSION_EVENT:
            session = event
    return session


def _vector(values: Sequence[float] | None, joints: int, what: str) -> np.ndarray:
    array = np.zeros(joints) if values is None else np.asarray(values, dtype=np.float64)
    if array.shape != (joints,) or not np.isfinite(array).all():
        raise UsageError(f"needs {joints} finite values", parameter=what, value=values)
    return array


def _pushes(times: np.ndarray, torques: np.ndarray, epsilon: np.ndarray, plans: list[Plan]) -> list[Push]:
    """Runs of above-threshold samples inside a plan's execution (the whole recording without plans)."""
    starts = np.asarray([p.start_ns for p in plans], dtype=np.int64)
    ends = starts + np.asarray([round(p.times[-1] * 1e9) for p in plans], dtype=np.int64)
    owner = np.searchsorted(starts, times, side="right") - 1 if plans else np.zeros(len(times), np.int64)
    executing = (owner >= 0) & (times <= ends[np.maximum(owner, 0)]) if plans else np.ones(len(times), bool)
    active = executing & (np.abs(torques) > epsilon).any(1)
    continues = np.concatenate([[False], active[:-1] & (owner[1:] == owner[:-1])])  # a replan starts a new push
    labels = np.cumsum(active & ~continues)
    origin = starts[np.maximum(owner, 0)] if plans else np.full(len(times), times[0])
    pushes = []
    for label in range(1, int(labels[-1]) + 1 if len(labels) else 1):
        run = np.flatnonzero(active & (labels == label))
        plan = plans[int(owner[run[0]])] if plans else None
        pushes.append(Push((times[run] - origin[run]) / 1e9, torques[run], int(times[run[0]]), plan))
    return pushes


def read_correction(path: Path, options: CorrectionOptions | None = None) -> Correction:
    """Read a correction recording: the tracked joints and torques, the plans, and every push."""
    options = options or CorrectionOptions()
    recording = open_recording(path, options.fmt)
    joint_topics = sorted(t for t, i in recording.topics.items() if i.msgtype == JOINT_STATE and i.count)
    topic = options.topic or (joint_topics[0] if len(joint_topics) == 1 else None)
    if topic is None or topic not in recording.topics:
        listed = ", ".join(joint_topics) or "none"
        msg = f"{path}: name the JointState topic with `topic` (JointState topics: {listed})"
        raise UsageError(msg)
    wanted = [topic] + [t for t in (options.plan_topic, options.annotations) if recording.topics.get(t)]
    data = recording.read(wanted).data
    samples = extract_joints(data[topic], path, fields=None, units=Units.rad)
    efforts = read_efforts(data[topic], samples.names, path)
    times = samples.header_times if samples.header_times is not None else samples.log_times
    plans = (
        sorted(_plans(data[options.plan_topic], samples.names, path), key=lambda p: p.start_ns)
        if (options.plan_topic in data)
        else []
    )
    session = _session(data.get(options.annotations))
    joints = len(samples.names)
    baseline = _vector(
        options.baseline if options.baseline is not None else session.get("torque_baseline"), joints, "baseline"
    )
    epsilon = _vector(options.epsilon, joints, "epsilon")
    torques = efforts - baseline
    pushes = _pushes(times.astype(np.int64), torques, epsilon, plans)
    return Correction(path, samples.names, times, samples.positions, efforts, baseline, plans, pushes, session, epsilon)


def no_push(path: Path) -> RecordingError:
    """The error of a recording in which nobody pushed."""
    return RecordingError(f"{path}: no push above the torque thresholds while a plan executed")
