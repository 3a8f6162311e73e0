"""Atomic artefact writing with provenance: every output carries its inputs' hashes and parameters."""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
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


def read_json(path: Path, kind: str, schema: str) -> dict[str, Any]:
    """Read a JSON artefact validated against ``schemas/<schema>.schema.json``; every refusal (missing, a folder,
    too large or deep, not JSON, a NaN or Infinity, a field against its schema) is one line naming the file."""
    path = Path(path)
    _regular_file(path, kind, ArtefactError)
    with path.open("rb") as handle:
        data = handle.read(MAX_JSON_BYTES + 1)
    payload = decode_json(data, str(path), kind)
    if not isinstance(payload, dict):
        msg = f"{path}: not a valid {kind} (expected a JSON object)"
        raise ArtefactError(msg)
    validate(payload, schema, str(path))
    return payload


#: Bounds on any JSON ferlctl reads back (files and Parquet metadata entries): a hand-made file can neither
#: make the decoder recurse nor be read whole when it is absurdly large.
MAX_JSON_BYTES = 64 << 20
MAX_JSON_DEPTH = 64


class _NonFinite(str):
    """A NaN/Infinity literal, kept aside by the decoder so the field holding it can be named."""


def decode_json(data: bytes, where: str, kind: str, *, at: tuple[str, ...] = ()) -> Any:
    """JSON from bytes, bounded in size and depth (checked before decoding, which would recurse), UTF-8 only;
    a NaN or Infinity literal anywhere is refused by its field (``at``: the field path of ``data`` itself)."""
    place = f"{where}: metadata {_field(at)}" if at else where
    if len(data) > MAX_JSON_BYTES:
        msg = f"{place}: larger than {MAX_JSON_BYTES >> 20} MiB; not a {kind} ferlctl wrote"
        raise ArtefactError(msg)
    if _depth(data) > MAX_JSON_DEPTH:
        msg = f"{place}: nested deeper than {MAX_JSON_DEPTH} levels; not a {kind} ferlctl wrote"
        raise ArtefactError(msg)
    seen: list[str] = []

    def constant(name: str) -> object:
        seen.append(name)
        return _NonFinite(name)

    try:
        payload = json.loads(data.decode("utf-8"), parse_constant=constant)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        msg = f"{place}: not a valid {kind} ({err})"
        raise ArtefactError(msg) from None
    if seen:
        field = _first_nonfinite(payload, at)
        msg = f"{where}: {_field(field)}: expected a finite number, got {seen[0]}"
        raise ArtefactError(msg)
    return payload


def _depth(data: bytes) -> int:
    """How deep the brackets of a JSON text nest, strings left out; bytes operations only (no Python loop)."""
    marks = data.translate(None, _NOT_MARKS).replace(b"\\\\", b"").replace(b'\\"', b"").replace(b"\\", b"")
    brackets = np.frombuffer(b"".join(marks.split(b'"')[::2]), np.uint8)  # outside strings: every other part
    if not len(brackets):
        return 0
    step = np.where((brackets == ord("[")) | (brackets == ord("{")), 1, -1).astype(np.int32)
    return int(np.cumsum(step, dtype=np.int32).max())


#: Every byte but brackets, quotes and backslashes: what :func:`_depth` deletes before counting.
_NOT_MARKS = bytes(c for c in range(256) if c not in b'[]{}"\\')


def _first_nonfinite(value: object, at: tuple[object, ...]) -> tuple[object, ...]:
    """Where the first NaN/Infinity literal of a decoded document sits (depth is bounded, so recursion is)."""
    if isinstance(value, _NonFinite):
        return at
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, item in items:
        found = _first_nonfinite(item, (*at, key))
        if found or isinstance(item, _NonFinite):
            return found
    return ()


def _field(at: tuple[object, ...] | Any) -> str:
    """A field path as a reader would write it: ``training.layers``, ``terms[0].feature``."""
    text = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in at).lstrip(".")
    return (text if len(text) <= 200 else text[:197] + "...") or "(the document)"


@functools.cache
def _validator(schema: str) -> Any:
    """The compiled validator of ``ferlctl/schemas/<schema>.schema.json`` (jsonschema imported on first use)."""
    import jsonschema
    from referencing import Registry, Resource

    def retrieve(uri: str) -> Resource:
        return Resource.from_contents(_schema_document(uri.rsplit("/", 1)[-1].removesuffix(".schema.json")))

    registry: Registry = Registry(retrieve=retrieve)  # type: ignore[call-arg]
    return jsonschema.Draft202012Validator(_schema_document(schema), registry=registry)


@functools.cache
def _schema_document(schema: str) -> dict[str, Any]:
    """A schema shipped with the package (``ferlctl/schemas``, also linked from the project's ``schemas/``)."""
    from importlib.resources import files

    document: dict[str, Any] = json.loads(files("ferlctl").joinpath(f"schemas/{schema}.schema.json").read_text())
    return document


def validate(document: object, schema: str, where: str) -> None:
    """Refuse ``document`` unless it satisfies the schema: one line with the field and what was expected."""
    validator = _validator(schema)
    error = min(validator.iter_errors(document), key=lambda e: -len(e.absolute_path), default=None)
    while error is not None and error.validator in ("oneOf", "anyOf") and error.context:
        error = _closest(error.context)
    if error is not None:
        msg = f"{where}: {_explain(error)}"
        raise ArtefactError(msg)


def _closest(alternatives: list[Any]) -> Any:
    """Of the errors of a ``oneOf``/``anyOf``, the deepest of the alternative that failed least."""
    by_branch: dict[object, list[Any]] = {}
    for error in alternatives:
        by_branch.setdefault(error.relative_schema_path[0], []).append(error)
    fewest = min(by_branch.values(), key=len)
    return min(fewest, key=lambda e: -len(e.absolute_path))


_TYPES = {
    "integer": "an integer",
    "number": "a number",
    "string": "a string",
    "object": "a JSON object",
    "array": "a list",
    "boolean": "true or false",
    "null": "null",
}


def _explain(error: Any) -> str:
    """``<field path>: expected <what>, got <value>`` for one schema violation."""
    path, schema, kind = list(error.absolute_path), error.schema, error.validator
    if kind == "required":
        missing = next(k for k in error.validator_value if k not in error.instance)
        return f"{_field((*path, missing))}: missing"
    if kind == "additionalProperties" and error.validator_value is False:
        extra = sorted(set(error.instance) - set(schema.get("properties", {})))
        return f"{_field((*path, extra[0] if extra else '?'))}: not a field of this artefact"
    if kind == "type":
        types = error.validator_value if isinstance(error.validator_value, list) else [error.validator_value]
        what = " or ".join(_TYPES.get(str(t), str(t)) for t in types)
    elif kind == "const":
        what = json.dumps(error.validator_value)
    elif kind == "enum":
        what = "one of " + ", ".join(json.dumps(v) for v in error.validator_value)
    elif kind in ("minimum", "exclusiveMinimum", "maximum", "exclusiveMaximum"):
        what = f"{_TYPES.get(str(schema.get('type')), 'a number')}"
    elif kind in ("minItems", "minLength", "minProperties"):
        what = f"at least {error.validator_value} {'character' if kind == 'minLength' else 'item'}(s)"
    elif kind in ("maxItems", "maxLength", "maxProperties"):
        what = f"at most {error.validator_value} {'character' if kind == 'maxLength' else 'item'}(s)"
    elif kind == "pattern":
        what = f"a string matching {error.validator_value}"
    else:
        what = " ".join(error.message.split())[:120]
        return f"{_field(path)}: {what}"
    bounds = [f"{op} {schema[key]}" for key, op in _BOUNDS if key in schema]
    what = " ".join([what, " and ".join(bounds)]) if kind in ("type", *(k for k, _ in _BOUNDS)) and bounds else what
    return f"{_field(path)}: expected {what}, got {_short(error.instance)}"


_BOUNDS = (("minimum", ">="), ("exclusiveMinimum", ">"), ("maximum", "<="), ("exclusiveMaximum", "<"))


def _short(value: object) -> str:
    """A value as JSON, cut to a readable length (a hand-edited field may hold anything)."""
    if isinstance(value, dict | list):
        return "a JSON object" if isinstance(value, dict) else "a list"
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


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


def _regular_file(path: Path, kind: str, missing: type[Exception]) -> None:
    """Refuse a missing path (``missing``), a folder or a special file (a FIFO, a device) before opening it."""
    if not path.exists():
        msg = f"{path}: no such {kind}"
        raise missing(msg)
    if path.is_dir():
        msg = f"{path}: a folder, not a {kind}"
        raise ArtefactError(msg)
    if not path.is_file():
        msg = f"{path}: {special_kind(path.stat().st_mode)}, not a {kind}"
        raise ArtefactError(msg)


def read_table(path: Path, kind: str, schema: str | Mapping[str, str]) -> tuple[pa.Table, dict[str, Any]]:
    """Read a ferlctl Parquet artefact and its ``ferlctl.*`` metadata, validated against
    ``schemas/<schema>.schema.json`` as ``{columns: {name: arrow type}, <key>: <entry>...}`` (a mapping: the
    schema of the first metadata key present, for readers taking several kinds); the columns its metadata
    names (the schema's ``x-columns``: ``<key>/<field>`` formatted by ``as``) must be there, and every column
    free of nulls unless the schema's ``x-nullable`` names it and, when floating point, of NaN/inf."""
    path = Path(path)
    _regular_file(path, f"{kind} file", UsageError)
    try:  # one file, read directly: pq.read_table would import pyarrow.dataset and pandas (~0.4 s)
        with pq.ParquetFile(path, page_checksum_verification=True) as parquet:
            table = parquet.read()
    except (pa.ArrowException, OSError, ValueError) as err:
        msg = f"{path}: not a readable Parquet {kind} ({' '.join(str(err).split())}); the file may be corrupt"
        raise ArtefactError(msg) from None
    raw = {k: v for k, v in (table.schema.metadata or {}).items() if k.startswith(b"ferlctl.")}
    recorded = raw.pop(_DIGEST_KEY, None)  # artefacts written before the digest carry none
    if recorded is not None and recorded != json.dumps(_footer_digest(raw)).encode():
        msg = f"{path}: its metadata differs from what was written; the file is corrupt"
        raise ArtefactError(msg)
    meta: dict[str, Any] = {}
    for key, value in raw.items():
        name = key.decode("utf-8", "replace")[len("ferlctl.") :]
        meta[name] = decode_json(value, str(path), kind, at=(name,))
    if not isinstance(schema, str):
        found = next((schema[key] for key in schema if key in meta), None)
        if found is None:
            msg = f"{path}: not a ferlctl {kind} (metadata lacks {' or '.join(schema)})"
            raise ArtefactError(msg)
        schema = found
    document = _schema_document(schema)
    other = next((key for key in document.get("x-other-kinds", []) if key in meta), None)
    if other is not None:  # a later stage's artefact that carries this kind's metadata too: say which it is
        msg = f"{path}: a {other} artefact, not {kind}"
        raise ArtefactError(msg)
    own = next(key for key in document["required"] if key != "columns")  # a schema names its kind's key first
    if own not in meta:  # another kind of artefact altogether: say so before any of its columns is judged
        msg = f"{path}: not {kind} (no ferlctl.{own} metadata; it holds {', '.join(sorted(meta)) or 'none'})"
        raise ArtefactError(msg)
    validate({"columns": {f.name: str(f.type) for f in table.schema}, **meta}, schema, str(path))
    for rule in document.get("x-columns", []):  # columns the metadata names: joints, cost terms
        key, field_name = rule["names"].split("/")
        require_columns(table, [rule["as"].format(name) for name in meta[key][field_name]], path, kind)
    nullable = document.get("x-nullable", [])
    for field in table.schema:
        column = table.column(field.name)
        if column.null_count and field.name not in nullable:
            msg = f"{path}: column {field.name} has missing values"
            raise ArtefactError(msg)
        if pa.types.is_floating(field.type):
            values = column_array(table, field.name, path)
            if not np.isfinite(values).all():
                row = int(np.argmax(~np.isfinite(values)))
                msg = f"{path}: column {field.name}: expected finite numbers, got {values[row]} in row {row}"
                raise ArtefactError(msg)
    return table, meta


def column_array(table: pa.Table, column: str, path: Path | str) -> np.ndarray:
    """A numeric column as a numpy array, from its Arrow buffer: ``to_numpy`` imports pandas if installed (0.4 s)."""
    array = table.column(column).combine_chunks()
    if not (pa.types.is_floating(array.type) or pa.types.is_integer(array.type)):
        msg = f"{path}: column {column} holds {array.type}, not numbers"
        raise ArtefactError(msg)
    if array.null_count:
        msg = f"{path}: column {column} has missing values"
        raise ArtefactError(msg)
    dtype = np.dtype(array.type.to_pandas_dtype())
    return np.frombuffer(array.buffers()[1], dtype, len(array), array.offset * dtype.itemsize).copy()


def require_columns(table: pa.Table, names: list[str], path: Path | str, kind: str) -> None:
    """The columns an artefact's metadata promises (joints, layout columns) must all be there."""
    missing = [c for c in names if c not in table.column_names]
    if missing:
        msg = f"{path}: {kind} without column(s) {', '.join(missing[:5])}"
        raise ArtefactError(msg)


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
