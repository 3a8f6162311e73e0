"""Which recordings the inputs name, what container each is (by content), and which back-end reads it.

Detection by content lives here only: MCAP and ROS1 by their magic bytes, rosbag2 by its
``metadata.yaml``. Back-ends: ``rosbags_reader`` (rosbags' AnyReader, sqlite3 fallback),
``mcap_reader`` (the mcap library, also for rosbag2 mcap storage) and ``ros1_scan`` (salvage).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ferlctl.errors import RecordingError, UsageError
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.recordings.base import Recording

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0\n"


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


def rosbag2_storage(path: Path) -> tuple[str, list[Path]]:
    """Storage identifier and storage files of a rosbag2 directory, from its metadata.yaml."""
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
        storage, files = rosbag2_storage(path)
        if storage == "mcap":
            return mcap_reader.open_mcap_files(path, files, salvage=salvage, fmt=Format.ros2)
        return rosbags_reader.open_anyreader(path, Format.ros2, sqlite_files=files)
    try:
        return rosbags_reader.open_anyreader(path, Format.ros1)
    except RecordingError:
        if not salvage:
            raise
        return ros1_scan.salvage_ros1(path)
