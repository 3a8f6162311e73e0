"""Our rosbag2 sqlite3 reader, for damage and salvage: rosbags' AnyReader for the types, SQL for the messages.

SQL reads the storage even when QoS metadata and storage disagree (AnyReader then yields nothing),
and lets a damaged database be read row block by row block, skipping what SQLite cannot read.
"""

from __future__ import annotations

import sqlite3
from typing import TYPE_CHECKING

from ferlctl.errors import RecordingError
from ferlctl.recordings.recording import Collector, Readout, Recording, TopicInfo
from ferlctl.recordings.typestore import standard_typestore
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from collections.abc import Iterable
    from pathlib import Path

    from rosbags.typesys.store import Typestore

    from ferlctl.progress import Progress

_BLOCK = 256  # rows read per query when salvaging
_SELECT = "SELECT id, topic_id, timestamp, data FROM messages"


def _add_rows(file: Path, out: Collector, names: dict[int, str], rows: Iterable[tuple[object, ...]]) -> None:
    """Message rows into ``out``; a row whose columns have the wrong types is damage."""
    for row_id, topic_id, stamp, data in rows:
        if not (isinstance(stamp, int) and isinstance(data, bytes) and topic_id in names):
            out.damaged(file, "corrupt database row", None, f"message id {row_id} has a bad topic, stamp or payload")
            continue
        out.add(names[topic_id], stamp, data)


def _typestore(path: Path) -> Typestore:
    """The recording's own definitions when rosbags can open it, else the standard ROS 2 ones."""
    from rosbags.highlevel import AnyReader, AnyReaderError

    try:
        with AnyReader([path], default_typestore=standard_typestore()) as reader:
            return reader.typestore
    except (AnyReaderError, sqlite3.Error, OSError, KeyError, ValueError):
        return standard_typestore()  # damage shows when the messages are read


class SqliteSource:
    """rosbag2 sqlite3 storage files, read with SQL."""

    def __init__(self, path: Path, files: list[Path], topics: dict[str, TopicInfo], *, salvage: bool) -> None:
        self.path, self.files, self.topics, self.salvage = path, files, topics, salvage

    def _file(self, file: Path, out: Collector, progress: Progress) -> None:
        with sqlite3.connect(f"file:{file}?mode=ro", uri=True) as db:
            names = dict(db.execute("SELECT id, name FROM topics"))
            if not self.salvage:
                problems = [row[0] for row in db.execute("PRAGMA quick_check")]
                if problems != ["ok"]:
                    first = problems[0].splitlines()[-1]
                    out.damaged(file, "corrupt database", None, f"{first}; {len(problems)} problem(s) in all")
                _add_rows(file, out, names, db.execute(f"{_SELECT} ORDER BY id"))
                return
            last = db.execute("SELECT max(id) FROM messages").fetchone()[0] or 0
            for lo in range(0, last + 1, _BLOCK):
                try:
                    rows = db.execute(f"{_SELECT} WHERE id >= ? AND id < ? ORDER BY id", (lo, lo + _BLOCK)).fetchall()
                except sqlite3.DatabaseError as err:
                    out.damaged(file, "corrupt database rows", None, f"ids {lo} to {lo + _BLOCK - 1}: {err}")
                    continue
                _add_rows(file, out, names, rows)
                progress.advance(len(rows))

    def read(self, wanted: set[str], progress: Progress) -> Readout:
        """The wanted topics' messages, decoded later with the recording's definitions."""
        out = Collector(wanted, salvage=self.salvage)
        for file in self.files:
            try:
                self._file(file, out, progress)
            except sqlite3.Error as err:
                out.damaged(file, "unreadable database", None, str(err))
        typestore = _typestore(self.path)
        return Readout(out.topic_data({t: self.topics[t] for t in wanted}, typestore), out.losses())


def open_sqlite3(path: Path, files: list[Path], topics: dict[str, TopicInfo], *, salvage: bool) -> Recording:
    """Open rosbag2 sqlite3 storage; ``topics`` (with their stated counts) come from its metadata."""
    if not files:
        msg = f"{path}: the metadata lists no storage files"
        raise RecordingError(msg)
    source = SqliteSource(path, files, topics, salvage=salvage)
    return Recording(path, Format.ros2, topics, source, stated={t: i.count for t, i in topics.items()})
