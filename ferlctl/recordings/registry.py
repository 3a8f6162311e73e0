"""Which recordings the inputs name, and which back-end reads each: the one table of container kinds.

Every back-end owns its detection (magic bytes, or a rosbag2 folder's ``metadata.yaml``) and its
reading (see :class:`~ferlctl.recordings.recording.Backend`); this module only asks them in turn,
as rosbags' ``STORAGE_PLUGINS`` does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ferlctl.errors import RecordingError, UsageError
from ferlctl.recordings import mcap_file, ros1, rosbag2

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.recordings.recording import Backend, Recording
    from ferlctl.vocabulary import Format

#: Every container kind ferlctl reads, in the order the unknown-format message names them.
BACKENDS: tuple[Backend, ...] = (ros1.BACKEND, rosbag2.BACKEND, mcap_file.BACKEND)


def backend_of(path: Path) -> Backend:
    """The back-end whose detection recognises ``path`` (a file by its first bytes, a folder by its layout)."""
    head = b""
    if not path.is_dir():
        try:
            with path.open("rb") as handle:
                head = handle.read(16)
        except OSError as err:
            msg = f"{path}: cannot read ({err.strerror})"
            raise RecordingError(msg) from None
    for backend in BACKENDS:
        if backend.detect(path, head):
            return backend
    kinds = [backend.what for backend in BACKENDS]
    msg = f"{path}: unknown recording format (not a {', '.join(kinds[:-1])} or {kinds[-1]})"
    raise RecordingError(msg)


def detect_format(path: Path) -> Format:
    """Container kind of ``path`` from its content (magic bytes or rosbag2 metadata)."""
    return backend_of(path).format


def _claimed(entry: Path) -> bool:
    return any(backend.claims(entry) for backend in BACKENDS)


def expand_inputs(inputs: list[Path]) -> list[Path]:
    """Recordings named by the inputs: a folder that is no rosbag2 recording means its entries, sorted.

    The same recording named twice (directly or through its folder) is refused: it would duplicate traces.
    """
    recordings: list[Path] = []
    for path in inputs:
        if not path.exists():
            msg = f"{path}: no such file or directory"
            raise UsageError(msg)
        if path.is_dir() and not _claimed(path):
            try:
                entries = sorted(p for p in path.iterdir() if _claimed(p))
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


def open_recording(path: Path, fmt: Format | None = None, *, salvage: bool = False) -> Recording:
    """Open a recording of a detected (or forced) format with its back-end, and list its topics."""
    backend = backend_of(path)
    if fmt is not None and fmt != backend.format:
        msg = f"{path}: the format was forced to {fmt} but the content is {backend.format}"
        raise RecordingError(msg, parameter="fmt", value=str(fmt))
    return backend.open(path, salvage=salvage)
