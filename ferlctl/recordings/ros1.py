"""ROS1 bags: recognised by their magic bytes, read with rosbags' ``rosbag1.Reader``.

Our chunk scanner (``ros1_scan``) takes over for salvage and whenever the library fails or reads
other counts than the index states: it names the damaged chunk by byte offset.
"""

from __future__ import annotations

from collections import defaultdict
from functools import partial
from typing import TYPE_CHECKING

from ferlctl.recordings.recording import (
    LIBRARY_FAILURES,
    Backend,
    Readout,
    Recording,
    TopicInfo,
    library_first,
    sorted_topic,
)
from ferlctl.recordings.ros1_scan import ROS1_MAGIC, open_ros1
from ferlctl.recordings.typestore import register_schema, standard_typestore
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from pathlib import Path

    from rosbags.rosbag1 import Reader

    from ferlctl.progress import Progress

LIBRARY = "rosbags.rosbag1"


def _errors() -> tuple[type[Exception], ...]:
    """What rosbags' bag reader raises on a damaged bag (its own error, and the bare ones it lets through)."""
    from rosbags.rosbag1 import ReaderError

    return (
        ReaderError,
        *LIBRARY_FAILURES,
    )


class LibraryReader:
    """Reads a bag's wanted topics with rosbags and registers their embedded message definitions.

    ``reader``: the bag as rosbags opened it to list its topics; its first read closes it.
    """

    def __init__(self, path: Path, reader: Reader) -> None:
        self.path = path
        self.reader: Reader | None = reader

    def read(self, wanted: set[str], progress: Progress) -> Readout:
        """The wanted topics' raw messages, decoded later with the bag's own definitions."""
        from rosbags.rosbag1 import Reader

        reader, self.reader = self.reader or Reader(self.path), None
        if not reader.bio:
            reader.open()
        typestore = standard_typestore("ros1")
        times: dict[str, list[int]] = defaultdict(list)
        raws: dict[str, list[bytes | memoryview]] = defaultdict(list)
        try:
            connections = [c for c in reader.connections if c.topic in wanted]
            types = {c.topic: c.msgtype for c in connections}
            for connection in {c.topic: c for c in connections}.values():
                register_schema(typestore, connection.msgtype, "ros1msg", connection.msgdef.data, self.path)
            for connection, stamp, raw in reader.messages(connections=connections) if connections else ():
                times[connection.topic].append(stamp)
                raws[connection.topic].append(raw)
        finally:
            reader.close()
        progress.advance(sum(len(r) for r in raws.values()))
        infos = {t: TopicInfo(t, m, "ros1", len(raws[t])) for t, m in types.items()}
        return Readout({t: sorted_topic(i, typestore, times[t], raws[t]) for t, i in infos.items()})


def _library(path: Path) -> Recording:
    """Topics and the counts the bag's index states for them, as rosbags reads the index."""
    from rosbags.rosbag1 import Reader

    reader = Reader(path)
    reader.open()  # closed by the read, or here when the index does not add up
    try:
        topic_of = {c.id: c.topic for c in reader.connections}
        stated: dict[str, int] = defaultdict(int)
        for chunk in reader.chunk_infos:
            for conn, count in chunk.connection_counts.items():
                if conn in topic_of:
                    stated[topic_of[conn]] += count
        topics = {c.topic: TopicInfo(c.topic, c.msgtype, "ros1", stated.get(c.topic, 0)) for c in reader.connections}
    except BaseException:
        reader.close()
        raise
    return Recording(path, Format.ros1, topics, LibraryReader(path, reader), stated=dict(stated), library=LIBRARY)


def open_bag(path: Path, *, salvage: bool) -> Recording:
    """Open a ROS1 bag (any file name) through rosbags, or through our scanner for damage and salvage."""
    scanner = partial(_scan, path)
    return library_first(partial(_library, path), scanner, _errors(), salvage=salvage)


def _scan(path: Path, salvage: bool) -> Recording:
    return open_ros1(path, salvage=salvage)


BACKEND = Backend(
    format=Format.ros1,
    what="ROS1 bag",
    detect=lambda _path, head: head.startswith(ROS1_MAGIC),
    claims=lambda entry: entry.is_file() and entry.suffix == ".bag",
    open=open_bag,
)
