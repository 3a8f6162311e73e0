"""Raw message access for ROS1 bags, rosbag2 directories (sqlite3 or mcap storage) and plain MCAP.

Fast paths use rosbags' AnyReader. The mcap library serves JSON-encoded channels and salvaging
truncated MCAP (its StreamReader yields every complete chunk before the cut); a sequential record
scan salvages truncated ROS1 bags. Every reader returns raw bytes plus the typestore to decode
them, so decoding can be done in bulk afterwards.
"""

from __future__ import annotations

import bz2
import json
import sqlite3
import struct
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.errors import RecordingError, UsageError

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    from rosbags.typesys.store import Typestore

FORMATS = ("ros1", "ros2", "mcap")
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_ROS1_MAGIC = b"#ROSBAG V2.0\n"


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
    reader: _Reader
    notes: list[str] = field(default_factory=list)

    def read(self, topics: Iterable[str], progress: Callable[[int], None] | None = None) -> dict[str, TopicData]:
        """Read every message of the given topics in log-time order."""
        wanted = set(topics)
        data = self.reader.read(wanted, progress)
        for name in wanted:
            if self.topics[name].count and not data[name].raws:
                msg = f"{self.path}: topic {name} lists {self.topics[name].count} messages but none could be read"
                raise RecordingError(msg)
        return data


class _Reader:
    """Reads raw messages of a set of topics; subclasses own one container kind."""

    def read(self, wanted: set[str], progress: Callable[[int], None] | None) -> dict[str, TopicData]:
        raise NotImplementedError


def detect_format(path: Path) -> str:
    """Container kind of ``path`` from its content (magic bytes or rosbag2 metadata)."""
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "ros2"
        msg = f"{path}: a directory without metadata.yaml is not a rosbag2 recording"
        raise RecordingError(msg)
    try:
        with path.open("rb") as handle:
            head = handle.read(16)
    except OSError as err:
        msg = f"{path}: cannot read ({err.strerror})"
        raise RecordingError(msg) from None
    if head.startswith(_MCAP_MAGIC):
        return "mcap"
    if head.startswith(_ROS1_MAGIC):
        return "ros1"
    if head.startswith(b"SQLite format 3"):
        msg = f"{path}: a bare rosbag2 sqlite3 file; pass its directory (with metadata.yaml) instead"
        raise RecordingError(msg)
    msg = f"{path}: unknown recording format (not a ROS1 bag, rosbag2 directory or MCAP file)"
    raise RecordingError(msg)


def expand_inputs(inputs: list[Path]) -> list[Path]:
    """Recordings named by the inputs: a folder that is no rosbag2 recording means its entries, sorted."""
    recordings: list[Path] = []
    for path in inputs:
        if not path.exists():
            msg = f"{path}: no such file or directory"
            raise UsageError(msg)
        if path.is_dir() and not (path / "metadata.yaml").is_file():
            entries = sorted(
                p
                for p in path.iterdir()
                if (p.is_file() and p.suffix in {".bag", ".mcap"}) or (p / "metadata.yaml").is_file()
            )
            if not entries:
                msg = f"{path}: the folder holds no .bag, .mcap or rosbag2 recording"
                raise RecordingError(msg)
            recordings.extend(entries)
        else:
            recordings.append(path)
    return recordings


def open_recording(path: Path, fmt: str | None = None, *, salvage: bool = False) -> Recording:
    """Open a recording of a detected (or forced) format and list its topics."""
    actual = detect_format(path)
    if fmt is not None and fmt != actual:
        msg = f"{path}: --format {fmt} was forced but the content is {actual}"
        raise RecordingError(msg)
    if actual == "mcap":
        return _open_mcap_files(path, [path], salvage=salvage)
    if actual == "ros2":
        storage = _rosbag2_storage(path)
        if storage[0] == "mcap":
            return _open_mcap_files(path, storage[1], salvage=salvage, fmt="ros2")
        return _open_anyreader(path, "ros2", sqlite_storage=True)
    try:
        return _open_anyreader(path, "ros1")
    except RecordingError:
        if not salvage:
            raise
        return _salvage_ros1(path)


def _rosbag2_storage(path: Path) -> tuple[str, list[Path]]:
    import yaml

    try:
        meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        storage = str(meta.get("storage_identifier", "sqlite3"))
        files = [path / rel for rel in meta["relative_file_paths"]]
    except (yaml.YAMLError, KeyError, TypeError) as err:
        msg = f"{path / 'metadata.yaml'}: malformed rosbag2 metadata ({err})"
        raise RecordingError(msg) from None
    missing = [f.name for f in files if not f.is_file()]
    if missing:
        msg = f"{path}: storage file(s) missing: {', '.join(missing)}"
        raise RecordingError(msg)
    return storage, files


def _standard_typestore() -> Typestore:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


class _AnyReaderSource(_Reader):
    """rosbags' AnyReader: ROS1 bags and sqlite3/mcap rosbag2 directories, fully indexed."""

    def __init__(self, path: Path, fmt: str, *, sqlite_storage: bool = False) -> None:
        from rosbags.highlevel import AnyReader

        self.path, self.fmt, self.sqlite_storage = path, fmt, sqlite_storage
        self.reader = AnyReader([path], default_typestore=_standard_typestore())
        self.reader.open()  # kept open until read(): parsing a bag's index twice costs as much as reading it

    def read(self, wanted: set[str], progress: Callable[[int], None] | None) -> dict[str, TopicData]:
        encoding = "ros1" if self.fmt == "ros1" else "cdr"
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
                if progress is not None and n % 8192 == 8191:
                    progress(8192)
        finally:
            self.reader.close()
        result = {
            name: TopicData(topics[name], typestore, np.asarray(times[name], dtype=np.int64), raws[name])
            for name in wanted
        }
        if self.sqlite_storage and any(topics[t].count and not result[t].raws for t in wanted):
            # rosbags yields nothing when QoS metadata and storage disagree: read the storage itself.
            result = _read_sqlite_storage(self.path, {t: topics[t] for t in wanted}, typestore)
        return result


def _anyreader_topics(connections: Iterable[Any], encoding: str) -> dict[str, TopicInfo]:
    counts: dict[str, int] = defaultdict(int)
    types: dict[str, str] = {}
    for conn in connections:
        counts[conn.topic] += conn.msgcount
        types[conn.topic] = conn.msgtype
    return {t: TopicInfo(t, types[t], encoding, counts[t]) for t in types}


def _open_anyreader(path: Path, fmt: str, *, sqlite_storage: bool = False) -> Recording:
    from rosbags.highlevel import AnyReaderError

    try:
        source = _AnyReaderSource(path, fmt, sqlite_storage=sqlite_storage)
        topics = _anyreader_topics(source.reader.connections, "ros1" if fmt == "ros1" else "cdr")
    except (AnyReaderError, OSError, ValueError, struct.error) as err:
        hint = " (pass --salvage to read its intact part)" if fmt == "ros1" else ""
        msg = f"{path}: corrupt or truncated {fmt} recording: {err}{hint}"
        raise RecordingError(msg) from None
    return Recording(path, fmt, topics, source)


def _read_sqlite_storage(path: Path, topics: dict[str, TopicInfo], typestore: Typestore) -> dict[str, TopicData]:
    _, files = _rosbag2_storage(path)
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


def _register_schema(typestore: Typestore, name: str, encoding: str, text: str) -> None:
    from rosbags.typesys import get_types_from_msg

    if name in typestore.fielddefs:
        return
    if encoding in {"ros2msg", "ros1msg"}:
        typestore.register(get_types_from_msg(text, name))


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

    typestore = _standard_typestore()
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
                    msg = f"{file}: corrupt or truncated MCAP ({problem}); pass --salvage to read its intact part"
                    raise RecordingError(msg) from None
                notes.append(f"{file.name}: truncated or corrupt; salvaged {recovered} messages before the damage")
    topics: dict[str, TopicInfo] = {}
    for cid, channel in channels.items():
        schema = schemas.get(channel.schema_id)
        msgtype = schema.name if schema is not None else channel.topic
        if schema is not None:
            _register_schema(typestore, schema.name, schema.encoding, schema.data.decode())
        encoding = {"cdr": "cdr", "ros1": "ros1", "json": "json"}.get(channel.message_encoding)
        if encoding is None:
            msg = f"{path}: topic {channel.topic} uses unsupported message encoding {channel.message_encoding!r}"
            raise RecordingError(msg)
        previous = topics.get(channel.topic)
        count = counts[cid] + (previous.count if previous else 0)
        topics[channel.topic] = TopicInfo(channel.topic, msgtype, encoding, count)
    return _McapScan(topics, typestore, times, raws, notes)


class _McapSource(_Reader):
    """MCAP storage (plain files or rosbag2 mcap storage): AnyReader when intact and CDR, else mcap."""

    def __init__(self, path: Path, files: list[Path], scan: _McapScan, *, intact: bool) -> None:
        self.path, self.files, self.scan, self.intact = path, files, scan, intact

    def read(self, wanted: set[str], progress: Callable[[int], None] | None) -> dict[str, TopicData]:
        topics = {t: self.scan.topics[t] for t in wanted}
        if self.intact and all(info.encoding == "cdr" for info in topics.values()):
            from rosbags.highlevel import AnyReaderError

            try:
                data = _AnyReaderSource(self.path, "ros2").read(wanted, progress)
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


def _open_mcap_files(path: Path, files: list[Path], *, salvage: bool, fmt: str = "mcap") -> Recording:
    topics = _mcap_summary_topics(files)
    if topics is not None:
        scan = _McapScan(topics, _standard_typestore(), {}, {}, [])
    else:  # no summary: streamed or truncated file, list topics by reading it through
        scan = _scan_mcap(path, files, set(), salvage=salvage)
    return Recording(path, fmt, scan.topics, _McapSource(path, files, scan, intact=not scan.notes), scan.notes)


class _Ros1Scan(_Reader):
    """Sequential scan of ROS1 bag records: recovers messages before a truncation point."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.topics: dict[str, TopicInfo] = {}
        self.typestore = _standard_typestore()
        self.times: dict[str, list[int]] = defaultdict(list)
        self.raws: dict[str, list[bytes | memoryview]] = defaultdict(list)
        self.recovered = 0
        self._conn_topic: dict[int, str] = {}
        data = path.read_bytes()
        self._walk(memoryview(data)[len(_ROS1_MAGIC) :])

    @staticmethod
    def _fields(header: memoryview) -> dict[str, bytes]:
        fields: dict[str, bytes] = {}
        pos = 0
        while pos + 4 <= len(header):
            (size,) = struct.unpack_from("<I", header, pos)
            entry = bytes(header[pos + 4 : pos + 4 + size])
            name, _, value = entry.partition(b"=")
            fields[name.decode()] = value
            pos += 4 + size
        return fields

    def _walk(self, buf: memoryview) -> None:
        from rosbags.typesys import get_types_from_msg

        pos = 0
        while pos + 4 <= len(buf):
            (hlen,) = struct.unpack_from("<I", buf, pos)
            if pos + 8 + hlen > len(buf):
                return
            header = self._fields(buf[pos + 4 : pos + 4 + hlen])
            (dlen,) = struct.unpack_from("<I", buf, pos + 4 + hlen)
            start = pos + 8 + hlen
            op = header.get("op", b"\0")[0]
            if start + dlen > len(buf):
                if op == 0x05 and header.get("compression", b"none") == b"none":
                    self._walk(buf[start:])  # the cut chunk's complete records
                return
            payload = buf[start : start + dlen]
            pos = start + dlen
            if op == 0x05:
                compression = header.get("compression", b"none").decode()
                if compression == "bz2":
                    payload = memoryview(bz2.decompress(payload))
                elif compression == "lz4":
                    import lz4.frame

                    payload = memoryview(lz4.frame.decompress(payload))
                self._walk(payload)
            elif op == 0x07:
                conn = struct.unpack("<I", header["conn"])[0]
                info = self._fields(payload)
                topic = header["topic"].decode()
                msgtype = info["type"].decode()
                msgtype = msgtype if "/msg/" in msgtype else msgtype.replace("/", "/msg/", 1)
                if msgtype not in self.typestore.fielddefs:
                    self.typestore.register(get_types_from_msg(info["message_definition"].decode(), msgtype))
                self._conn_topic[conn] = topic
                self.topics.setdefault(topic, TopicInfo(topic, msgtype, "ros1", 0))
            elif op == 0x02:
                conn = struct.unpack("<I", header["conn"])[0]
                secs, nsecs = struct.unpack("<II", header["time"])
                topic = self._conn_topic[conn]
                self.times[topic].append(secs * 1_000_000_000 + nsecs)
                self.raws[topic].append(bytes(payload))
                self.recovered += 1

    def read(self, wanted: set[str], progress: Callable[[int], None] | None) -> dict[str, TopicData]:
        result = {}
        for name in wanted:
            order = np.argsort(np.asarray(self.times[name], dtype=np.int64), kind="stable")
            raws = [self.raws[name][i] for i in order]
            times = np.asarray(self.times[name], dtype=np.int64)[order]
            info = TopicInfo(name, self.topics[name].msgtype, "ros1", len(raws))
            result[name] = TopicData(info, self.typestore, times, raws)
        return result


def _salvage_ros1(path: Path) -> Recording:
    try:
        scan = _Ros1Scan(path)
    except (KeyError, struct.error, ValueError, OSError) as err:
        msg = f"{path}: corrupt ROS1 bag, nothing could be salvaged ({err})"
        raise RecordingError(msg) from None
    topics = {t: TopicInfo(t, i.msgtype, "ros1", len(scan.raws[t])) for t, i in scan.topics.items()}
    note = f"{path.name}: truncated or corrupt; salvaged {scan.recovered} messages before the damage"
    return Recording(path, "ros1", topics, scan, [note])
