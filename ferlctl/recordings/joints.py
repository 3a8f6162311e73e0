"""Joint positions out of joint-state-like messages: JointState by joint name, other types by field."""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.errors import RecordingError, UsageError
from ferlctl.recordings.decode import LayoutError, decode_bulk
from ferlctl.recordings.options import FieldSpec
from ferlctl.vocabulary import Units

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.recordings.recording import TopicData, TopicInfo

JOINT_STATE = "sensor_msgs/msg/JointState"
#: Driver message types known to carry joint angles in degrees, with their default fields.
DEGREE_TYPES: dict[str, tuple[str, ...]] = {
    "kinova_msgs/msg/JointAngles": tuple(f"joint{i}" for i in range(1, 8)),
}
_DRIVER_NAMESPACE = re.compile(r"^/(?P<robot>[A-Za-z0-9]+)_driver/")


@dataclass
class JointSamples:
    """Joint positions in radians, one row per message, with log and (when present) header times."""

    names: list[str]
    positions: np.ndarray
    log_times: np.ndarray
    header_times: np.ndarray | None


def is_joint_topic(info: TopicInfo) -> bool:
    """Whether a topic can be read as joint positions without being told which fields."""
    return info.msgtype == JOINT_STATE or info.msgtype in DEGREE_TYPES


def default_fields(info: TopicInfo) -> list[FieldSpec]:
    """Fields of a known driver type, named as that robot's joints (``<robot>_joint_<i>``)."""
    match = _DRIVER_NAMESPACE.match(info.topic)
    fields = DEGREE_TYPES[info.msgtype]
    if match:
        robot = match["robot"]
        return [FieldSpec(f, f"{robot}_joint_{i}") for i, f in enumerate(fields, start=1)]
    return [FieldSpec(f, f) for f in fields]


def resolve_units(info: TopicInfo, units: Units, path: Path) -> Units:
    """deg or rad: explicit, or inferred only where the message type says so."""
    if units is not Units.auto:
        return units
    if info.msgtype == JOINT_STATE:
        return Units.rad
    if info.msgtype in DEGREE_TYPES:
        return Units.deg
    msg = f"{path}: cannot tell the units of {info.msgtype} on {info.topic}; give `units` (deg or rad)"
    raise UsageError(msg)


def extract_joints(data: TopicData, path: Path, *, fields: list[FieldSpec] | None, units: Units) -> JointSamples:
    """All joint columns of a topic, converted to radians; raises on unreadable or non-finite data."""
    info = data.info
    unit = resolve_units(info, units, path)
    if info.msgtype != JOINT_STATE and fields is None:
        if info.msgtype not in DEGREE_TYPES:
            msg = f"{path}: {info.topic} is {info.msgtype}; name its numeric fields (`fields`)"
            raise UsageError(msg)
        fields = default_fields(info)
    if info.encoding == "json":
        names, positions, header = _extract_decoded(data, path, fields)
    else:
        names, positions, header = _extract_binary(data, path, fields)
    if unit is Units.deg:
        positions = np.radians(positions)
    bad = ~np.isfinite(positions)
    if bad.any():
        row, col = (int(v) for v in np.argwhere(bad)[0])
        msg = (
            f"{path}: {info.topic} message {row} (t={int(data.log_times[row])} ns) has a non-finite "
            f"value for joint {names[col]}"
        )
        raise RecordingError(msg)
    return JointSamples(names, positions, data.log_times, header)


def _extract_binary(
    data: TopicData, path: Path, fields: list[FieldSpec] | None
) -> tuple[list[str], np.ndarray, np.ndarray | None]:
    info = data.info
    assert data.typestore is not None
    try:
        groups = decode_bulk(data.typestore, info.msgtype, data.raws, info.encoding)
    except LayoutError:  # not one fixed layout (e.g. trailing bytes): the library's deserializer decides
        return _extract_decoded(data, path, fields)
    count = len(data.raws)
    names: list[str] | None = None
    positions = np.empty((0, 0))
    header: np.ndarray | None = np.empty(count, dtype=np.int64)
    for group in groups:
        if fields is None:
            group_names = [group.layout.strings[f"name[{i}]"] for i in range(group.layout.sequence_lengths["name"])]
            if names is None:
                names = group_names
                positions = np.empty((count, len(names)))
            npos = group.layout.leaves["position"].count
            if npos != len(group_names):
                first = int(group.indices[0])
                msg = f"{path}: {info.topic} message {first} has {len(group_names)} names but {npos} positions"
                raise RecordingError(msg)
            missing = [n for n in names if n not in group_names]
            if missing:
                msg = (
                    f"{path}: {info.topic} message {int(group.indices[0])} lacks joint(s) {', '.join(missing)} "
                    f"(it has {', '.join(group_names)})"
                )
                raise RecordingError(msg)
            columns = [group_names.index(n) for n in names]
            positions[group.indices] = group.values("position")[:, columns]
        else:
            if names is None:
                names = [f.name for f in fields]
                positions = np.empty((count, len(names)))
            absent = [f.source for f in fields if f.source not in group.layout.leaves]
            if absent:
                known = ", ".join(p for p, leaf in group.layout.leaves.items() if leaf.count == 1)
                msg = f"{path}: {info.msgtype} has no numeric field(s) {', '.join(absent)} (it has {known})"
                raise UsageError(msg)
            positions[group.indices] = np.column_stack([group.values(f.source) for f in fields])
        if header is not None and "header.stamp.sec" in group.layout.leaves:
            header[group.indices] = group.integers("header.stamp.sec") * 1_000_000_000 + group.integers(
                "header.stamp.nanosec"
            )
        else:
            header = None
    if names is None:
        msg = f"{path}: {info.topic} holds no messages"
        raise RecordingError(msg)
    return names, positions, header


def _field(message: Any, dotted: str) -> Any:
    """A dotted field of a decoded message: a JSON dict or a rosbags message object."""
    value: Any = message
    for part in dotted.split("."):
        value = value[part] if isinstance(value, dict) else getattr(value, part)
    return value


def _extract_decoded(
    data: TopicData, path: Path, fields: list[FieldSpec] | None
) -> tuple[list[str], np.ndarray, np.ndarray | None]:
    """Joint columns from messages decoded one by one: JSON, or what the bulk decoder cannot take."""
    from rosbags.serde import SerdeError

    try:
        messages = [data.decode_one(raw) for raw in data.raws]
    except (SerdeError, ValueError, UnicodeDecodeError, struct.error, IndexError) as err:
        msg = f"{path}: {data.info.topic}: a message does not decode as {data.info.msgtype} ({err})"
        raise RecordingError(msg) from None
    if not messages:
        msg = f"{path}: {data.info.topic} holds no messages"
        raise RecordingError(msg)
    try:
        if fields is None:
            names = [str(n) for n in _field(messages[0], "name")]
            rows = []
            for i, message in enumerate(messages):
                lookup = dict(zip(_field(message, "name"), _field(message, "position"), strict=True))
                if any(n not in lookup for n in names):
                    missing = ", ".join(n for n in names if n not in lookup)
                    msg = f"{path}: {data.info.topic} message {i} lacks joint(s) {missing}"
                    raise RecordingError(msg)
                rows.append([lookup[n] for n in names])
        else:
            names = [f.name for f in fields]
            rows = [[_field(m, f.source) for f in fields] for m in messages]
        positions = np.asarray(rows, dtype=np.float64)
    except (KeyError, AttributeError, TypeError, ValueError) as err:
        msg = f"{path}: {data.info.topic}: message lacks a needed field ({err})"
        raise RecordingError(msg) from None
    try:
        stamps = [_field(m, "header.stamp") for m in messages]
        header = np.asarray(
            [int(_field(s, "sec")) * 1_000_000_000 + int(_nanoseconds(s)) for s in stamps], dtype=np.int64
        )
    except (KeyError, AttributeError, TypeError, ValueError):
        header = None
    return names, positions, header


def _nanoseconds(stamp: Any) -> Any:
    """The sub-second part of a stamp (``nanosec`` in ROS 2, ``nsec`` in some JSON)."""
    for name in ("nanosec", "nsec"):
        try:
            return _field(stamp, name)
        except (KeyError, AttributeError):
            continue
    return 0
