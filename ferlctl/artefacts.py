"""Atomic artefact writing with provenance: every output carries its inputs' hashes and parameters."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from ferlctl import __version__, runtime
from ferlctl.errors import ArtefactError, UsageError
from ferlctl.outputs import claimed, regular_files, replaceable, special_kind


def sha256_path(path: Path) -> str:
    """SHA-256 of a file, or of every file below a directory (sorted relative names and contents); anything
    below that is no regular file (a FIFO, a device, a link to one) is refused by name, never read."""
    digest = hashlib.sha256()
    directory = path.is_dir()
    for file in regular_files(path) if directory else [path]:
        if directory:
            digest.update(file.relative_to(path).as_posix().encode() + b"\0")
        with file.open("rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def check_digest(path: Path, expected: object, record: Path) -> None:
    """Refuse ``path`` when its SHA-256 differs from the one ``record`` holds (silent corruption)."""
    if isinstance(expected, str) and sha256_path(path) != expected:
        msg = f"{path}: its SHA-256 differs from the one recorded in {record.name}; the file is corrupt"
        raise ArtefactError(msg)


def provenance(stage: str, inputs: list[Path], parameters: Mapping[str, Any]) -> dict[str, Any]:
    """The provenance record every artefact embeds: stage, ferlctl version, input hashes, parameters."""
    return {
        "stage": stage,
        "ferlctl_version": __version__,
        "inputs": [{"path": str(p), "sha256": sha256_path(p)} for p in inputs],
        "parameters": dict(parameters),
    }


@contextlib.contextmanager
def atomic_path(target: Path) -> Iterator[Path]:
    """Yield a temporary sibling of ``target``; it replaces ``target`` only if the block succeeds."""
    target = Path(target)
    with writing(target):
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=runtime.temporary_prefix(target), suffix=".tmp", dir=target.parent)
        os.close(fd)
    tmp = Path(tmp_name)
    try:
        with writing(target):
            yield tmp
            if target.is_dir() and not target.is_symlink():  # a file name was meant; never swallow a folder
                raise IsADirectoryError(target)
            _publish(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_directory(target: Path) -> Iterator[Path]:
    """Yield a temporary sibling directory; it replaces ``target`` only if the block succeeds."""
    with staged_path(target) as staged:
        staged.mkdir()
        yield staged


@contextlib.contextmanager
def staged_path(target: Path) -> Iterator[Path]:
    """Yield a not-yet-existing path in a hidden sibling folder (for writers that create their own file or
    folder); it replaces ``target`` only if the block succeeds."""
    target = Path(target)
    with writing(target):
        target.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=runtime.temporary_prefix(target), suffix=".tmp", dir=target.parent))
    try:
        with writing(target):
            yield staging / target.name
            _publish(staging / target.name, target)
    finally:
        runtime.remove(staging)


def _publish(staged: Path, target: Path) -> None:
    """Move a finished output into place: under the folder's lock, check again what is at ``target`` now
    (another process may have written there since the claim), set the old output aside, move the new in;
    then delete the old one."""
    _publish_mode(staged)
    with runtime.folder_lock(target.parent):
        claim = claimed(target)
        if claim is not None:
            replaceable(target, *claim)
        aside = runtime.replace(staged, target)
    if aside is not None:
        runtime.remove(aside)


def write_json(path: Path, payload: Mapping[str, Any]) -> None:
    """Write JSON atomically, keys in a stable order so reruns produce identical bytes."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")


def read_json(path: Path, kind: str) -> dict[str, Any]:
    """Read a JSON artefact, with a one-line error naming the file when it is missing or malformed."""
    try:
        payload = json.loads(Path(path).read_text())
    except FileNotFoundError:
        msg = f"{path}: no such {kind}"
        raise ArtefactError(msg) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        msg = f"{path}: not a valid {kind} ({err})"
        raise ArtefactError(msg) from None
    if not isinstance(payload, dict):
        msg = f"{path}: not a valid {kind} (expected a JSON object)"
        raise ArtefactError(msg)
    return payload


def write_table(path: Path, table: pa.Table, metadata: Mapping[str, Any]) -> None:
    """Write a Parquet table atomically with JSON metadata entries (``ferlctl.<key>``)."""
    encoded = {f"ferlctl.{k}".encode(): json.dumps(v, sort_keys=True).encode() for k, v in metadata.items()}
    encoded[_DIGEST_KEY] = json.dumps(_footer_digest(encoded)).encode()
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **encoded})
    with atomic_path(path) as tmp:  # page checksums: a flipped bit in the data is found on read
        pq.write_table(table, tmp, compression="zstd", write_page_checksum=True)


#: The metadata's own checksum: page checksums cover the data pages, not the footer (a flip in a column's name,
#: type or row count leaves a column missing or pages unreadable, which readers refuse by name).
_DIGEST_KEY = b"ferlctl.digest"


def _footer_digest(entries: Mapping[bytes, bytes]) -> str:
    """SHA-256 of the ``ferlctl.*`` metadata entries."""
    digest = hashlib.sha256()
    for key in sorted(k for k in entries if k != _DIGEST_KEY):
        digest.update(key + b"\0" + entries[key] + b"\0")
    return digest.hexdigest()


def read_table(path: Path, kind: str, required_keys: tuple[str, ...] = ()) -> tuple[pa.Table, dict[str, Any]]:
    """Read a ferlctl Parquet artefact and its decoded ``ferlctl.*`` metadata."""
    path = Path(path)
    if not path.exists():
        msg = f"{path}: no such {kind} file"
        raise UsageError(msg)
    if path.is_dir():
        msg = f"{path}: a folder, not a {kind} file"
        raise ArtefactError(msg)
    if not path.is_file():
        msg = f"{path}: {special_kind(path.stat().st_mode)}, not a {kind} file"
        raise ArtefactError(msg)
    try:  # one file, read directly: pq.read_table would import pyarrow.dataset and pandas (~0.4 s)
        with pq.ParquetFile(path, page_checksum_verification=True) as parquet:
            table = parquet.read()
        raw = {k: v for k, v in (table.schema.metadata or {}).items() if k.startswith(b"ferlctl.")}
        meta = {k.decode()[len("ferlctl.") :]: json.loads(v) for k, v in raw.items() if k != _DIGEST_KEY}
    except (pa.ArrowException, OSError, ValueError) as err:
        msg = f"{path}: not a readable Parquet {kind} ({' '.join(str(err).split())}); the file may be corrupt"
        raise ArtefactError(msg) from None
    recorded = raw.pop(_DIGEST_KEY, None)  # artefacts written before the digest carry none
    if recorded is not None and recorded != json.dumps(_footer_digest(raw)).encode():
        msg = f"{path}: its metadata differs from what was written; the file is corrupt"
        raise ArtefactError(msg)
    missing = [k for k in required_keys if k not in meta]
    if missing:
        msg = f"{path}: not a ferlctl {kind} (metadata lacks {', '.join(missing)})"
        raise ArtefactError(msg)
    return table, meta


def _publish_mode(path: Path) -> None:
    """Give a finished artefact the permissions the user's umask asks for (temporaries are 0600/0700)."""
    mask = os.umask(0)
    os.umask(mask)
    paths = [path, *path.rglob("*")] if path.is_dir() else [path]
    for item in paths:
        os.chmod(item, (0o777 if item.is_dir() else 0o666) & ~mask)


@contextlib.contextmanager
def writing(target: Path) -> Iterator[None]:
    """Turn the operating system's refusal to write ``target`` into a one-line error."""
    try:
        yield
    except IsADirectoryError:
        msg = f"{target}: is a folder; give a file name"
        raise ArtefactError(msg) from None
    except OSError as err:
        msg = f"{target}: cannot write ({err.strerror or err})"
        raise ArtefactError(msg) from None
