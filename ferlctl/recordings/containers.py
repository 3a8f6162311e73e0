"""Which recordings the inputs name, what container each is (by content), and which back-end reads it.

Detection by content lives here only: MCAP and ROS1 by their magic bytes, rosbag2 by its
``metadata.yaml``. Back-ends: ``rosbags_reader`` (rosbags' AnyReader, sqlite3 fallback),
``mcap_reader`` (the mcap library, also for rosbag2 mcap storage) and ``ros1_scan`` (salvage).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from ferlctl.errors import RecordingError, UsageError
from ferlctl.recordings.base import TopicInfo
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.recordings.base import Recording

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0\n"
#: The newest rosbag2 metadata version rosbags (and so this reader) understands.
ROSBAG2_VERSIONS = 9


def detect_format(path: Path) -> Format:
    """Container kind of ``path`` from its content (magic bytes or rosbag2 metadata)."""
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return Format.ros2
        msg = f"{path}: a directory without metadata.yaml is not a rosbag2 recording"
        raise RecordingError(msg)
    try:
        with path.open("rb") as handle:
            head = handle.read(16)
    except OSError as err:
        msg = f"{path}: cannot read ({err.strerror})"
        raise RecordingError(msg) from None
    if head.startswith(MCAP_MAGIC):
        return Format.mcap
    if head.startswith(ROS1_MAGIC):
        return Format.ros1
    if head.startswith(b"SQLite format 3"):
        msg = f"{path}: a bare rosbag2 sqlite3 file; pass its directory (with metadata.yaml) instead"
        raise RecordingError(msg)
    msg = f"{path}: unknown recording format (not a ROS1 bag, rosbag2 directory or MCAP file)"
    raise RecordingError(msg)


def expand_inputs(inputs: list[Path]) -> list[Path]:
    """Recordings named by the inputs: a folder that is no rosbag2 recording means its entries, sorted.

    The same recording named twice (directly or through its folder) is refused: it would duplicate traces.
    """
    recordings: list[Path] = []
    for path in inputs:
        if not path.exists():
            msg = f"{path}: no such file or directory"
            raise UsageError(msg)
        if path.is_dir() and not (path / "metadata.yaml").is_file():
            try:
                entries = sorted(
                    p
                    for p in path.iterdir()
                    if (p.is_file() and p.suffix in {".bag", ".mcap"}) or (p / "metadata.yaml").is_file()
                )
            except OSError as err:
                msg = f"{path}: cannot list the folder ({err.strerror})"
                raise RecordingError(msg) from None
            if not entries:
                msg = f"{path}: the folder holds no .bag, .mcap or rosbag2 recording"
                raise RecordingError(msg)
            recordings.extend(entries)
        else:
            recordings.append(path)
    seen: dict[Path, Path] = {}
    for path in recordings:
        key = path.resolve()
        if key in seen:
            msg = f"{path}: named twice (also as {seen[key]}); each recording may be given once"
            raise UsageError(msg)
        seen[key] = path
    return recordings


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


def open_recording(path: Path, fmt: Format | None = None, *, salvage: bool = False) -> Recording:
    """Open a recording of a detected (or forced) format with its back-end, and list its topics."""
    from ferlctl.recordings import mcap_reader, ros1_scan, rosbags_reader

    actual = detect_format(path)
    if fmt is not None and fmt != actual:
        msg = f"{path}: the format was forced to {fmt} but the content is {actual}"
        raise RecordingError(msg, parameter="fmt", value=str(fmt))
    if actual is Format.mcap:
        return mcap_reader.open_mcap_files(path, [path], salvage=salvage)
    if actual is Format.ros2:
        meta = rosbag2_metadata(path)
        if meta.storage == "mcap":
            stated = {t: i.count for t, i in meta.topics.items()}
            return mcap_reader.open_mcap_files(path, meta.files, salvage=salvage, fmt=Format.ros2, stated=stated)
        return rosbags_reader.open_sqlite3(path, meta.files, meta.topics, salvage=salvage)
    return ros1_scan.open_ros1(path, salvage=salvage)
