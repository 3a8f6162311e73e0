"""What every recording back-end returns: topics, raw messages with their typestore, and notes.

A back-end (``rosbags_reader``, ``mcap_reader``, ``ros1_scan``) implements :class:`Reader`; decoding
happens afterwards, in bulk (``decode``, ``joints``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from collections.abc import Iterable
    from pathlib import Path

    import numpy as np
    from rosbags.typesys.store import Typestore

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


@dataclass
class Recording:
    """One recording file or rosbag2 directory, its topics, and notes such as salvage reports."""

    path: Path
    format: str
    topics: dict[str, TopicInfo]
    reader: Reader
    notes: list[str] = field(default_factory=list)

    def read(self, topics: Iterable[str], progress: Progress = SILENT) -> dict[str, TopicData]:
        """Read every message of the given topics in log-time order."""
        wanted = set(topics)
        data = self.reader.read(wanted, progress)
        for name in wanted:
            if self.topics[name].count and not data[name].raws:
                msg = f"{self.path}: topic {name} lists {self.topics[name].count} messages but none could be read"
                raise RecordingError(msg)
        return data


class Reader(Protocol):
    """One container back-end: reads every raw message of a set of topics in log-time order."""

    def read(self, wanted: set[str], progress: Progress) -> dict[str, TopicData]:
        """Raw messages of the ``wanted`` topics; ``progress`` advances by messages read."""
        ...


def standard_typestore() -> Typestore:
    """The ROS 2 Humble typestore that recordings' embedded definitions are added to."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def register_schema(typestore: Typestore, name: str, encoding: str, text: str) -> None:
    """Add a message definition embedded in a recording (ros1msg/ros2msg text) unless already known."""
    from rosbags.typesys import get_types_from_msg

    if name in typestore.fielddefs:
        return
    if encoding in {"ros2msg", "ros1msg"}:
        typestore.register(get_types_from_msg(text, name))
