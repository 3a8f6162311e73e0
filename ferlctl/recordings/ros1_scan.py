"""Our ROS1 bag scanner, for damage and salvage: a bag's index, then its chunks one by one.

rosbags' bag reader (``ros1``) parses the whole index and every chunk header before yielding a
message, so one bad byte anywhere makes the bag unreadable and its errors carry no byte offset. Here the index
(written last) gives the chunks' positions and message counts; every chunk is read on its own
(plain, bz2 or lz4) and checked against those counts. A bag without a readable index is walked
record by record up to the damage (salvage only).
"""

from __future__ import annotations

import bz2
import struct
from collections import defaultdict
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ferlctl.errors import RecordingError
from ferlctl.progress import SILENT
from ferlctl.recordings.recording import BrokenRecordError, Collector, Readout, Recording, TopicInfo
from ferlctl.recordings.typestore import register_schema, standard_typestore
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.progress import Progress

ROS1_MAGIC = b"#ROSBAG V2.0\n"
_MESSAGE, _BAG_HEADER, _INDEX_DATA, _CHUNK, _CHUNK_INFO, _CONNECTION = 0x02, 0x03, 0x04, 0x05, 0x06, 0x07


@dataclass(frozen=True)
class Record:
    """One bag record: its header fields, its data, and where the next record starts."""

    op: int
    fields: dict[str, bytes]
    data: memoryview
    end: int


def parse_fields(buf: memoryview, offset: int) -> dict[str, bytes]:
    """``name=value`` entries, each prefixed by its length: a record header or a connection's data."""
    fields: dict[str, bytes] = {}
    cursor = 0
    while cursor < len(buf):
        (size,) = struct.unpack_from("<I", buf, cursor) if cursor + 4 <= len(buf) else (len(buf),)
        name, eq, value = bytes(buf[cursor + 4 : cursor + 4 + size]).partition(b"=")
        if cursor + 4 + size > len(buf) or not eq or not name.isascii():
            raise BrokenRecordError(offset, "malformed record header")
        fields[name.decode()] = value
        cursor += 4 + size
    return fields


def read_record(buf: memoryview, pos: int, base: int = 0) -> Record:
    """The record at ``pos`` of ``buf`` (``base``: the offset of ``buf`` in the file, for errors)."""
    if pos + 4 > len(buf):
        raise BrokenRecordError(base + pos, "truncated record")
    (hlen,) = struct.unpack_from("<I", buf, pos)
    stop = pos + 4 + hlen
    if stop + 4 > len(buf):
        raise BrokenRecordError(base + pos, "truncated record header")
    fields = parse_fields(buf[pos + 4 : stop], base + pos)
    (dlen,) = struct.unpack_from("<I", buf, stop)
    if stop + 4 + dlen > len(buf):
        raise BrokenRecordError(base + pos, "truncated record data")
    if len(fields.get("op", b"")) != 1:
        raise BrokenRecordError(base + pos, "record without an op code")
    return Record(fields["op"][0], fields, buf[stop + 4 : stop + 4 + dlen], stop + 4 + dlen)


def _cut_chunk(buf: memoryview, pos: int) -> memoryview | None:
    """The data present of an uncompressed chunk that the end of the file cuts, else None."""
    if pos + 4 > len(buf):
        return None
    (hlen,) = struct.unpack_from("<I", buf, pos)
    if pos + 8 + hlen > len(buf):
        return None
    fields = parse_fields(buf[pos + 4 : pos + 4 + hlen], pos)
    if fields.get("op") != bytes([_CHUNK]) or fields.get("compression", b"none") != b"none":
        return None
    return buf[pos + 8 + hlen :]


def _uint(record: Record, name: str, size: int, offset: int) -> int:
    raw = record.fields.get(name, b"")
    if len(raw) != size:
        raise BrokenRecordError(offset, f"record lacks a {size}-byte {name!r}")
    return int.from_bytes(raw, "little")


def _stamp(record: Record, offset: int) -> int:
    nsecs, secs = divmod(_uint(record, "time", 8, offset), 1 << 32)  # secs then nsecs, little-endian
    return secs * 1_000_000_000 + nsecs


@dataclass(frozen=True)
class Connection:
    """A bag connection: topic, ROS1 type name and embedded definition."""

    topic: str
    msgtype: str
    definition: str


def _connection(record: Record, offset: int) -> tuple[int, Connection]:
    conn = _uint(record, "conn", 4, offset)
    info = parse_fields(record.data, offset)
    try:
        topic, msgtype = record.fields["topic"].decode(), info["type"].decode()
        definition = info.get("message_definition", b"").decode()
    except (KeyError, UnicodeDecodeError):
        raise BrokenRecordError(offset, "malformed connection record") from None
    return conn, Connection(topic, msgtype if "/msg/" in msgtype else msgtype.replace("/", "/msg/", 1), definition)


@dataclass(frozen=True)
class ChunkInfo:
    """Where a chunk lies and how many messages of each connection the index says it holds."""

    pos: int
    counts: dict[int, int]


class Ros1Bag:
    """A ROS1 bag: its index (connections, chunk positions and counts) and a chunk-wise reader."""

    def __init__(self, path: Path, *, salvage: bool) -> None:
        self.path, self.salvage = path, salvage
        try:
            self.buf = memoryview(path.read_bytes())
        except OSError as err:
            msg = f"{path}: cannot read ({err.strerror})"
            raise RecordingError(msg) from None
        self.connections: dict[int, Connection] = {}
        self.chunks: list[ChunkInfo] | None = None
        self.index_problem = ""
        try:
            self._read_index()
        except BrokenRecordError as err:
            if not salvage:
                msg = (
                    f"{path}: corrupt bag index at byte {err.offset} ({err.problem}); set `salvage` to read its chunks"
                )
                raise RecordingError(msg) from None
            self.connections, self.chunks, self.index_problem = {}, None, f"index unreadable: {err.problem}"

    def _read_index(self) -> None:
        header = read_record(self.buf, len(ROS1_MAGIC))
        start = len(ROS1_MAGIC)
        if header.op != _BAG_HEADER:
            raise BrokenRecordError(start, "no bag header record")
        pos = _uint(header, "index_pos", 8, start)
        conn_count, chunk_count = _uint(header, "conn_count", 4, start), _uint(header, "chunk_count", 4, start)
        if pos == 0:
            raise BrokenRecordError(start, "the bag has no index (an unfinished recording)")
        chunks = []
        for n in range(conn_count + chunk_count):
            record = read_record(self.buf, pos)
            expected = _CONNECTION if n < conn_count else _CHUNK_INFO
            if record.op != expected:
                raise BrokenRecordError(pos, f"index record {n} has op {record.op:#04x}, not {expected:#04x}")
            if record.op == _CONNECTION:
                conn, connection = _connection(record, pos)
                self.connections[conn] = connection
            else:
                pairs = struct.iter_unpack("<II", bytes(record.data[: len(record.data) // 8 * 8]))
                chunks.append(ChunkInfo(_uint(record, "chunk_pos", 8, pos), dict(pairs)))
            pos = record.end
        self.chunks = sorted(chunks, key=lambda c: c.pos)

    def stated(self) -> dict[str, int]:
        """Messages per topic as the index states them (empty without an index)."""
        counts: dict[str, int] = defaultdict(int)
        for chunk in self.chunks or []:
            for conn, count in chunk.counts.items():
                if conn in self.connections:
                    counts[self.connections[conn].topic] += count
        return dict(counts)

    def read(self, wanted: set[str] | None, progress: Progress) -> Collector:
        """Messages of the ``wanted`` topics (all with None), chunk by chunk; damage per Collector."""
        out = Collector(wanted, salvage=self.salvage)
        if self.chunks is None:
            try:
                self._walk(out, self.buf, len(ROS1_MAGIC), 0, None, progress)
            except BrokenRecordError as err:
                out.damaged(self.path, "corrupt record", err.offset, f"{err.problem}; nothing after it is readable")
            else:  # without an index, a clean end may still be a cut between chunks
                out.damaged(self.path, "end of the bag", None, self.index_problem)
            return out
        for chunk in self.chunks:
            try:
                record = read_record(self.buf, chunk.pos)
                if record.op != _CHUNK:
                    raise BrokenRecordError(chunk.pos, "the index points at no chunk")
                self._chunk(out, record, chunk, progress)
            except BrokenRecordError as err:
                out.damaged(self.path, "corrupt chunk", err.offset, err.problem)
        return out

    def _chunk(self, out: Collector, record: Record, info: ChunkInfo | None, progress: Progress) -> None:
        """Messages of one chunk record; raises BrokenRecordError when it does not decompress or parse."""
        offset = record.end - len(record.data)
        compression = record.fields.get("compression", b"none")
        try:
            if compression == b"bz2":
                payload = memoryview(bz2.decompress(record.data))
            elif compression == b"lz4":
                import lz4.frame

                payload = memoryview(lz4.frame.decompress(record.data))
            elif compression == b"none":
                payload = record.data
            else:
                raise BrokenRecordError(offset, f"unknown chunk compression {compression[:20]!r}")
        except (OSError, ValueError, RuntimeError, EOFError) as err:
            raise BrokenRecordError(
                offset, f"{compression.decode(errors='replace')} data does not decompress: {err}"
            ) from None
        found = self._walk(out, payload, 0, offset, info, progress)
        if info is not None and found != {c: n for c, n in info.counts.items() if n}:
            got, stated = sum(found.values()), sum(info.counts.values())
            raise BrokenRecordError(offset, f"holds {got} messages where the index states {stated}")

    def _walk(
        self, out: Collector, buf: memoryview, pos: int, base: int, info: ChunkInfo | None, progress: Progress
    ) -> dict[int, int]:
        """Records of ``buf`` from ``pos``: messages and connections (inside a chunk), chunks (outside)."""
        found: dict[int, int] = defaultdict(int)
        inside = info is not None or base > 0
        while pos < len(buf):
            try:
                record = read_record(buf, pos, base)
            except BrokenRecordError:
                cut = None if inside else _cut_chunk(buf, pos)
                if cut is None:
                    raise
                self._walk(out, cut, 0, base + len(buf) - len(cut), None, progress)  # its complete records
                raise
            at = base + pos
            if record.op == _MESSAGE:
                conn = _uint(record, "conn", 4, at)
                if conn not in self.connections:
                    raise BrokenRecordError(at, f"message of unknown connection {conn}")
                out.add(self.connections[conn].topic, _stamp(record, at), record.data)
                found[conn] += 1
                if len(out.counts) and sum(found.values()) % 4096 == 0:
                    progress.advance(4096)
            elif record.op == _CONNECTION:
                conn, connection = _connection(record, at)
                self.connections.setdefault(conn, connection)
            elif record.op == _CHUNK and not inside:
                try:
                    self._chunk(out, record, None, progress)
                except BrokenRecordError as err:
                    out.damaged(self.path, "corrupt chunk", err.offset, err.problem)
            elif inside or record.op not in {_BAG_HEADER, _INDEX_DATA, _CHUNK_INFO}:
                raise BrokenRecordError(at, f"unexpected record op {record.op:#04x}")
            pos = record.end
        return found


def open_ros1(path: Path, *, salvage: bool) -> Recording:
    """Open a ROS1 bag (any file name): topics and stated counts from its index, else from a scan."""
    bag = Ros1Bag(path, salvage=salvage)
    counts = bag.stated() if bag.chunks is not None else dict(bag.read(None, SILENT).counts)
    topics = {c.topic: TopicInfo(c.topic, c.msgtype, "ros1", counts.get(c.topic, 0)) for c in bag.connections.values()}
    return Recording(path, Format.ros1, topics, Ros1Reader(bag), stated=bag.stated())


class Ros1Reader:
    """Reads a bag's wanted topics and registers their embedded message definitions."""

    def __init__(self, bag: Ros1Bag) -> None:
        self.bag = bag

    def read(self, wanted: set[str], progress: Progress) -> Readout:
        """The wanted topics' messages, decoded later with the bag's own definitions."""
        typestore = standard_typestore("ros1")
        topics = {c.topic: c for c in self.bag.connections.values() if c.topic in wanted}
        for connection in topics.values():
            register_schema(typestore, connection.msgtype, "ros1msg", connection.definition, self.bag.path)
        out = self.bag.read(wanted, progress)
        infos = {t: TopicInfo(t, c.msgtype, "ros1", out.counts[t]) for t, c in topics.items()}
        return Readout(out.topic_data(infos, typestore), out.losses())
