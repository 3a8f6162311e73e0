"""rosbags' AnyReader back-end: ROS1 bags and rosbag2 directories, read through their indexes.

For sqlite3 rosbag2 storage, a direct SQL read is the fallback when AnyReader yields nothing
although the storage holds messages (QoS metadata and storage disagreeing).
"""

from __future__ import annotations

import sqlite3
import struct
from collections import defaultdict
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.errors import RecordingError
from ferlctl.recordings.base import Recording, TopicData, TopicInfo, standard_typestore
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from collections.abc import Iterable
    from pathlib import Path

    from rosbags.typesys.store import Typestore

    from ferlctl.progress import Progress


class AnyReaderSource:
    """rosbags' AnyReader: ROS1 bags and sqlite3/mcap rosbag2 directories, fully indexed."""

    def __init__(self, path: Path, fmt: Format, *, sqlite_files: list[Path] | None = None) -> None:
        from rosbags.highlevel import AnyReader

        self.path, self.fmt, self.sqlite_files = path, fmt, sqlite_files
        self.reader = AnyReader([path], default_typestore=standard_typestore())
        self.reader.open()  # kept open until read(): parsing a bag's index twice costs as much as reading it

    def read(self, wanted: set[str], progress: Progress) -> dict[str, TopicData]:
        encoding = "ros1" if self.fmt is Format.ros1 else "cdr"
        times: dict[str, list[int]] = defaultdict(list)
        raws: dict[str, list[bytes | memoryview]] = defaultdict(list)
        if self.reader.stack is None:
            self.reader.open()
        try:
            connections = [c for c in self.reader.connections if c.topic in wanted]
            topics = _anyreader_topics(self.reader.connections, encoding)
            typestore = self.reader.typestore
            for n, (conn, timestamp, raw) in enumerate(self.reader.messages(connections=connections)):
                times[conn.topic].append(timestamp)
                raws[conn.topic].append(raw)
                if n % 8192 == 8191:
                    progress.advance(8192)
        finally:
            self.reader.close()
        result = {
            name: TopicData(topics[name], typestore, np.asarray(times[name], dtype=np.int64), raws[name])
            for name in wanted
        }
        if self.sqlite_files and any(topics[t].count and not result[t].raws for t in wanted):
            # rosbags yields nothing when QoS metadata and storage disagree: read the storage itself.
            result = read_sqlite_storage(self.sqlite_files, {t: topics[t] for t in wanted}, typestore)
        return result


def _anyreader_topics(connections: Iterable[Any], encoding: str) -> dict[str, TopicInfo]:
    counts: dict[str, int] = defaultdict(int)
    types: dict[str, str] = {}
    for conn in connections:
        counts[conn.topic] += conn.msgcount
        types[conn.topic] = conn.msgtype
    return {t: TopicInfo(t, types[t], encoding, counts[t]) for t in types}


def open_anyreader(path: Path, fmt: Format, *, sqlite_files: list[Path] | None = None) -> Recording:
    """Open a ROS1 bag or sqlite3 rosbag2 directory with AnyReader (its index lists the topics)."""
    from rosbags.highlevel import AnyReaderError

    try:
        source = AnyReaderSource(path, fmt, sqlite_files=sqlite_files)
        topics = _anyreader_topics(source.reader.connections, "ros1" if fmt is Format.ros1 else "cdr")
    except (AnyReaderError, OSError, ValueError, struct.error) as err:
        hint = " (set `salvage` to read its intact part)" if fmt is Format.ros1 else ""
        msg = f"{path}: corrupt or truncated {fmt} recording: {err}{hint}"
        raise RecordingError(msg) from None
    return Recording(path, fmt, topics, source)


def read_sqlite_storage(files: list[Path], topics: dict[str, TopicInfo], typestore: Typestore) -> dict[str, TopicData]:
    """Messages of rosbag2 sqlite3 storage files read with SQL directly (the AnyReader fallback)."""
    times: dict[str, list[int]] = defaultdict(list)
    raws: dict[str, list[bytes | memoryview]] = defaultdict(list)
    for file in files:
        with sqlite3.connect(f"file:{file}?mode=ro", uri=True) as db:
            rows = db.execute(
                "SELECT topics.name, messages.timestamp, messages.data FROM messages "
                "JOIN topics ON messages.topic_id = topics.id ORDER BY messages.timestamp"
            )
            for name, timestamp, data in rows:
                if name in topics:
                    times[name].append(timestamp)
                    raws[name].append(data)
    return {t: TopicData(info, typestore, np.asarray(times[t], dtype=np.int64), raws[t]) for t, info in topics.items()}
