"""Correction recordings (schemas/corrections.md): the tracked arm, its sensed joint torques, the plans.

A person pushes the arm while it executes a plan. The recording holds ``sensor_msgs/JointState`` with
``position`` and ``effort`` (sensed joint torques, N m), each plan the robot starts executing as a
``trajectory_msgs/JointTrajectory`` on ``/ferl/plan`` (header stamp = the moment execution starts),
and optional JSON annotations (``{"event": "correction_session", "torque_baseline": [...]}``).
A push is a run of samples whose torque minus the baseline exceeds the per-joint threshold on some
joint while a plan executes (the authors' ``INTERACTION_TORQUE_EPSILON`` test); its torque samples
are u_H. The writer here produces the same layout for the simulated person and the tests.

``ingest --kind corrections`` turns a recording into a corrections artefact (schemas/corrections.md):
a Parquet of every push's torque samples, with its plans, the tracked ends and the recording's hash
in the metadata; :func:`load_correction` reads either form.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from ferlctl.errors import ArtefactError, RecordingError, UsageError
from ferlctl.recordings.containers import open_recording
from ferlctl.recordings.decode import LayoutError, decode_bulk
from ferlctl.recordings.joints import JOINT_STATE, extract_joints
from ferlctl.recordings.options import AUTHORS_BASELINE, AUTHORS_EPSILON, PLAN_TOPIC, CorrectionOptions
from ferlctl.recordings.writers import ANNOTATION_TOPIC, DEFAULT_TOPIC
from ferlctl.vocabulary import Format, Units

__all__ = ["AUTHORS_BASELINE", "AUTHORS_EPSILON", "PLAN_TOPIC", "CorrectionOptions"]  # re-exported

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from rosbags.typesys.store import Typestore

    from ferlctl.recordings.base import TopicData

TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
STRING = "std_msgs/msg/String"
SESSION_EVENT = "correction_session"
#: Schema name of the corrections artefact's facts (metadata ``ferlctl.corrections``).
CORRECTIONS_SCHEMA = "ferlctl.corrections"
CORRECTIONS_VERSION = 1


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


# ---- the corrections artefact (ingest --kind corrections) ---- #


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

    table, meta = read_table(path, "corrections", ("corrections", "plans"))
    facts, raw_plans = meta["corrections"], meta["plans"]
    if not isinstance(facts, dict) or facts.get("schema") != CORRECTIONS_SCHEMA or not isinstance(raw_plans, list):
        msg = f"{path}: not a ferlctl corrections artefact"
        raise ArtefactError(msg)
    joints = [str(j) for j in facts.get("joints", [])]
    missing = [c for c in ("push", "plan", "stamp_ns", "time_s", *joints) if c not in table.column_names]
    if not joints or missing:
        msg = f"{path}: the corrections table lacks column(s) {', '.join(missing) or 'of joints'}"
        raise ArtefactError(msg)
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


# ---- writing (the simulated person, tests) ---- #


@dataclass
class CorrectionSession:
    """What to record: tracked positions and sensed torques (M, J) at ``times_ns`` (M,), the plans the
    robot executed, JSON annotation events (time, dict) and provenance (MCAP metadata / rosbag2 custom data)."""

    joints: list[str]
    times_ns: np.ndarray
    positions: np.ndarray
    efforts: np.ndarray
    plans: list[Plan]
    events: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    provenance: dict[str, str] = field(default_factory=dict)


def _messages(store: Typestore, session: CorrectionSession) -> list[tuple[int, str, str, Any]]:
    """(time, topic, type, message) of the whole session in time order."""
    types = store.types

    def header(stamp: int) -> Any:
        time = types["builtin_interfaces/msg/Time"](sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000)
        return types["std_msgs/msg/Header"](stamp=time, frame_id="")

    def duration(seconds: float) -> Any:
        ns = round(seconds * 1e9)
        return types["builtin_interfaces/msg/Duration"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    empty = np.empty(0)
    out: list[tuple[int, str, str, Any]] = []
    for plan in session.plans:
        points = [
            types["trajectory_msgs/msg/JointTrajectoryPoint"](
                positions=q, velocities=empty, accelerations=empty, effort=empty, time_from_start=duration(t)
            )
            for q, t in zip(plan.waypoints.astype(np.float64), plan.times.tolist(), strict=True)
        ]
        message = types[TRAJECTORY](header=header(plan.start_ns), joint_names=list(session.joints), points=points)
        out.append((plan.start_ns, PLAN_TOPIC, TRAJECTORY, message))
    out += [(t, ANNOTATION_TOPIC, STRING, types[STRING](data=json.dumps(e))) for t, e in session.events]
    for stamp, q, u in zip(session.times_ns.tolist(), session.positions, session.efforts, strict=True):
        message = types[JOINT_STATE](
            header=header(stamp),
            name=list(session.joints),
            position=q.astype(np.float64),
            velocity=empty,
            effort=u.astype(np.float64),
        )
        out.append((stamp, DEFAULT_TOPIC, JOINT_STATE, message))
    return sorted(out, key=lambda m: (m[0], m[1] == DEFAULT_TOPIC))


def write_correction(path: Path, session: CorrectionSession, fmt: Format = Format.mcap) -> None:
    """Write a correction session as a ROS1 bag, a rosbag2 (mcap storage) directory or an MCAP file (CDR)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    messages = _messages(store, session)
    topics = {topic: msgtype for _, topic, msgtype, _ in messages}
    if fmt is Format.mcap:
        _write_mcap(path, store, topics, messages, session.provenance)
        return
    if fmt is Format.ros1:
        from rosbags.rosbag1 import Writer as Ros1Writer

        with Ros1Writer(path) as writer:
            connections = {t: writer.add_connection(t, m, typestore=store) for t, m in topics.items()}
            for stamp, topic, msgtype, message in messages:
                writer.write(connections[topic], stamp, store.serialize_ros1(message, msgtype))
        return
    from rosbags.rosbag2 import StoragePlugin, Writer

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as bag:
        for key, value in session.provenance.items():
            bag.set_custom_data(f"ferlctl.{key}", value)
        links = {t: bag.add_connection(t, m, typestore=store) for t, m in topics.items()}
        for stamp, topic, msgtype, message in messages:
            bag.write(links[topic], stamp, store.serialize_cdr(message, msgtype))


def _write_mcap(
    path: Path,
    store: Typestore,
    topics: dict[str, str],
    messages: list[tuple[int, str, str, Any]],
    provenance: dict[str, str],
) -> None:
    from mcap.writer import Writer

    with path.open("wb") as handle:
        writer = Writer(handle)
        writer.start(profile="ros2", library="ferlctl")
        channels: dict[str, int] = {}
        for topic, msgtype in topics.items():
            text, _ = store.generate_msgdef(msgtype, ros_version=2)
            schema = writer.register_schema(msgtype, "ros2msg", text.encode())
            channels[topic] = writer.register_channel(topic, "cdr", schema)
        for seq, (stamp, topic, msgtype, message) in enumerate(messages):
            data = bytes(store.serialize_cdr(message, msgtype))
            writer.add_message(channels[topic], log_time=stamp, data=data, publish_time=stamp, sequence=seq)
        if provenance:
            writer.add_metadata("ferlctl", provenance)
        writer.finish()  # type: ignore[no-untyped-call]
