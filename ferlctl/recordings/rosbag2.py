"""rosbag2 recordings: a folder with ``metadata.yaml``, sqlite3 or mcap storage, read with rosbags' ``rosbag2.Reader``.

The metadata is checked here first (a version rosbags knows, storage files readable); our readers
(``sqlite3_scan``: SQL, ``mcap_scan``: chunk by chunk) take over for salvage and whenever the
library fails or reads other counts than the metadata states.
"""

from __future__ import annotations

import sqlite3
from collections import defaultdict
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING

from ferlctl.errors import RecordingError
from ferlctl.recordings.mcap_scan import open_mcap_files
from ferlctl.recordings.recording import (
    LIBRARY_FAILURES,
    Backend,
    Readout,
    Recording,
    TopicInfo,
    library_first,
    sorted_topic,
)
from ferlctl.recordings.sqlite3_scan import open_sqlite3
from ferlctl.recordings.typestore import register_schema, standard_typestore
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.progress import Progress

LIBRARY = "rosbags.rosbag2"
#: The newest rosbag2 metadata version rosbags (and so this reader) understands.
ROSBAG2_VERSIONS = 9


@dataclass(frozen=True)
class Rosbag2Metadata:
    """What a rosbag2 ``metadata.yaml`` says: storage kind, storage files, topics with message counts."""

    storage: str
    files: list[Path]
    topics: dict[str, TopicInfo]


def rosbag2_metadata(path: Path) -> Rosbag2Metadata:
    """Parse and check a rosbag2 directory's metadata.yaml (a version this reader knows, files readable)."""
    import yaml

    where = path / "metadata.yaml"
    try:
        doc = yaml.safe_load(where.read_text())
    except OSError as err:
        msg = f"{where}: cannot read ({err.strerror})"
        raise RecordingError(msg) from None
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        msg = f"{where}: malformed rosbag2 metadata ({type(err).__name__})"
        raise RecordingError(msg) from None
    try:
        meta = doc["rosbag2_bagfile_information"]
        version = int(meta["version"])
        storage = str(meta.get("storage_identifier", "sqlite3"))
        files = [path / str(rel) for rel in meta["relative_file_paths"]]
        topics = {}
        for entry in meta.get("topics_with_message_count") or []:
            info = entry["topic_metadata"]
            name, encoding = str(info["name"]), str(info.get("serialization_format", "cdr"))
            topics[name] = TopicInfo(name, str(info["type"]), encoding, int(entry["message_count"]))
    except (KeyError, TypeError, ValueError) as err:
        msg = f"{where}: malformed rosbag2 metadata (missing or bad {err})"
        raise RecordingError(msg) from None
    if not 1 <= version <= ROSBAG2_VERSIONS:
        msg = f"{where}: rosbag2 metadata version {version} is not one this reader knows (1 to {ROSBAG2_VERSIONS})"
        raise RecordingError(msg)
    if storage not in {"mcap", "sqlite3"}:
        msg = f"{where}: unsupported rosbag2 storage {storage!r} (mcap or sqlite3)"
        raise RecordingError(msg)
    if meta.get("compression_format"):
        msg = f"{where}: compressed rosbag2 storage ({meta['compression_format']}) is not supported"
        raise RecordingError(msg)
    for file in files:
        if not file.is_file():
            msg = f"{path}: storage file {file.name} is missing"
            raise RecordingError(msg)
        try:
            with file.open("rb"):
                pass
        except OSError as err:
            msg = f"{file}: cannot read ({err.strerror})"
            raise RecordingError(msg) from None
    return Rosbag2Metadata(storage, files, topics)


def _errors() -> tuple[type[Exception], ...]:
    """What rosbags' rosbag2 reader raises on damaged storage (its own error, and the bare ones it lets through)."""
    import apsw
    from rosbags.rosbag2 import ReaderError

    return (
        ReaderError,
        apsw.Error,
        sqlite3.Error,
        *LIBRARY_FAILURES,
    )


class LibraryReader:
    """Reads a rosbag2 recording's wanted topics with rosbags, with the definitions the storage carries."""

    def __init__(self, path: Path, topics: dict[str, TopicInfo]) -> None:
        self.path, self.topics = path, topics

    def read(self, wanted: set[str], progress: Progress) -> Readout:
        """The wanted topics' raw messages, decoded later with the recording's (or ROS 2 Humble's) definitions."""
        from rosbags.interfaces import MessageDefinitionFormat
        from rosbags.rosbag2 import Reader

        typestore = standard_typestore()
        times: dict[str, list[int]] = defaultdict(list)
        raws: dict[str, list[bytes | memoryview]] = defaultdict(list)
        with Reader(self.path) as reader:
            connections = [c for c in reader.connections if c.topic in wanted]
            for connection in connections:
                definition = connection.msgdef
                if definition.format is not MessageDefinitionFormat.NONE and definition.data.strip():
                    encoding = "ros2idl" if definition.format is MessageDefinitionFormat.IDL else "ros2msg"
                    register_schema(typestore, connection.msgtype, encoding, definition.data, self.path)
            for connection, stamp, raw in reader.messages(connections=connections) if connections else ():
                times[connection.topic].append(stamp)
                raws[connection.topic].append(raw)
        progress.advance(sum(len(r) for r in raws.values()))
        data = {t: sorted_topic(self.topics[t], typestore, times[t], raws[t]) for t in wanted}
        return Readout(data)


def _library(path: Path, meta: Rosbag2Metadata) -> Recording:
    """The topics and counts the metadata states; rosbags opens the recording (and its storage) when it is read."""
    stated = {t: i.count for t, i in meta.topics.items()}
    return Recording(path, Format.ros2, meta.topics, LibraryReader(path, meta.topics), stated=stated, library=LIBRARY)


def _scan(path: Path, meta: Rosbag2Metadata, salvage: bool) -> Recording:
    """The recording through our own reader of its storage."""
    if meta.storage == "mcap":
        stated = {t: i.count for t, i in meta.topics.items()}
        return open_mcap_files(path, meta.files, salvage=salvage, fmt=Format.ros2, stated=stated)
    return open_sqlite3(path, meta.files, meta.topics, salvage=salvage)


def open_rosbag2(path: Path, *, salvage: bool) -> Recording:
    """Open a rosbag2 directory through rosbags, or through our storage readers for damage and salvage."""
    meta = rosbag2_metadata(path)
    if not meta.files:
        return _scan(path, meta, salvage)  # which names the problem
    return library_first(partial(_library, path, meta), partial(_scan, path, meta), _errors(), salvage=salvage)


def _detect(path: Path, head: bytes) -> bool:
    """A folder with metadata.yaml; a folder without one, or a bare sqlite3 file, is refused by name."""
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return True
        msg = f"{path}: a directory without metadata.yaml is not a rosbag2 recording"
        raise RecordingError(msg)
    if head.startswith(b"SQLite format 3"):
        msg = f"{path}: a bare rosbag2 sqlite3 file; pass its directory (with metadata.yaml) instead"
        raise RecordingError(msg)
    return False


BACKEND = Backend(
    format=Format.ros2,
    what="rosbag2 directory",
    detect=_detect,
    claims=lambda entry: (entry / "metadata.yaml").is_file(),
    open=open_rosbag2,
)
