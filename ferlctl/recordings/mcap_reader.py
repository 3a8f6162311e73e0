"""The mcap back-end: plain MCAP files and rosbag2 mcap storage.

Intact CDR recordings are read through rosbags' AnyReader (fastest); JSON channels, files without
a summary and damaged files are read record by record with the mcap library's StreamReader, which
yields every complete chunk before a cut.
"""

from __future__ import annotations

import struct
from collections import defaultdict
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ferlctl.errors import RecordingError
from ferlctl.recordings.base import Recording, TopicData, TopicInfo, register_schema, standard_typestore
from ferlctl.recordings.rosbags_reader import AnyReaderSource
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from pathlib import Path

    from rosbags.typesys.store import Typestore

    from ferlctl.progress import Progress


@dataclass
class _McapScan:
    """What one pass over MCAP files found: topics, per-topic messages, and salvage notes."""

    topics: dict[str, TopicInfo]
    typestore: Typestore
    times: dict[str, list[int]]
    raws: dict[str, list[bytes | memoryview]]
    notes: list[str]


def _scan_mcap(path: Path, files: list[Path], wanted: set[str] | None, *, salvage: bool) -> _McapScan:
    """Read MCAP files record by record with the mcap library; keep messages of ``wanted`` topics."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    typestore = standard_typestore()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    counts: dict[int, int] = defaultdict(int)
    times: dict[str, list[int]] = defaultdict(list)
    raws: dict[str, list[bytes | memoryview]] = defaultdict(list)
    notes: list[str] = []
    for file in files:
        with file.open("rb") as handle:
            try:
                for record in StreamReader(handle, skip_magic=False).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Message):
                        counts[record.channel_id] += 1
                        channel = channels[record.channel_id]
                        if wanted is None or channel.topic in wanted:
                            times[channel.topic].append(record.log_time)
                            raws[channel.topic].append(record.data)
            except (McapError, EOFError, struct.error, ValueError, KeyError, OSError) as err:
                recovered = sum(counts.values())
                if not salvage:
                    problem = f"{type(err).__name__}: {err}"
                    msg = f"{file}: corrupt or truncated MCAP ({problem}); set `salvage` to read its intact part"
                    raise RecordingError(msg) from None
                notes.append(f"{file.name}: truncated or corrupt; salvaged {recovered} messages before the damage")
    topics: dict[str, TopicInfo] = {}
    for cid, channel in channels.items():
        schema = schemas.get(channel.schema_id)
        msgtype = schema.name if schema is not None else channel.topic
        if schema is not None:
            register_schema(typestore, schema.name, schema.encoding, schema.data.decode())
        encoding = {"cdr": "cdr", "ros1": "ros1", "json": "json"}.get(channel.message_encoding)
        if encoding is None:
            msg = f"{path}: topic {channel.topic} uses unsupported message encoding {channel.message_encoding!r}"
            raise RecordingError(msg)
        previous = topics.get(channel.topic)
        count = counts[cid] + (previous.count if previous else 0)
        topics[channel.topic] = TopicInfo(channel.topic, msgtype, encoding, count)
    return _McapScan(topics, typestore, times, raws, notes)


class McapSource:
    """MCAP storage (plain files or rosbag2 mcap storage): AnyReader when intact and CDR, else mcap."""

    def __init__(self, path: Path, files: list[Path], scan: _McapScan, *, intact: bool) -> None:
        self.path, self.files, self.scan, self.intact = path, files, scan, intact

    def read(self, wanted: set[str], progress: Progress) -> dict[str, TopicData]:
        topics = {t: self.scan.topics[t] for t in wanted}
        if self.intact and all(info.encoding == "cdr" for info in topics.values()):
            from rosbags.highlevel import AnyReaderError

            try:
                data = AnyReaderSource(self.path, Format.ros2).read(wanted, progress)
            except (AnyReaderError, ValueError, KeyError, struct.error, OSError):
                data = {}  # damaged chunk: the record scan below names the problem
            if data and all(len(data[t].raws) == topics[t].count for t in wanted):
                return data
        scan = _scan_mcap(self.path, self.files, wanted, salvage=not self.intact)
        return {
            t: TopicData(info, scan.typestore, np.asarray(scan.times[t], dtype=np.int64), scan.raws[t])
            for t, info in topics.items()
        }


def _mcap_summary_topics(files: list[Path]) -> dict[str, TopicInfo] | None:
    """Topics from the MCAP summary sections, or None when a file has no usable summary."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    topics: dict[str, TopicInfo] = {}
    for file in files:
        try:
            with file.open("rb") as handle:
                summary = make_reader(handle).get_summary()
        except (McapError, EOFError, struct.error, ValueError, OSError):
            return None
        if summary is None or summary.statistics is None:
            return None
        counts = summary.statistics.channel_message_counts
        for cid, channel in summary.channels.items():
            schema = summary.schemas.get(channel.schema_id)
            encoding = {"cdr": "cdr", "ros1": "ros1", "json": "json"}.get(channel.message_encoding)
            if schema is None or encoding is None:
                return None
            previous = topics.get(channel.topic)
            count = counts.get(cid, 0) + (previous.count if previous else 0)
            topics[channel.topic] = TopicInfo(channel.topic, schema.name, encoding, count)
    return topics


def open_mcap_files(path: Path, files: list[Path], *, salvage: bool, fmt: Format = Format.mcap) -> Recording:
    """Open plain MCAP or rosbag2 mcap storage: topics from the summary, else from a record scan."""
    topics = _mcap_summary_topics(files)
    if topics is not None:
        scan = _McapScan(topics, standard_typestore(), {}, {}, [])
    else:  # no summary: streamed or truncated file, list topics by reading it through
        scan = _scan_mcap(path, files, set(), salvage=salvage)
    return Recording(path, fmt, scan.topics, McapSource(path, files, scan, intact=not scan.notes), scan.notes)
