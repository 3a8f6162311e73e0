"""Our MCAP scanner, for damage and salvage: plain MCAP files and rosbag2 mcap storage, chunk by chunk.

The summary (checked against its CRC) lists the chunks, channels and message counts; each chunk is
then read on its own with the mcap library and its CRC checked, so damage stays in one chunk. A
file without a readable summary is walked record by record (salvage only), as far as its
framing survives.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from io import BytesIO
from typing import TYPE_CHECKING

from ferlctl.errors import RecordingError
from ferlctl.progress import SILENT
from ferlctl.recordings.recording import BrokenRecordError, Collector, Readout, Recording, TopicInfo
from ferlctl.recordings.typestore import register_schema, standard_typestore
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from mcap.records import Channel, Chunk, Schema
    from mcap.summary import Summary
    from rosbags.typesys.store import Typestore

    from ferlctl.progress import Progress

MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 9 + 20
_ENCODINGS = {"cdr": "cdr", "ros1": "ros1", "json": "json"}


def _problem(err: Exception) -> str:
    """A decoding failure in a few words (the libraries' texts vary)."""
    from mcap.stream_reader import CRCValidationError

    return "checksum mismatch" if isinstance(err, CRCValidationError) else f"{type(err).__name__}: {err}"


def checked_summary(buf: memoryview) -> Summary | None:
    """The file's summary, checked against the footer's CRC; raises BrokenRecordError when it is unreadable."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    end = len(buf) - len(MCAP_MAGIC)
    if len(buf) < len(MCAP_MAGIC) + _FOOTER_SIZE or bytes(buf[end:]) != MCAP_MAGIC:
        raise BrokenRecordError(len(buf), "no footer: the file is truncated")
    summary_start, _offsets, crc = struct.unpack_from("<QQI", buf, end - 20)
    if summary_start > end - _FOOTER_SIZE:
        raise BrokenRecordError(end - _FOOTER_SIZE, "corrupt footer")
    if crc and summary_start and zlib.crc32(buf[summary_start : end - 4]) != crc:
        raise BrokenRecordError(summary_start, "summary checksum mismatch")
    try:
        return make_reader(BytesIO(buf)).get_summary()
    except (McapError, EOFError, struct.error, ValueError, UnicodeDecodeError) as err:
        raise BrokenRecordError(summary_start, _problem(err)) from None


def channel_topics(
    path: Path, schemas: dict[int, Schema], channels: dict[int, Channel], counts: dict[str, int]
) -> dict[str, TopicInfo]:
    """Every channel's topic, message type (its schema's name) and encoding, with the given counts."""
    topics: dict[str, TopicInfo] = {}
    for channel in channels.values():
        schema = schemas.get(channel.schema_id)
        encoding = _ENCODINGS.get(channel.message_encoding)
        if encoding is None:
            unknown = channel.message_encoding
            msg = f"{path}: topic {channel.topic} uses unsupported message encoding {unknown!r}"
            raise RecordingError(msg)
        msgtype = schema.name if schema is not None else channel.topic
        topics[channel.topic] = TopicInfo(channel.topic, msgtype, encoding, counts.get(channel.topic, 0))
    return topics


def register_schemas(
    typestore: Typestore, path: Path, schemas: dict[int, Schema], channels: dict[int, Channel], wanted: set[str]
) -> None:
    """Add the embedded schemas of the ``wanted`` topics' channels (JSON needs none) to ``typestore``."""
    for channel in channels.values():
        schema = schemas.get(channel.schema_id)
        if channel.topic in wanted and schema is not None and channel.message_encoding != "json":
            register_schema(typestore, schema.name, schema.encoding, schema.data.decode(errors="replace"), path)


@dataclass
class McapFile:
    """One MCAP file's bytes, its summary (None: unreadable or absent), and what it defines."""

    path: Path
    buf: memoryview
    summary: Summary | None
    schemas: dict[int, Schema]
    channels: dict[int, Channel]


class McapSource:
    """MCAP storage files: chunk-wise reads, damage handled by a Collector."""

    def __init__(self, path: Path, files: list[Path], *, salvage: bool) -> None:
        self.path, self.salvage = path, salvage
        self.files: list[McapFile] = []
        for file in files:
            try:
                buf = memoryview(file.read_bytes())
            except OSError as err:
                msg = f"{file}: cannot read ({err.strerror})"
                raise RecordingError(msg) from None
            if bytes(buf[: len(MCAP_MAGIC)]) != MCAP_MAGIC:
                msg = f"{file}: not an MCAP file (its magic bytes are damaged)"
                raise RecordingError(msg)
            try:
                summary = checked_summary(buf)
            except BrokenRecordError as err:
                if not salvage:
                    problem = f"at byte {err.offset} ({err.problem})"
                    msg = f"{file}: truncated or corrupt {problem}; set `salvage` to read its intact part"
                    raise RecordingError(msg) from None
                summary = None
            schemas = dict(summary.schemas) if summary else {}
            channels = dict(summary.channels) if summary else {}
            self.files.append(McapFile(file, buf, summary, schemas, channels))

    def stated(self) -> dict[str, int]:
        """Messages per topic as the summaries' statistics state them (empty unless every file has them)."""
        counts: dict[str, int] = {}
        for file in self.files:
            if file.summary is None or file.summary.statistics is None:
                return {}
            for cid, count in file.summary.statistics.channel_message_counts.items():
                topic = file.channels[cid].topic if cid in file.channels else f"channel {cid}"
                counts[topic] = counts.get(topic, 0) + count
        return counts

    def collect(self, wanted: set[str] | None, progress: Progress) -> Collector:
        """Messages of the ``wanted`` topics (all with None) from every file."""
        out = Collector(wanted, salvage=self.salvage)
        for file in self.files:
            if file.summary is not None and file.summary.chunk_indexes:
                for index in sorted(file.summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                    at = index.chunk_start_offset
                    try:
                        opcode, length = struct.unpack_from("<BQ", file.buf, at)
                        if opcode != 0x06 or 9 + length != index.chunk_length:
                            raise BrokenRecordError(at, "the summary points at no chunk")
                        self._chunk(file, out, at, length, progress)
                    except (BrokenRecordError, struct.error) as err:
                        problem = err.problem if isinstance(err, BrokenRecordError) else "beyond the end of the file"
                        out.damaged(file.path, "corrupt chunk", at, problem)
            else:
                self._walk(file, out, progress)
        return out

    def _chunk(self, file: McapFile, out: Collector, at: int, length: int, progress: Progress) -> None:
        """The records of the chunk record at byte ``at``; raises BrokenRecordError when it does not decode or check."""
        from mcap.data_stream import ReadDataStream
        from mcap.exceptions import McapError
        from mcap.records import Chunk
        from mcap.stream_reader import breakup_chunk
        from zstandard import ZstdError

        try:
            chunk: Chunk = Chunk.read(ReadDataStream(BytesIO(file.buf[at + 9 : at + 9 + length])))
            records = breakup_chunk(chunk, validate_crc=True)
        except (
            McapError,
            ZstdError,
            EOFError,
            struct.error,
            ValueError,
            RuntimeError,
            OverflowError,
            MemoryError,
        ) as err:
            raise BrokenRecordError(at, _problem(err)) from None
        self._records(file, out, records, at)
        progress.advance(len(records))

    def _cut_chunk(self, file: McapFile, out: Collector, at: int) -> None:
        """The complete records of an uncompressed chunk that the end of the file cuts."""
        from mcap.records import Chunk
        from mcap.stream_reader import breakup_chunk

        buf = file.buf
        head = at + 9 + 28  # start and end times, uncompressed size and CRC, then the compression
        if head + 4 > len(buf) or struct.unpack_from("<I", buf, head)[0] != 0:
            return  # compressed (or too short to say): nothing before the cut is readable
        start = end = head + 4 + 8
        while end + 9 <= len(buf) and end + 9 + struct.unpack_from("<Q", buf, end + 1)[0] <= len(buf):
            end += 9 + struct.unpack_from("<Q", buf, end + 1)[0]
        start_ns, end_ns = struct.unpack_from("<QQ", buf, at + 9)
        chunk = Chunk("", bytes(buf[start:end]), end_ns, start_ns, 0, end - start)
        try:
            self._records(file, out, breakup_chunk(chunk), at)
        except (BrokenRecordError, EOFError, struct.error, ValueError, UnicodeDecodeError):
            return  # the damage reaches into the complete records too: the cut is reported all the same

    def _records(self, file: McapFile, out: Collector, records: Sequence[object], at: int) -> None:
        """Schemas, channels and messages of a chunk (or top-level), added to ``out``."""
        from mcap.records import Channel, Message, Schema

        messages: list[Message] = []
        for record in records:
            if isinstance(record, Schema):
                file.schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                file.channels.setdefault(record.id, record)
            elif isinstance(record, Message):
                if record.channel_id not in file.channels:
                    raise BrokenRecordError(at, f"message on unknown channel {record.channel_id}")
                messages.append(record)
        for message in messages:
            out.add(file.channels[message.channel_id].topic, message.log_time, message.data)

    def _walk(self, file: McapFile, out: Collector, progress: Progress) -> None:
        """Every record from the start, as far as the framing holds (files without a summary)."""
        from mcap.data_stream import ReadDataStream
        from mcap.exceptions import McapError
        from mcap.records import Channel, Message, Schema

        readers = {0x03: Schema.read, 0x04: Channel.read}
        pos, buf = len(MCAP_MAGIC), file.buf
        while True:
            if pos + 9 > len(buf):
                out.damaged(file.path, "truncated record", pos, "the file ends without its footer")
                return
            opcode, length = struct.unpack_from("<BQ", buf, pos)
            if pos + 9 + length > len(buf):
                if opcode == 0x06:
                    self._cut_chunk(file, out, pos)
                out.damaged(file.path, "truncated record", pos, "the file ends inside it")
                return
            if opcode == 0x02:  # footer: the end
                return
            if opcode == 0 or 0x11 < opcode < 0x80:
                out.damaged(
                    file.path, "corrupt record", pos, f"unknown opcode {opcode:#04x}; nothing after it is readable"
                )
                return
            body = buf[pos + 9 : pos + 9 + length]
            try:
                if opcode == 0x06:
                    self._chunk(file, out, pos, length, progress)
                elif opcode == 0x05:
                    self._records(file, out, [Message.read(ReadDataStream(BytesIO(body)), length)], pos)
                elif opcode in readers:
                    self._records(file, out, [readers[opcode](ReadDataStream(BytesIO(body)))], pos)
            except BrokenRecordError as err:
                out.damaged(file.path, "corrupt chunk", err.offset, err.problem)
            except (McapError, EOFError, struct.error, ValueError, OverflowError) as err:
                out.damaged(file.path, "corrupt record", pos, _problem(err))
            pos += 9 + length

    def topics(self, counts: dict[str, int]) -> dict[str, TopicInfo]:
        """Every channel's topic, message type and encoding, with the given counts."""
        topics: dict[str, TopicInfo] = {}
        for file in self.files:
            topics.update(channel_topics(file.path, file.schemas, file.channels, counts))
        return topics

    def read(self, wanted: set[str], progress: Progress) -> Readout:
        """The wanted topics' messages, with their schemas registered for decoding."""
        out = self.collect(wanted, progress)
        typestore = standard_typestore()
        for file in self.files:
            register_schemas(typestore, file.path, file.schemas, file.channels, wanted)
        topics = self.topics(dict(out.counts))
        return Readout(out.topic_data({t: topics[t] for t in wanted}, typestore), out.losses())


def open_mcap_files(
    path: Path, files: list[Path], *, salvage: bool, fmt: Format = Format.mcap, stated: dict[str, int] | None = None
) -> Recording:
    """Open plain MCAP or rosbag2 mcap storage: topics from the summaries, else from a record scan.

    ``stated``: the per-topic counts a rosbag2 ``metadata.yaml`` gives (else the summaries' statistics).
    """
    source = McapSource(path, files, salvage=salvage)
    counts = source.stated()
    if any(file.summary is None for file in source.files):
        counts = dict(source.collect(set(), SILENT).counts)  # no summary: list topics by reading it through
    return Recording(path, fmt, source.topics(counts), source, stated=stated if stated is not None else source.stated())
