"""Plain MCAP files: recognised by their magic bytes, read with the mcap library, chunk CRCs validated.

The footer's summary CRC is checked first (the library does not); our chunk scanner (``mcap_scan``)
takes over for salvage, for a file without a summary, and whenever the library fails or reads
other counts than the summary states: it names the damaged chunk by byte offset.
"""

from __future__ import annotations

import struct
from collections import defaultdict
from functools import partial
from io import BytesIO
from typing import TYPE_CHECKING

from ferlctl.errors import RecordingError
from ferlctl.recordings.mcap_scan import (
    MCAP_MAGIC,
    channel_topics,
    checked_summary,
    open_mcap_files,
    register_schemas,
)
from ferlctl.recordings.recording import (
    Backend,
    BrokenRecordError,
    Readout,
    Recording,
    TopicInfo,
    library_first,
    sorted_topic,
)
from ferlctl.recordings.typestore import standard_typestore
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from pathlib import Path

    from mcap.summary import Summary

    from ferlctl.progress import Progress

LIBRARY = "mcap"


class NoIndexError(Exception):
    """The file has no summary to read it by: our scanner walks it."""


def _errors() -> tuple[type[Exception], ...]:
    """What the mcap library raises on a damaged file (its own errors, the decompressors', the bare ones)."""
    from mcap.exceptions import McapError
    from zstandard import ZstdError

    return (
        McapError,
        ZstdError,
        BrokenRecordError,
        NoIndexError,
        EOFError,
        ValueError,
        KeyError,
        IndexError,
        RuntimeError,
        OverflowError,
        MemoryError,
        struct.error,
    )


def _buffer(path: Path) -> memoryview:
    try:
        return memoryview(path.read_bytes())
    except OSError as err:
        msg = f"{path}: cannot read ({err.strerror})"
        raise RecordingError(msg) from None


class LibraryReader:
    """Reads the wanted topics with the mcap library, every chunk's CRC checked."""

    def __init__(self, path: Path, buf: memoryview, summary: Summary, topics: dict[str, TopicInfo]) -> None:
        self.path, self.buf, self.summary, self.topics = path, buf, summary, topics

    def read(self, wanted: set[str], progress: Progress) -> Readout:
        """The wanted topics' raw messages, chunk by chunk as the library's seeking reader goes (without its
        per-message queue: sorted here), with their schemas registered."""
        from mcap.data_stream import ReadDataStream
        from mcap.records import Chunk, Message
        from mcap.stream_reader import breakup_chunk

        typestore = standard_typestore()
        register_schemas(typestore, self.path, self.summary.schemas, self.summary.channels, wanted)
        topic_of = {cid: c.topic for cid, c in self.summary.channels.items() if c.topic in wanted}
        times: dict[str, list[int]] = defaultdict(list)
        raws: dict[str, list[bytes | memoryview]] = defaultdict(list)
        stream = BytesIO(self.buf)
        for index in sorted(self.summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            if index.message_index_offsets and topic_of.keys().isdisjoint(index.message_index_offsets):
                continue
            stream.seek(index.chunk_start_offset + 1 + 8)
            for record in breakup_chunk(Chunk.read(ReadDataStream(stream)), validate_crc=True):
                if isinstance(record, Message) and record.channel_id in topic_of:
                    topic = topic_of[record.channel_id]
                    times[topic].append(record.log_time)
                    raws[topic].append(record.data)
        progress.advance(sum(len(r) for r in raws.values()))
        return Readout({t: sorted_topic(self.topics[t], typestore, times[t], raws[t]) for t in wanted})


def _library(path: Path) -> Recording:
    """Topics and counts from the summary (checked against the footer's CRC) and its statistics."""
    buf = _buffer(path)
    summary = checked_summary(buf)
    if summary is None or not summary.chunk_indexes or summary.statistics is None:
        raise NoIndexError
    stated: dict[str, int] = defaultdict(int)
    for cid, count in summary.statistics.channel_message_counts.items():
        stated[summary.channels[cid].topic if cid in summary.channels else f"channel {cid}"] += count
    topics = channel_topics(path, summary.schemas, summary.channels, stated)
    reader = LibraryReader(path, buf, summary, topics)
    return Recording(path, Format.mcap, topics, reader, stated=dict(stated), library=LIBRARY)


def open_mcap(path: Path, *, salvage: bool) -> Recording:
    """Open a plain MCAP file through the mcap library, or through our scanner for damage and salvage."""
    return library_first(partial(_library, path), partial(_scan, path), _errors(), salvage=salvage)


def _scan(path: Path, salvage: bool) -> Recording:
    return open_mcap_files(path, [path], salvage=salvage)


BACKEND = Backend(
    format=Format.mcap,
    what="MCAP file",
    detect=lambda _path, head: head.startswith(MCAP_MAGIC),
    claims=lambda entry: entry.is_file() and entry.suffix == ".mcap",
    open=open_mcap,
)
