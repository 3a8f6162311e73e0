"""Atomic artefact writing with provenance: every output carries its inputs' hashes and parameters."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from ferlctl import __version__
from ferlctl.errors import ArtefactError, UsageError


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
    with writing(target):
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=_tmp_prefix(target), suffix=".tmp", dir=target.parent)
        os.close(fd)
    tmp = Path(tmp_name)
    try:
        with writing(target):
            yield tmp
            _publish_mode(tmp)
            os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_directory(target: Path) -> Iterator[Path]:
    """Yield a temporary sibling directory; it replaces ``target`` only if the block succeeds."""
    target = Path(target)
    with writing(target):
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=_tmp_prefix(target), suffix=".tmp", dir=target.parent))
    try:
        with writing(target):
            yield tmp
            _publish_mode(tmp)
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
    with writing(target):
        target.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=_tmp_prefix(target), suffix=".tmp", dir=target.parent))
    try:
        staged = staging / target.name
        with writing(target):
            yield staged
            _publish_mode(staged)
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
    if not path.exists():
        msg = f"{path}: no such {kind} file"
        raise UsageError(msg)
    if not path.is_file():
        msg = f"{path}: a folder, not a {kind} file"
        raise ArtefactError(msg)
    try:  # one file, read directly: pq.read_table would import pyarrow.dataset and pandas (~0.4 s)
        with pq.ParquetFile(path) as parquet:
            table = parquet.read()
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


# --- outputs: never an input, never the user's own files, stale temporaries cleared ----------------

#: Marker in the names of ferlctl's temporary files, with the writing process's id.
_TMP_MARK = ".ferlctl-"


def _tmp_prefix(target: Path) -> str:
    return f".{target.name}{_TMP_MARK}{os.getpid()}-"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clear_stale_temporaries(target: Path) -> list[Path]:
    """Remove temporaries of ``target`` that a killed ferlctl run left behind (its process is gone)."""
    removed: list[Path] = []
    if not target.parent.is_dir():
        return removed
    for leftover in target.parent.glob(f".{glob_escape(target.name)}{_TMP_MARK}*.tmp"):
        pid_text = leftover.name[len(f".{target.name}{_TMP_MARK}") :].split("-", 1)[0]
        if pid_text.isdigit() and not _alive(int(pid_text)):
            shutil.rmtree(leftover, ignore_errors=True) if leftover.is_dir() else leftover.unlink(missing_ok=True)
            removed.append(leftover)
    return removed


def glob_escape(name: str) -> str:
    """``name`` with glob metacharacters escaped."""
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


def artefact_kind(path: Path) -> str | None:
    """What ferlctl artefact ``path`` is (its schema or stage), or None when ferlctl did not write it."""
    try:
        if path.is_dir():
            return _directory_kind(path)
        if path.suffix == ".json":
            schema = json.loads(path.read_text()).get("schema")
            return str(schema) if isinstance(schema, str) and schema.startswith("ferlctl.") else None
        if path.suffix == ".html":  # a page that states its kind in its head
            found = re.search(rb'<meta name="ferlctl-artefact" content="(ferlctl\.[a-z.-]+)"', path.read_bytes()[:4096])
            return found.group(1).decode() if found else None
        if path.suffix == ".csv":  # a ratings CSV names its kind on its first (comment) line
            with path.open() as handle:
                first = handle.readline()
            return first[2:].split()[0] if first.startswith("# ferlctl.") else None
        if path.suffix == ".parquet":
            metadata = pq.read_schema(path).metadata or {}
            stage = json.loads(metadata.get(b"ferlctl.provenance", b"{}")).get("stage")
            return f"ferlctl.{stage}" if stage else None
        return _recording_kind(path)
    except (OSError, ValueError, AttributeError, pa.ArrowException):
        return None


def _directory_kind(path: Path) -> str | None:
    if (path / "metadata.yaml").is_file():  # a rosbag2 recording ferlctl simulated
        text = (path / "metadata.yaml").read_text()
        return "ferlctl.recording" if "ferlctl_version" in text else None
    for name in ("feature.json", "report.json", "corrections.json", "REWARD.json"):
        if (path / name).is_file():
            schema = json.loads((path / name).read_text()).get("schema")
            return str(schema) if isinstance(schema, str) and schema.startswith("ferlctl.") else None
    entries = list(path.iterdir())
    if entries and all(e.name.startswith("seed-") and (e / "feature.json").is_file() for e in entries):
        return "ferlctl.ensemble"
    if entries and all(e.name.startswith("seed-") and (e / "REWARD.json").is_file() for e in entries):
        return _directory_kind(entries[0])  # one reward per seed: the kind of its members
    return "ferlctl.empty" if not entries else None


def _recording_kind(path: Path) -> str | None:
    with path.open("rb") as handle:
        head = handle.read(1 << 16)
    return "ferlctl.recording" if b"ferlctl_version" in head else None


def _overlaps(output: Path, source: Path) -> bool:
    return output == source or source in output.parents or output in source.parents


def claim_output(output: Path, kind: str, inputs: list[Path], *, force: bool = False) -> str | None:
    """Check that ``output`` may be written as a ``kind`` artefact; returns what it will replace, if anything.

    Refused: an output that is, holds or lies inside an input; an existing path ferlctl did not write;
    another kind of ferlctl artefact unless ``force``; a parent that is a file or not writable.
    """
    resolved = Path(os.path.abspath(output))
    for source in inputs:
        if _overlaps(resolved, Path(os.path.abspath(source))) or (
            source.exists() and output.exists() and os.path.samefile(source, output)
        ):
            msg = f"{output}: is, holds or lies inside the input {source}; choose another output"
            raise ArtefactError(msg, parameter="output", value=str(output))
    parent = resolved.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        msg = f"{output}: cannot be created, {parent} is a file"
        raise ArtefactError(msg)
    if not os.access(parent, os.W_OK | os.X_OK):
        msg = f"{output}: cannot write in {parent} (permission denied)"
        raise ArtefactError(msg)
    clear_stale_temporaries(resolved)
    if not output.exists():
        return None
    found = artefact_kind(output)
    what = "folder" if output.is_dir() else "file"
    if found is None:
        msg = f"{output}: an existing {what} that ferlctl did not write; refusing to replace it"
        raise ArtefactError(msg)
    if found == "ferlctl.empty":
        return None
    if found != kind and not force:
        held, wanted = found.removeprefix("ferlctl."), kind.removeprefix("ferlctl.")
        msg = f"{output}: holds a {held}, not a {wanted}; replacing it needs `force`"
        raise ArtefactError(msg)
    return f"{found.removeprefix('ferlctl.')} {output}"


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
