"""The one recording writer (ROS1 bag, rosbag2, MCAP, with rosbags and mcap): traces, demos and corrections.

Used by the simulated teacher and person, the embedded example and the tests, so that generated
data goes through exactly the reader path real recordings take. A traces session mimics a person
teaching: each trace is preceded and followed by stationary holds, and annotations mark its
recorded ends. A correction session holds the tracked arm with its sensed torques, the executed
plans and the session annotation (schemas/corrections.md).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.recordings.joints import JOINT_STATE
from ferlctl.recordings.options import ANNOTATION_TOPIC, DEFAULT_TOPIC, PLAN_TOPIC
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Iterator
    from pathlib import Path

    from rosbags.typesys.store import Typestore

    from ferlctl.recordings.corrections import Plan

__all__ = ["ANNOTATION_TOPIC", "DEFAULT_TOPIC"]  # re-exported: where recordings are written

JOINT_ANGLES_DEF = "\n".join(f"float32 joint{i}" for i in range(1, 8)) + "\n"
PROVENANCE_TOPIC = "/ferl/provenance"
TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
STRING = "std_msgs/msg/String"
#: One message to write: log time (ns), topic, serialized payload.
Raw = tuple[int, str, "bytes | memoryview"]


@dataclass
class Session:
    """Traces to record: (n_i, J) radian arrays, joint names, optional labels/objects per trace."""

    traces: list[np.ndarray]
    joint_names: list[str]
    rate_hz: float = 10.0
    start_ns: int = 1_600_000_000_000_000_000
    hold: int = 10
    start_labels: list[float | None] = field(default_factory=list)
    end_labels: list[float | None] = field(default_factory=list)
    objects: list[dict[str, list[float]] | None] = field(default_factory=list)
    order: str | None = None  # stated in every trace_start event when given
    provenance: dict[str, str] = field(default_factory=dict)  # MCAP metadata / rosbag2 custom_data

    def timeline(self) -> tuple[np.ndarray, np.ndarray, list[tuple[int, str]]]:
        """Message times (ns), positions (M, J) and annotation events (time, JSON text)."""
        step = round(1e9 / self.rate_hz)
        rows: list[np.ndarray] = []
        events: list[tuple[int, str]] = []
        count = 0
        for k, trace in enumerate(self.traces):
            held = np.concatenate([np.repeat(trace[:1], self.hold, 0), trace, np.repeat(trace[-1:], self.hold, 0)])
            first, last = count + self.hold, count + self.hold + len(trace) - 1
            start: dict[str, Any] = {"event": "trace_start", "trace": k}
            end: dict[str, Any] = {"event": "trace_end", "trace": k}
            if k < len(self.start_labels) and self.start_labels[k] is not None:
                start["start_label"] = self.start_labels[k]
            if k < len(self.end_labels) and self.end_labels[k] is not None:
                end["end_label"] = self.end_labels[k]
            if k < len(self.objects) and self.objects[k]:
                start["objects"] = self.objects[k]
            if self.order is not None:
                start["order"] = self.order
            events += [
                (self.start_ns + first * step, json.dumps(start)),
                (self.start_ns + last * step, json.dumps(end)),
            ]
            rows.append(held)
            count += len(held)
        times = self.start_ns + step * np.arange(count, dtype=np.int64)
        return times, np.concatenate(rows), events


def _interleaved(session: Session, *, annotations: bool) -> Iterator[tuple[int, np.ndarray | None, str | None]]:
    """(time, joint positions, None) for every joint message and (time, None, JSON) for every annotation,
    in recording order (an annotation goes before the joint message it shares a stamp with)."""
    times, positions, events = session.timeline()
    pending = sorted(events) if annotations else []
    for stamp, q in zip(times.tolist(), positions, strict=True):
        while pending and pending[0][0] <= stamp:
            at, text = pending.pop(0)
            yield at, None, text
        yield stamp, q, None


def _typestore() -> Typestore:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(JOINT_ANGLES_DEF, "kinova_msgs/msg/JointAngles"))
    return store


def _joint_state(store: Typestore, names: list[str], position: np.ndarray, stamp: int) -> Any:
    types = store.types
    header = types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000),
        frame_id="",
    )
    return types["sensor_msgs/msg/JointState"](
        header=header,
        name=list(names),
        position=np.asarray(position, dtype=np.float64),
        velocity=np.empty(0),
        effort=np.empty(0),
    )


def _string(store: Typestore, text: str) -> Any:
    return store.types["std_msgs/msg/String"](data=text)


def _bag(
    path: Path,
    store: Typestore,
    topics: dict[str, str],
    messages: Iterable[Raw],
    *,
    compression: str = "none",
    chunk_size: int | None = None,
) -> None:
    """A ROS1 bag of ``topics`` (name -> type, connections in this order) holding ``messages`` in order."""
    from rosbags.rosbag1 import Writer

    writer = Writer(path)
    if chunk_size is not None:
        writer.chunk_threshold = chunk_size
    if compression != "none":
        writer.set_compression(Writer.CompressionFormat[compression.upper()])
    with writer:
        connections = {t: writer.add_connection(t, m, typestore=store) for t, m in topics.items()}
        for stamp, topic, raw in messages:
            writer.write(connections[topic], stamp, raw)


def _rosbag2(
    path: Path,
    store: Typestore,
    storage: str,
    topics: dict[str, str],
    messages: Iterable[Raw],
    provenance: dict[str, str],
) -> None:
    """A rosbag2 directory (mcap or sqlite3 storage, provenance as custom data) holding ``messages`` in order."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        for key, value in provenance.items():
            writer.set_custom_data(f"ferlctl.{key}", value)
        connections = {t: writer.add_connection(t, m, typestore=store) for t, m in topics.items()}
        for stamp, topic, raw in messages:
            writer.write(connections[topic], stamp, raw)


def write_ros1(
    path: Path,
    session: Session,
    *,
    topic: str = DEFAULT_TOPIC,
    joint_angles: bool = False,
    annotations: bool = True,
    compression: str = "none",
    chunk_size: int = 1 << 20,
) -> None:
    """A ROS1 bag of JointState (radians) or, with ``joint_angles``, Kinova JointAngles (degrees).

    ``compression`` is none, bz2 or lz4; ``chunk_size`` (bytes) bounds each chunk before compression.
    """
    store = _typestore()
    msgtype = "kinova_msgs/msg/JointAngles" if joint_angles else "sensor_msgs/msg/JointState"
    topics = {topic: msgtype} | ({ANNOTATION_TOPIC: STRING} if annotations else {})
    if session.provenance:  # a bag has no metadata records: provenance is one message before the rest
        topics[PROVENANCE_TOPIC] = STRING

    def messages() -> Iterator[Raw]:
        if session.provenance:
            record = _string(store, json.dumps(session.provenance, sort_keys=True))
            yield session.start_ns, PROVENANCE_TOPIC, store.serialize_ros1(record, STRING)
        for stamp, q, text in _interleaved(session, annotations=annotations):
            if q is None:
                assert text is not None
                yield stamp, ANNOTATION_TOPIC, store.serialize_ros1(_string(store, text), STRING)
            elif joint_angles:
                degrees = np.degrees(q).astype(np.float32)
                msg = store.types[msgtype](**{f"joint{i + 1}": float(v) for i, v in enumerate(degrees)})
                yield stamp, topic, store.serialize_ros1(msg, msgtype)
            else:
                yield stamp, topic, store.serialize_ros1(_joint_state(store, session.joint_names, q, stamp), msgtype)

    _bag(path, store, topics, messages(), compression=compression, chunk_size=chunk_size)


def write_rosbag2(
    path: Path, session: Session, *, storage: str = "mcap", topic: str = DEFAULT_TOPIC, annotations: bool = True
) -> None:
    """A rosbag2 directory (mcap or sqlite3 storage) of JointState plus annotation events."""
    store = _typestore()
    topics = {topic: JOINT_STATE} | ({ANNOTATION_TOPIC: STRING} if annotations else {})

    def messages() -> Iterator[Raw]:
        for stamp, q, text in _interleaved(session, annotations=annotations):
            if q is None:
                assert text is not None
                yield stamp, ANNOTATION_TOPIC, store.serialize_cdr(_string(store, text), STRING)
            else:
                yield stamp, topic, store.serialize_cdr(_joint_state(store, session.joint_names, q, stamp), JOINT_STATE)

    _rosbag2(path, store, storage, topics, messages(), session.provenance)


def write_mcap(
    path: Path,
    session: Session,
    *,
    encoding: str = "cdr",
    topic: str = DEFAULT_TOPIC,
    annotations: bool = True,
    compression: str = "zstd",
    chunk_size: int = 1 << 20,
) -> None:
    """A plain MCAP file (ros2 profile; CDR with ros2msg schemas, or JSON with JSON schemas).

    ``compression`` (none, lz4 or zstd) and ``chunk_size`` (bytes) shape its chunks.
    """
    from mcap.writer import CompressionType, Writer

    store = _typestore()
    with path.open("wb") as handle:
        writer = Writer(handle, chunk_size=chunk_size, compression=CompressionType[compression.upper()])
        writer.start(profile="ros2" if encoding == "cdr" else "", library="ferlctl")
        if encoding == "cdr":
            js_text, _ = store.generate_msgdef("sensor_msgs/msg/JointState", ros_version=2)
            st_text, _ = store.generate_msgdef("std_msgs/msg/String", ros_version=2)
            js = writer.register_schema("sensor_msgs/msg/JointState", "ros2msg", js_text.encode())
            st = writer.register_schema("std_msgs/msg/String", "ros2msg", st_text.encode())
        else:
            js = writer.register_schema("sensor_msgs/msg/JointState", "jsonschema", b'{"type": "object"}')
            st = writer.register_schema("std_msgs/msg/String", "jsonschema", b'{"type": "object"}')
        joint_channel = writer.register_channel(topic, encoding, js)
        note_channel = writer.register_channel(ANNOTATION_TOPIC, encoding, st)

        def payload(msg: Any, msgtype: str, plain: dict[str, Any]) -> bytes:
            return bytes(store.serialize_cdr(msg, msgtype)) if encoding == "cdr" else json.dumps(plain).encode()

        for seq, (stamp, q, text) in enumerate(_interleaved(session, annotations=annotations)):
            if q is None:
                assert text is not None
                data = payload(_string(store, text), "std_msgs/msg/String", {"data": text})
                writer.add_message(note_channel, log_time=stamp, data=data, publish_time=stamp)
                continue
            plain = {
                "header": {"stamp": {"sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000}, "frame_id": ""},
                "name": session.joint_names,
                "position": [float(v) for v in q],
                "velocity": [],
                "effort": [],
            }
            data = payload(_joint_state(store, session.joint_names, q, stamp), "sensor_msgs/msg/JointState", plain)
            writer.add_message(joint_channel, log_time=stamp, data=data, publish_time=stamp, sequence=seq)
        if session.provenance:
            writer.add_metadata("ferlctl", session.provenance)
        writer.finish()  # type: ignore[no-untyped-call]


def write_recording(path: Path, session: Session, fmt: Format) -> None:
    """A session in the named container: ROS1 bag, rosbag2 directory (mcap storage) or plain MCAP."""
    writers: dict[Format, Callable[[Path, Session], None]] = {
        Format.ros1: write_ros1,
        Format.ros2: write_rosbag2,
        Format.mcap: write_mcap,
    }
    writers[fmt](path, session)


# ---- correction sessions (the simulated person, tests) ---- #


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


def _correction_messages(store: Typestore, session: CorrectionSession) -> list[tuple[int, str, str, Any]]:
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
    store = _typestore()
    messages = _correction_messages(store, session)
    topics = {topic: msgtype for _, topic, msgtype, _ in messages}
    if fmt is Format.mcap:
        _correction_mcap(path, store, topics, messages, session.provenance)
    elif fmt is Format.ros1:
        _bag(path, store, topics, ((t, topic, store.serialize_ros1(m, k)) for t, topic, k, m in messages))
    else:
        raws = ((t, topic, store.serialize_cdr(m, k)) for t, topic, k, m in messages)
        _rosbag2(path, store, "mcap", topics, raws, session.provenance)


def _correction_mcap(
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
