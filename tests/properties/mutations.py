"""Hypothesis strategies that damage a copy of a valid artefact: Parquet metadata and columns, JSON, safetensors.

Every mutation says what a reader must make of it (``expect``): ``refuse`` (the artefact now breaks its
contract: a wrong type, a missing key or column, a non-finite value, deep nesting, an unknown
schema_version), ``accept`` (the same artefact re-encoded: keys reordered, whitespace) or ``either`` (a
change the contract may allow: an extra key, an empty table, a huge file). A Parquet mutation of the
``ferlctl.*`` metadata recomputes (or drops) ``ferlctl.digest`` so the footer check does not hide it; a
safetensors mutation records the new file's SHA-256 in ``feature.json`` for the same reason.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from hypothesis import strategies as st
from safetensors.numpy import load_file, save_file

from ferlctl.artefacts import _DIGEST_KEY, _footer_digest

REFUSE, ACCEPT, EITHER = "refuse", "accept", "either"
#: Deep enough for Python's JSON decoder to hit its recursion limit.
DEPTH = 100_000
#: Bigger than any JSON or metadata a reader should take whole (inputs.MAX_TEXT_BYTES is 16 MiB).
HUGE = 17 * 1024 * 1024


@dataclass(frozen=True)
class Mutation:
    """One change to one file of an artefact, what a reader must make of it, and how to make it."""

    what: str
    expect: str
    apply: Callable[[Path], None] = field(repr=False, compare=False)

    def __repr__(self) -> str:
        return f"<{self.what} ({self.expect})>"


# --- values -------------------------------------------------------------------------------------------------


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float" if value.is_integer() else "fraction"
    return type(value).__name__


#: A value of each JSON kind, to retype a field with.
SAMPLES: dict[str, Any] = {
    "null": None,
    "bool": True,
    "int": 3,
    "fraction": 2.7,
    "str": "text",
    "list": [1, "a"],
    "dict": {"unexpected": 1},
}


def _compatible(original: str, replacement: str) -> bool:
    """Whether a reader may take ``replacement`` where ``original`` was written (an int where a float was)."""
    numbers = {"int", "float", "fraction"}
    if original in numbers and replacement in numbers:
        return original != "int" or replacement == "int"  # a whole float stays a number; 2.7 is no count
    return original == replacement


def _paths(value: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path to a value inside a JSON document (the document itself excluded), depth first."""
    found: list[tuple[Any, ...]] = []
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else []
    for key, child in list(items)[:40]:  # long lists (loss curves, trace tables): their first entries stand for all
        found.append((*prefix, key))
        found.extend(_paths(child, (*prefix, key)))
    return found


def _get(doc: Any, path: tuple[Any, ...]) -> Any:
    for key in path:
        doc = doc[key]
    return doc


def _set(doc: Any, path: tuple[Any, ...], value: Any) -> Any:
    """A copy of ``doc`` with ``path`` set to ``value`` (or removed, for ``_REMOVE``)."""
    if not path:
        return value
    copy = json.loads(json.dumps(doc))
    parent = _get(copy, path[:-1])
    if value is _REMOVE:
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return copy


_REMOVE = object()


def _where(path: tuple[Any, ...]) -> str:
    return ".".join(map(str, path)) or "(document)"


def _free_form(path: tuple[Any, ...]) -> bool:
    """Provenance records what a run was given; readers need not check its insides."""
    return bool(path) and path[0] == "provenance"


@st.composite
def document_edits(draw: st.DrawFn, doc: Any) -> tuple[str, str, Any | str]:
    """A change inside a decoded JSON document: (what, expect, the new document, or raw text for one no
    decoder reads back the same)."""
    paths = _paths(doc)
    versions = [p for p in paths if p[-1] == "schema_version"]
    choices = ["retype", "remove", "nonfinite", "nest", "reorder", "extra"] + (["version"] * 2 if versions else [])
    choice = draw(st.sampled_from(choices if paths else ["reorder"]))
    if choice == "reorder":
        return "keys reordered, reindented", ACCEPT, json.dumps(_reversed(doc), indent=3)
    if choice == "extra" and isinstance(doc, dict):
        return "an extra key", EITHER, {**doc, "zz_unknown": {"x": 1}}
    if choice == "version":
        path = draw(st.sampled_from(versions))
        value = draw(st.sampled_from([999, 0, -1, "1", None, 1.5]))
        return f"{_where(path)} = {value!r}", REFUSE, _set(doc, path, value)
    path = draw(st.sampled_from(paths))
    original = _get(doc, path)
    loose = _free_form(path) or original is None
    if choice == "remove" and isinstance(_get(doc, path[:-1]), dict):
        return f"{_where(path)} removed", EITHER if _free_form(path) else REFUSE, _set(doc, path, _REMOVE)
    if choice == "nonfinite" and _kind(original) in {"int", "float", "fraction"}:
        token = draw(st.sampled_from(["NaN", "Infinity", "-Infinity"]))
        marker = "__ferlctl_nonfinite__"
        text = json.dumps(_set(doc, path, marker)).replace(f'"{marker}"', token)
        return f"{_where(path)} = {token}", EITHER if loose else REFUSE, text
    if choice == "nest":
        text = json.dumps(_set(doc, path, "__nest__")).replace('"__nest__"', "[" * DEPTH + "]" * DEPTH)
        return f"{_where(path)} nested {DEPTH} deep", REFUSE, text
    kind = draw(st.sampled_from([k for k in SAMPLES if not _compatible(_kind(original), k)]))
    expect = EITHER if loose else REFUSE
    return f"{_where(path)} retyped {_kind(original)} -> {kind}", expect, _set(doc, path, SAMPLES[kind])


def _reversed(doc: Any) -> Any:
    if isinstance(doc, dict):
        return {k: _reversed(doc[k]) for k in reversed(list(doc))}
    if isinstance(doc, list):
        return [_reversed(v) for v in doc]
    return doc


def _encode(new: Any) -> bytes:
    return (new if isinstance(new, str) else json.dumps(new, allow_nan=True)).encode()


#: Whole values no reader can take where a JSON object or list was written.
BAD_VALUES: dict[str, bytes] = {
    "not JSON": b"{not json",
    "empty": b"",
    "null": b"null",
    "a list": b"[1, 2]",
    "a number": b"3",
    "a string": b'"text"',
    "true": b"true",
    "NaN": b"NaN",
    "Infinity": b"Infinity",
    "binary": b"\xff\xfe\x00\x81garbage\xc3",
    "nested": b"[" * DEPTH + b"]" * DEPTH,
    "nested objects": b'{"a":' * 20_000 + b"1" + b"}" * 20_000,
}


# --- Parquet ------------------------------------------------------------------------------------------------


def _write_parquet(path: Path, table: pa.Table, entries: dict[bytes, bytes], digest: str) -> None:
    """Write ``table`` with ``entries`` as its ferlctl.* metadata; ``digest``: recompute, drop or keep (stale)."""
    other = {k: v for k, v in (table.schema.metadata or {}).items() if not k.startswith(b"ferlctl.")}
    old = table.schema.metadata or {}
    meta = {k: v for k, v in entries.items() if k != _DIGEST_KEY}
    if digest == "recompute":
        meta[_DIGEST_KEY] = json.dumps(_footer_digest(meta)).encode()
    elif digest == "keep" and _DIGEST_KEY in old:
        meta[_DIGEST_KEY] = old[_DIGEST_KEY]
    pq.write_table(table.replace_schema_metadata({**other, **meta}), path, write_page_checksum=True)


def _read_parquet(path: Path) -> tuple[pa.Table, dict[bytes, bytes]]:
    table = pq.read_table(path)
    return table, {k: v for k, v in (table.schema.metadata or {}).items() if k.startswith(b"ferlctl.")}


def _parquet_edit(
    change: Callable[[pa.Table, dict[bytes, bytes]], tuple[pa.Table, dict[bytes, bytes]]], digest: str
) -> Callable[[Path], None]:
    def apply(path: Path) -> None:
        table, entries = _read_parquet(path)
        table, entries = change(table, entries)
        _write_parquet(path, table, entries, digest)

    return apply


@st.composite
def metadata_mutations(draw: st.DrawFn, path: Path) -> Mutation:
    """A change to one ``ferlctl.*`` metadata entry of a Parquet artefact (the digest recomputed or dropped)."""
    _, entries = _read_parquet(path)
    keys = sorted(k.decode() for k in entries if k != _DIGEST_KEY)
    key = draw(st.sampled_from(keys))
    raw = key.encode()
    digest = draw(st.sampled_from(["recompute", "recompute", "recompute", "drop"]))
    choice = draw(
        st.sampled_from(
            ["value", "value", "inside", "inside", "inside", "remove", "rename", "stale", "extra", "huge", "order"]
        )
    )
    tag = f"metadata {key}"
    if choice == "value":
        name = draw(st.sampled_from(sorted(BAD_VALUES)))
        mutation = Mutation(
            f"{tag}: {name}", REFUSE, _parquet_edit(lambda t, e: (t, {**e, raw: BAD_VALUES[name]}), digest)
        )
    elif choice == "inside":
        what, expect, new = draw(document_edits(json.loads(entries[raw])))
        mutation = Mutation(f"{tag}: {what}", expect, _parquet_edit(lambda t, e: (t, {**e, raw: _encode(new)}), digest))
    elif choice == "remove":
        mutation = Mutation(
            f"{tag} removed", REFUSE, _parquet_edit(lambda t, e: (t, {k: v for k, v in e.items() if k != raw}), digest)
        )
    elif choice == "rename":
        new_key = draw(st.sampled_from([f"{key}_old", key.upper(), key.replace("ferlctl.", "ferl.")])).encode()
        mutation = Mutation(
            f"{tag} renamed {new_key.decode()}",
            REFUSE,
            _parquet_edit(lambda t, e: (t, {(new_key if k == raw else k): v for k, v in e.items()}), digest),
        )
    elif choice == "stale":  # a change the recorded digest no longer covers
        return Mutation(
            f"{tag}: changed, digest stale",
            REFUSE,
            _parquet_edit(lambda t, e: (t, {**e, raw: json.dumps({"stale": True}).encode()}), "keep"),
        )
    elif choice == "extra":
        mutation = Mutation(
            "metadata ferlctl.zz_unknown added",
            EITHER,
            _parquet_edit(lambda t, e: (t, {**e, b"ferlctl.zz_unknown": b'{"x": 1}'}), digest),
        )
    elif choice == "huge":
        pad = json.dumps({"pad": "x" * HUGE}).encode()
        mutation = Mutation(
            f"{tag}: {HUGE >> 20} MiB", REFUSE, _parquet_edit(lambda t, e: (t, {**e, raw: pad}), digest)
        )
    else:
        mutation = Mutation(
            "metadata entries reordered",
            ACCEPT,
            _parquet_edit(lambda t, e: (t, dict(reversed(list(e.items())))), digest),
        )
    if digest == "drop":
        return Mutation(f"{mutation.what}, digest dropped", mutation.expect, mutation.apply)
    return mutation


def _retype(column: pa.ChunkedArray, to: str) -> pa.Array:
    values = column.to_pylist()
    if to == "list":
        return pa.array([[v, v] for v in values])
    if to == "string":
        return pa.array([str(v) for v in values])
    if to == "bool":
        return pa.array([bool(v) for v in values])
    return pa.array(values, type=pa.float32() if to == "float32" else pa.int64())


def _replace(table: pa.Table, name: str, array: pa.Array | pa.ChunkedArray) -> pa.Table:
    index = table.column_names.index(name)
    return table.set_column(index, pa.field(name, array.type), array)


def _with_values(table: pa.Table, name: str, rows: list[int], value: float | None) -> pa.Table:
    values = table.column(name).to_pylist()
    for row in rows:
        values[row] = value
    return _replace(table, name, pa.array(values, type=table.schema.field(name).type))


@st.composite
def column_mutations(draw: st.DrawFn, path: Path) -> Mutation:
    """A change to the columns or values of a Parquet artefact (its metadata kept, the digest valid)."""
    table, _ = _read_parquet(path)
    names = table.column_names
    floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    name = draw(st.sampled_from(names))
    numeric = pa.types.is_floating(table.schema.field(name).type)
    choice = draw(
        st.sampled_from(
            ["drop", "rename", "retype", "retype", "values", "values", "values", "empty", "shuffle", "extra", "float32"]
        )
    )

    def edit(change: Callable[[pa.Table], pa.Table]) -> Callable[[Path], None]:
        return _parquet_edit(lambda t, e: (change(t), e), "recompute")

    if choice == "drop":
        return Mutation(f"column {name} dropped", REFUSE, edit(lambda t: t.drop_columns([name])))
    if choice == "rename":
        new = draw(st.sampled_from([f"{name}_renamed", name.upper(), f" {name}"]))
        return Mutation(
            f"column {name} renamed {new!r}",
            REFUSE,
            edit(lambda t: t.rename_columns([new if n == name else n for n in t.column_names])),
        )
    if choice == "retype":
        to = draw(st.sampled_from(["list", "string", "bool"]))
        return Mutation(
            f"column {name} retyped {to}", REFUSE, edit(lambda t: _replace(t, name, _retype(t.column(name), to)))
        )
    if choice == "values" and table.num_rows:
        name = draw(st.sampled_from(floats)) if floats else name
        value = draw(st.sampled_from([math.nan, math.inf, -math.inf, None])) if floats else None
        rows = draw(st.lists(st.integers(0, table.num_rows - 1), min_size=1, max_size=3, unique=True))
        return Mutation(
            f"column {name} rows {rows} = {value}", REFUSE, edit(lambda t: _with_values(t, name, rows, value))
        )
    if choice == "empty":
        return Mutation("no rows", EITHER, edit(lambda t: t.slice(0, 0)))
    if choice == "shuffle":
        order = draw(st.permutations(range(table.num_rows)))
        return Mutation("rows shuffled", EITHER, edit(lambda t: t.take(pa.array(order, type=pa.int64()))))
    if choice == "float32" and numeric:
        return Mutation(
            f"column {name} as float32",
            EITHER,
            edit(lambda t: _replace(t, name, pc.cast(t.column(name), pa.float32()))),
        )
    return Mutation(
        "an extra column", EITHER, edit(lambda t: t.append_column("zz_unknown", pa.array([1.0] * t.num_rows)))
    )


# --- JSON files ---------------------------------------------------------------------------------------------


def _write_bytes(data: bytes) -> Callable[[Path], None]:
    return lambda path: path.write_bytes(data)


def _folder(path: Path) -> None:
    path.unlink()
    path.mkdir()
    (path / "x.json").write_text("{}")


@st.composite
def json_mutations(draw: st.DrawFn, path: Path) -> Mutation:
    """A change to a JSON artefact file (feature.json, REWARD.json, SUBSPACE.json, irl.json, report.json)."""
    doc = json.loads(path.read_text())
    choice = draw(st.sampled_from(["inside"] * 6 + ["whole", "whole", "folder", "huge"]))
    if choice == "whole":
        name = draw(st.sampled_from(sorted(BAD_VALUES)))
        return Mutation(f"{path.name}: {name}", REFUSE, _write_bytes(BAD_VALUES[name]))
    if choice == "folder":
        return Mutation(f"{path.name} is a folder", REFUSE, _folder)
    if choice == "huge":
        padded = json.dumps(doc, indent=2).replace("\n", "\n" + " " * 64) + " " * HUGE
        return Mutation(f"{path.name}: {HUGE >> 20} MiB", EITHER, _write_bytes(padded.encode()))
    what, expect, new = draw(document_edits(doc))
    return Mutation(f"{path.name}: {what}", expect, _write_bytes(_encode(new)))


# --- safetensors --------------------------------------------------------------------------------------------


def _weights_edit(change: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]) -> Callable[[Path], None]:
    def apply(path: Path) -> None:
        save_file(change(load_file(str(path))), str(path))
        _record_sha(path)

    return apply


def _record_sha(weights: Path) -> None:
    """Record the new weights' SHA-256 wherever the folder's JSON holds the old one, so the hash check passes."""
    digest = hashlib.sha256(weights.read_bytes()).hexdigest()
    for document in weights.parent.glob("*.json"):
        doc = json.loads(document.read_text())
        for key in [k for k in doc if k.endswith("sha256") and "weights" in k]:
            doc[key] = digest
        document.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")


def _one(
    tensors: dict[str, np.ndarray], name: str, change: Callable[[np.ndarray], np.ndarray]
) -> dict[str, np.ndarray]:
    return {k: (np.ascontiguousarray(change(v)) if k == name else v) for k, v in tensors.items()}


def _poison(value: float) -> Callable[[np.ndarray], np.ndarray]:
    def change(array: np.ndarray) -> np.ndarray:
        array = array.copy()
        array.reshape(-1)[0] = value
        return array

    return change


@st.composite
def weight_mutations(draw: st.DrawFn, path: Path) -> Mutation:
    """A change to a weights.safetensors file, rewritten with safetensors and its SHA-256 recorded anew."""
    tensors = load_file(str(path))
    name = draw(st.sampled_from(sorted(tensors)))
    choice = draw(
        st.sampled_from(
            [
                "dtype",
                "dtype",
                "shape",
                "shape",
                "nonfinite",
                "nonfinite",
                "remove",
                "rename",
                "extra",
                "garbage",
                "float64",
            ]
        )
    )
    tag = f"{path.name} {name}"
    if choice == "dtype":
        dtype = draw(st.sampled_from([np.int8, np.bool_, np.int64, np.uint8]))
        return Mutation(
            f"{tag} as {np.dtype(dtype).name}",
            REFUSE,
            _weights_edit(lambda t: _one(t, name, lambda a: a.astype(dtype))),
        )
    if choice == "shape":
        shapes: dict[str, Callable[[np.ndarray], np.ndarray]] = {
            "transposed": lambda a: a.T if a.ndim == 2 and a.shape[0] != a.shape[1] else a[None],
            "one row fewer": lambda a: a[:-1] if a.shape and a.shape[0] > 1 else a[None],
            "an extra axis": lambda a: a[None],
            "flattened to 1": lambda a: a.reshape(-1)[:1],
            "a scalar": lambda a: np.asarray(a.reshape(-1)[0]),
        }
        how = draw(st.sampled_from(sorted(shapes)))
        return Mutation(f"{tag} {how}", REFUSE, _weights_edit(lambda t: _one(t, name, shapes[how])))
    if choice == "nonfinite":
        value = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        return Mutation(f"{tag}[0] = {value}", REFUSE, _weights_edit(lambda t: _one(t, name, _poison(value))))
    if choice == "remove":
        return Mutation(f"{tag} removed", REFUSE, _weights_edit(lambda t: {k: v for k, v in t.items() if k != name}))
    if choice == "rename":
        return Mutation(
            f"{tag} renamed", REFUSE, _weights_edit(lambda t: {(f"{k}_x" if k == name else k): v for k, v in t.items()})
        )
    if choice == "garbage":
        data = draw(st.sampled_from([b"", b"\x00" * 8, b"\xff" * 64, b'{"a": 1}']))

        def garbage(target: Path) -> None:
            target.write_bytes(data)
            _record_sha(target)

        return Mutation(f"{path.name}: {data[:8]!r}", REFUSE, garbage)
    if choice == "float64":
        return Mutation(
            f"{tag} as float64", EITHER, _weights_edit(lambda t: _one(t, name, lambda a: a.astype(np.float64)))
        )
    return Mutation(
        f"{path.name}: an extra tensor",
        EITHER,
        _weights_edit(lambda t: {**t, "zz_unknown": np.zeros(2, dtype=np.float32)}),
    )


def copy_artefact(source: Path, target: Path) -> None:
    """A copy of a file or folder artefact."""
    if source.is_dir():
        shutil.copytree(source, target)
    else:
        shutil.copy2(source, target)
