"""The ROS1 salvage back-end: a sequential scan of bag records that keeps what precedes damage.

rosbags needs a bag's index (written last); a cut or damaged bag has none, so this reads records
in file order, through complete chunks (plain, bz2 or lz4), and stops at the first broken one.
"""

from __future__ import annotations

import bz2
import struct
from collections import defaultdict
from typing import TYPE_CHECKING

import numpy as np

from ferlctl.errors import RecordingError
from ferlctl.recordings.base import Recording, TopicData, TopicInfo, standard_typestore
from ferlctl.recordings.containers import ROS1_MAGIC
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.progress import Progress


class Ros1Scan:
    """Sequential scan of ROS1 bag records: recovers messages before a truncation point."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.topics: dict[str, TopicInfo] = {}
        self.typestore = standard_typestore()
        self.times: dict[str, list[int]] = defaultdict(list)
        self.raws: dict[str, list[bytes | memoryview]] = defaultdict(list)
        self.recovered = 0
        self._conn_topic: dict[int, str] = {}
        data = path.read_bytes()
        self._walk(memoryview(data)[len(ROS1_MAGIC) :])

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

    def read(self, wanted: set[str], progress: Progress) -> dict[str, TopicData]:
        result = {}
        for name in wanted:
            order = np.argsort(np.asarray(self.times[name], dtype=np.int64), kind="stable")
            raws = [self.raws[name][i] for i in order]
            times = np.asarray(self.times[name], dtype=np.int64)[order]
            info = TopicInfo(name, self.topics[name].msgtype, "ros1", len(raws))
            result[name] = TopicData(info, self.typestore, times, raws)
        return result


def salvage_ros1(path: Path) -> Recording:
    """Open a damaged ROS1 bag by scanning its records up to the damage."""
    try:
        scan = Ros1Scan(path)
    except (KeyError, struct.error, ValueError, OSError) as err:
        msg = f"{path}: corrupt ROS1 bag, nothing could be salvaged ({err})"
        raise RecordingError(msg) from None
    topics = {t: TopicInfo(t, i.msgtype, "ros1", len(scan.raws[t])) for t, i in scan.topics.items()}
    note = f"{path.name}: truncated or corrupt; salvaged {scan.recovered} messages before the damage"
    return Recording(path, Format.ros1, topics, scan, [note])
