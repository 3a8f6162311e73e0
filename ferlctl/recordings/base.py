"""What every recording back-end returns: topics, raw messages with their typestore, and notes.

A back-end (``rosbags_reader``, ``mcap_reader``, ``ros1_scan``) implements :class:`Reader`; decoding
happens afterwards, in bulk (``decode``, ``joints``).
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from collections.abc import Iterable
    from pathlib import Path

    from rosbags.typesys.store import Typestore

import numpy as np

from ferlctl.errors import RecordingError
from ferlctl.progress import SILENT, Progress


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a recording: name, message type, serialization and message count."""

    topic: str
    msgtype: str
    encoding: str  # "cdr", "ros1" or "json"
    count: int


@dataclass
class TopicData:
    """All messages of one topic: log times (int64 ns) and raw serialized payloads."""

    info: TopicInfo
    typestore: Typestore | None
    log_times: np.ndarray
    raws: list[bytes | memoryview]

    def decode_one(self, raw: bytes | memoryview) -> Any:
        """Deserialize one message into a rosbags object (or a dict for JSON): for sparse topics."""
        if self.info.encoding == "json":
            return json.loads(bytes(raw))
        assert self.typestore is not None
        if self.info.encoding == "ros1":
            return self.typestore.deserialize_ros1(bytes(raw), self.info.msgtype)
        return self.typestore.deserialize_cdr(bytes(raw), self.info.msgtype)


class BrokenRecordError(Exception):
    """Inside a back-end: a record that does not parse or check, its byte offset and the problem."""

    def __init__(self, offset: int, problem: str) -> None:
        super().__init__(problem)
        self.offset, self.problem = offset, problem


#: Bounds of a loss whose neighbouring messages are unknown (before the first or after the last).
EARLIEST, LATEST = -(2**63), 2**63 - 1


@dataclass(frozen=True)
class Loss:
    """A damaged part that salvage skipped: where, why, and the log-time span its messages lay in."""

    file: str
    offset: int | None  # byte offset of the damaged chunk or record, when the container can say
    problem: str
    after_ns: int = EARLIEST  # the lost messages' log times lie in [after_ns, before_ns]
    before_ns: int = LATEST

    def describe(self) -> str:
        """One note line: what was skipped and where."""
        where = f" at byte {self.offset}" if self.offset is not None else ""
        return f"{self.file}: skipped damage{where} ({self.problem})"

    def overlaps(self, start_ns: int, end_ns: int) -> bool:
        """Whether messages lost here could have lain in [start_ns, end_ns]."""
        return self.after_ns <= end_ns and self.before_ns >= start_ns


class Collector:
    """Messages of the wanted topics in file order, and the damaged places skipped between them.

    Without ``salvage`` the first damage raises; with it, damage is recorded and bounded in time
    by the messages read just before and just after it (recorders write in time order).
    """

    def __init__(self, wanted: set[str] | None, *, salvage: bool) -> None:
        self.wanted, self.salvage = wanted, salvage
        self.times: dict[str, list[int]] = defaultdict(list)
        self.raws: dict[str, list[bytes | memoryview]] = defaultdict(list)
        self.counts: dict[str, int] = defaultdict(int)
        self._stream: list[int] = []  # log times of every message read, in file order
        self._damage: list[tuple[int, str, int | None, str]] = []

    def add(self, topic: str, log_time: int, raw: bytes | memoryview) -> None:
        """One message read intact."""
        self.counts[topic] += 1
        self._stream.append(log_time)
        if self.wanted is None or topic in self.wanted:
            self.times[topic].append(log_time)
            self.raws[topic].append(raw)

    def damaged(self, file: Path, what: str, offset: int | None, problem: str) -> None:
        """A damaged part: raise (naming file, byte and problem) unless salvaging, else record it."""
        where = f" at byte {offset}" if offset is not None else ""
        if not self.salvage:
            msg = f"{file}: {what}{where} ({problem}); set `salvage` to skip it"
            raise RecordingError(msg)
        self._damage.append((len(self._stream), file.name, offset, f"{what}: {problem}"))

    def losses(self) -> list[Loss]:
        """The damaged parts, each bounded by the log times of its intact neighbours."""
        stream = np.asarray(self._stream, dtype=np.int64)
        before = np.maximum.accumulate(stream) if len(stream) else stream
        after = np.minimum.accumulate(stream[::-1])[::-1] if len(stream) else stream
        return [
            Loss(
                file,
                offset,
                problem,
                int(before[i - 1]) if i else EARLIEST,
                int(after[i]) if i < len(stream) else LATEST,
            )
            for i, file, offset, problem in self._damage
        ]

    def topic_data(self, topics: dict[str, TopicInfo], typestore: Typestore | None) -> dict[str, TopicData]:
        """Each topic's messages sorted by log time (stable: ties keep their file order)."""
        result = {}
        for name, info in topics.items():
            times = np.asarray(self.times[name], dtype=np.int64)
            order = np.argsort(times, kind="stable")
            raws = self.raws[name]
            sorted_raws = raws if (order[:-1] < order[1:]).all() else [raws[i] for i in order.tolist()]
            result[name] = TopicData(info, typestore, times[order], sorted_raws)
        return result


@dataclass
class Readout:
    """What one read of a recording gave: the wanted topics' messages and the damage skipped."""

    data: dict[str, TopicData]
    losses: list[Loss] = field(default_factory=list)


@dataclass
class Recording:
    """One recording file or rosbag2 directory: its topics, message counts it states, and notes.

    ``stated`` holds the per-topic counts the container's index, summary or metadata gives, when
    readable: a read that yields fewer is damage, never a silent loss.
    """

    path: Path
    format: str
    topics: dict[str, TopicInfo]
    reader: Reader
    notes: list[str] = field(default_factory=list)
    stated: dict[str, int] = field(default_factory=dict)

    def read(self, topics: Iterable[str], progress: Progress = SILENT) -> Readout:
        """Read every message of the given topics in log-time order; compare with the stated counts."""
        wanted = set(topics)
        readout = self.reader.read(wanted, progress)
        for name in sorted(wanted & set(self.stated)):
            got, stated = len(readout.data[name].raws), self.stated[name]
            if got == stated:
                continue
            if got > stated or not readout.losses:
                msg = f"{self.path}: read {got} messages on {name} but the recording states {stated}; it is damaged"
                raise RecordingError(msg)
            self.notes.append(f"{self.path.name}: {name} lost {stated - got} of its {stated} messages")
        if not any(readout.data[name].raws for name in wanted):
            msg = f"{self.path}: holds no readable messages on {', '.join(sorted(wanted))}"
            raise RecordingError(msg)
        return readout


class Reader(Protocol):
    """One container back-end: reads every raw message of a set of topics in log-time order."""

    def read(self, wanted: set[str], progress: Progress) -> Readout:
        """Raw messages of the ``wanted`` topics and the damage skipped; ``progress`` advances by messages."""
        ...


def standard_typestore(fmt: str = "ros2") -> Typestore:
    """The typestore that recordings' embedded definitions are added to: empty for ROS1 (bags carry
    their own), ROS 2 Humble for the rest (schemas may be left out)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.EMPTY if fmt == "ros1" else Stores.ROS2_HUMBLE)


def register_schema(typestore: Typestore, name: str, encoding: str, text: str, path: Path) -> None:
    """Add a message definition embedded in ``path`` (ros1msg, ros2msg or ros2idl) unless already known."""
    from rosbags.typesys import TypesysError, get_types_from_idl, get_types_from_msg

    if name in typestore.fielddefs:
        return
    if not text.strip():
        msg = f"{path}: the recording carries no definition of {name}"
        raise RecordingError(msg)
    try:
        if encoding in {"ros2msg", "ros1msg"}:
            typestore.register(get_types_from_msg(text, name))
        elif encoding == "ros2idl":
            typestore.register(get_types_from_idl(text))
    except TypesysError as err:
        msg = f"{path}: the recording's definition of {name} does not parse ({err})"
        raise RecordingError(msg) from None
    missing = _undefined(typestore, name)
    if missing:
        msg = f"{path}: the recording's {encoding} schema of {name} leaves {missing} undefined"
        raise RecordingError(msg)


def _undefined(typestore: Typestore, name: str) -> str | None:
    """The first type that ``name`` needs (itself or a nested field's type) that the store lacks."""
    from rosbags.interfaces import Nodetype

    pending, seen = [name], set()
    while pending:
        current = pending.pop()
        if current in seen:
            continue
        seen.add(current)
        if current not in typestore.fielddefs:
            return current
        for _field, (nodetype, args) in typestore.fielddefs[current][1]:
            if nodetype == Nodetype.NAME:
                pending.append(str(args))
            elif nodetype in {Nodetype.ARRAY, Nodetype.SEQUENCE} and args[0][0] == Nodetype.NAME:
                pending.append(str(args[0][1]))
    return None
