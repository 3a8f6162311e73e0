"""Atomic artefact writing with provenance: every output carries its inputs' hashes and parameters."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from ferlctl import __version__
from ferlctl.errors import ArtefactError


def sha256_path(path: Path) -> str:
    """SHA-256 of a file, or of every file below a directory (sorted relative names and contents)."""
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        if path.is_dir():
            digest.update(file.relative_to(path).as_posix().encode() + b"\0")
        with file.open("rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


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
    """Yield a temporary sibling of ``target``; rename it into place only if the block succeeds."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_directory(target: Path) -> Iterator[Path]:
    """Yield a temporary sibling directory; it replaces ``target`` only if the block succeeds."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        yield tmp
        if target.exists():
            shutil.rmtree(target) if target.is_dir() else target.unlink()
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


@contextlib.contextmanager
def staged_path(target: Path) -> Iterator[Path]:
    """Yield a not-yet-existing path in a hidden sibling folder (for writers that create their own file or
    folder); it replaces ``target`` only if the block succeeds."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        staged = staging / target.name
        yield staged
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()
        os.replace(staged, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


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
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **encoded})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


def read_table(path: Path, kind: str, required_keys: tuple[str, ...] = ()) -> tuple[pa.Table, dict[str, Any]]:
    """Read a ferlctl Parquet artefact and its decoded ``ferlctl.*`` metadata."""
    path = Path(path)
    if not path.is_file():
        msg = f"{path}: no such {kind} file"
        raise ArtefactError(msg)
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as err:
        msg = f"{path}: not a readable Parquet {kind} ({err})"
        raise ArtefactError(msg) from None
    raw = table.schema.metadata or {}
    meta = {k.decode()[len("ferlctl.") :]: json.loads(v) for k, v in raw.items() if k.startswith(b"ferlctl.")}
    missing = [k for k in required_keys if k not in meta]
    if missing:
        msg = f"{path}: not a ferlctl {kind} (metadata lacks {', '.join(missing)})"
        raise ArtefactError(msg)
    return table, meta
