"""What every recording back-end returns: topics, raw messages with their typestore, and notes.

A back-end (``ros1``, ``rosbag2``, ``mcap_file``; see ``registry``) opens a :class:`Recording` whose
:class:`Reader` reads through the field's library and falls back to our scanner (``*_scan``) for
damage and salvage (:func:`library_first`). Decoding happens afterwards, in bulk (``decode``, ``joints``).
"""

from __future__ import annotations

import json
import struct
from collections import defaultdict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Sequence
    from pathlib import Path

    from rosbags.typesys.store import Typestore

import numpy as np

from ferlctl.errors import RecordingError
from ferlctl.progress import SILENT, Progress
from ferlctl.vocabulary import Format

#: The bare exceptions the container libraries let through on damaged input, besides their own error types.
LIBRARY_FAILURES: tuple[type[Exception], ...] = (
    OSError,
    EOFError,
    ValueError,
    KeyError,
    IndexError,
    AssertionError,
    RuntimeError,
    OverflowError,
    MemoryError,
    struct.error,
)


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
        return {name: sorted_topic(info, typestore, self.times[name], self.raws[name]) for name, info in topics.items()}


def sorted_topic(
    info: TopicInfo, typestore: Typestore | None, log_times: Sequence[int], raws: list[bytes | memoryview]
) -> TopicData:
    """One topic's messages sorted by log time (stable: ties keep their read order)."""
    times = np.asarray(log_times, dtype=np.int64)
    order = np.argsort(times, kind="stable")
    sorted_raws = raws if (order[:-1] < order[1:]).all() else [raws[i] for i in order.tolist()]
    return TopicData(info, typestore, times[order], sorted_raws)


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
    library: str | None = None  # the library that reads it; None: our own scanner (damage, salvage)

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


@dataclass(frozen=True)
class Backend:
    """One container kind: what it is called, how its content is recognised, and how it is opened.

    ``detect(path, head)`` sees the path and the first 16 bytes of a file (empty for a folder) and may
    refuse a near miss with a RecordingError; ``claims(entry)`` tells a folder's entries that it
    reads; ``open(path, salvage=...)`` gives the :class:`Recording`.
    """

    format: Format
    what: str
    detect: Callable[[Path, bytes], bool]
    claims: Callable[[Path], bool]
    open: Callable[..., Recording]


def library_first(
    library: Callable[[], Recording],
    scanner: Callable[[bool], Recording],
    errors: tuple[type[Exception], ...],
    *,
    salvage: bool,
) -> Recording:
    """A recording read through its library; our scanner (``scanner(salvage)``) when salvage is asked for or
    the library raises one of ``errors``, at opening or at reading, or reads other counts than stated.

    The scanner then names the damage by byte offset, or salvages, with the messages it always gave.
    """
    if salvage:
        return scanner(True)
    try:
        recording = library()
    except errors:
        return scanner(False)
    recording.reader = _LibraryReader(recording, recording.reader, scanner, errors)
    return recording


class _LibraryReader:
    """A library's reader that hands over to the scanner when the library fails or loses messages."""

    def __init__(
        self,
        recording: Recording,
        library: Reader,
        scanner: Callable[[bool], Recording],
        errors: tuple[type[Exception], ...],
    ) -> None:
        self.recording, self.library, self.scanner, self.errors = recording, library, scanner, errors

    def read(self, wanted: set[str], progress: Progress) -> Readout:
        """The library's read when it is whole, else the scanner's."""
        try:
            readout = self.library.read(wanted, progress)
        except self.errors:
            readout = None
        stated = self.recording.stated
        if readout is not None and all(
            len(readout.data[t].raws) == stated.get(t, len(readout.data[t].raws)) for t in wanted
        ):
            return readout
        scanned = self.scanner(False)
        self.recording.topics, self.recording.stated, self.recording.library = scanned.topics, scanned.stated, None
        return scanned.reader.read(wanted, progress)
