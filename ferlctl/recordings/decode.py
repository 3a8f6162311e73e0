"""Bulk decoding of serialized ROS messages (CDR or ROS1) with numpy.

All messages of a topic usually share one byte layout (same joint names, same array lengths), so
we walk the layout of one *template* message with the type's field definitions, then decode every
message whose structural bytes (lengths, strings, padding) equal the template's as a strided view:
no Python object per message. Messages that differ get a template of their own.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from rosbags.interfaces import Nodetype

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rosbags.typesys.store import Typestore

_NUMERIC = {
    "bool": "u1",
    "byte": "u1",
    "char": "u1",
    "int8": "i1",
    "uint8": "u1",
    "int16": "i2",
    "uint16": "u2",
    "int32": "i4",
    "uint32": "u4",
    "int64": "i8",
    "uint64": "u8",
    "float32": "f4",
    "float64": "f8",
}


class LayoutError(ValueError):
    """A raw message does not fit its type's definition (truncated or a different type)."""


@dataclass(frozen=True)
class Leaf:
    """One numeric field (scalar or fixed/variable array) at a byte offset of the template."""

    path: str
    offset: int
    dtype: np.dtype[np.generic]
    count: int
    is_sequence: bool


@dataclass
class Layout:
    """Where every numeric value of one message lies, and its string values (structural)."""

    size: int
    leaves: dict[str, Leaf] = field(default_factory=dict)
    strings: dict[str, str] = field(default_factory=dict)
    sequence_lengths: dict[str, int] = field(default_factory=dict)


class _Walker:
    """Walks one serialized message along its field definitions, recording offsets."""

    def __init__(self, typestore: Typestore, raw: bytes, encoding: str) -> None:
        self.typestore = typestore
        self.raw = raw
        self.cdr = encoding == "cdr"
        if self.cdr:
            if len(raw) < 4:
                msg = "message shorter than its CDR header"
                raise LayoutError(msg)
            self.endian = "<" if raw[1] & 1 else ">"
            self.base = 4
        else:
            self.endian, self.base = "<", 0
        self.pos = self.base
        self.layout = Layout(size=len(raw))

    def _align(self, size: int) -> None:
        if self.cdr and size > 1:
            rel = self.pos - self.base
            self.pos += (-rel) % min(size, 8)

    def _take(self, size: int) -> int:
        start = self.pos
        self.pos += size
        if self.pos > len(self.raw):
            msg = f"message ends at byte {len(self.raw)} but its layout needs {self.pos}"
            raise LayoutError(msg)
        return start

    def _uint32(self) -> int:
        self._align(4)
        start = self._take(4)
        value: int = struct.unpack_from(self.endian + "I", self.raw, start)[0]
        return value

    def _string(self, path: str) -> None:
        length = self._uint32()
        start = self._take(length)
        text = self.raw[start : start + length]
        if self.cdr and text.endswith(b"\0"):
            text = text[:-1]
        self.layout.strings[path] = text.decode("utf-8", errors="replace")

    def _numeric(self, path: str, typename: str, count: int, *, is_sequence: bool) -> None:
        dtype = np.dtype(self.endian + _NUMERIC[typename])
        if count:  # CDR writers do not pad before an empty sequence
            self._align(dtype.itemsize)
        start = self._take(dtype.itemsize * count)
        self.layout.leaves[path] = Leaf(path, start, dtype, count, is_sequence)

    def _element(self, path: str, desc: tuple[Nodetype, object], count: int, *, seq: bool) -> None:
        nodetype, args = desc
        if nodetype == Nodetype.BASE:
            typename = args[0]  # type: ignore[index]
            if typename in _NUMERIC:
                self._numeric(path, typename, count, is_sequence=seq)
                return
            for i in range(count):
                self._string(f"{path}[{i}]")
            return
        for i in range(count):
            self.message(str(args), f"{path}[{i}].")

    def message(self, msgtype: str, prefix: str = "") -> None:
        """Walk every field of ``msgtype`` starting at the current position."""
        fields: list[tuple[str, tuple[Nodetype, Any]]] = self.typestore.fielddefs[msgtype][1]  # type: ignore[assignment]
        for name, (nodetype, args) in fields:
            path = prefix + name
            if nodetype == Nodetype.BASE:
                typename = args[0]
                if typename in _NUMERIC:
                    self._numeric(path, typename, 1, is_sequence=False)
                else:
                    self._string(path)
            elif nodetype == Nodetype.NAME:
                self.message(args, path + ".")
            elif nodetype == Nodetype.ARRAY:
                sub, length = args
                self._element(path, sub, length, seq=False)
            else:
                sub, _bound = args
                count = self._uint32()
                self.layout.sequence_lengths[path] = count
                self._element(path, sub, count, seq=True)


def message_layout(typestore: Typestore, msgtype: str, raw: bytes, encoding: str) -> Layout:
    """Layout of one serialized message; raises LayoutError when it does not fit the type."""
    walker = _Walker(typestore, raw, encoding)
    walker.message(msgtype)
    if walker.pos != len(raw) and not (walker.cdr and len(raw) - walker.pos < 8):
        msg = f"message has {len(raw) - walker.pos} bytes beyond its layout"
        raise LayoutError(msg)
    return walker.layout


@dataclass
class DecodedGroup:
    """Messages sharing one layout: their indices, constant strings, and numeric columns."""

    indices: np.ndarray
    layout: Layout
    rows: np.ndarray  # (k, size) uint8 view of the raw bytes

    def values(self, path: str) -> np.ndarray:
        """The numeric field ``path`` for every message of the group: (k,) or (k, count) float64."""
        leaf = self.layout.leaves[path]
        block = self.rows[:, leaf.offset : leaf.offset + leaf.dtype.itemsize * leaf.count]
        data = np.ascontiguousarray(block).view(leaf.dtype).astype(np.float64)
        return data if (leaf.count != 1 or leaf.is_sequence) else data[:, 0]

    def integers(self, path: str) -> np.ndarray:
        """An integer field (e.g. a stamp's seconds) for every message, exactly, as int64."""
        leaf = self.layout.leaves[path]
        block = self.rows[:, leaf.offset : leaf.offset + leaf.dtype.itemsize]
        return np.ascontiguousarray(block).view(leaf.dtype)[:, 0].astype(np.int64)


def _structural_runs(layout: Layout) -> list[tuple[int, int]]:
    """Byte ranges of a layout that are not numeric values: lengths, strings, padding."""
    values = sorted((leaf.offset, leaf.offset + leaf.dtype.itemsize * leaf.count) for leaf in layout.leaves.values())
    runs, cursor = [], 0
    for lo, hi in values:
        if lo > cursor:
            runs.append((cursor, lo))
        cursor = max(cursor, hi)
    if cursor < layout.size:
        runs.append((cursor, layout.size))
    return runs


def decode_bulk(
    typestore: Typestore, msgtype: str, raws: Sequence[bytes | memoryview], encoding: str
) -> list[DecodedGroup]:
    """Split messages into groups of identical layout and expose them as byte matrices.

    Raises LayoutError (with the message index) when a message does not fit its type.
    """
    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=len(raws))
    groups: list[DecodedGroup] = []
    for size in np.unique(lengths):
        indices = np.flatnonzero(lengths == size)
        joined = b"".join(raws[i] for i in indices.tolist())
        rows = np.frombuffer(joined, dtype=np.uint8).reshape(len(indices), int(size))
        pending = np.arange(len(indices))
        while pending.size:
            first = int(pending[0])
            try:
                layout = message_layout(typestore, msgtype, bytes(rows[first]), encoding)
            except LayoutError as err:
                msg = f"message {int(indices[first])}: {err}"
                raise LayoutError(msg) from None
            candidates = rows if pending.size == len(rows) else rows[pending]
            same = np.ones(len(candidates), dtype=bool)
            for lo, hi in _structural_runs(layout):
                same &= (candidates[:, lo:hi] == rows[first, lo:hi]).all(axis=1)
            members = pending[same]
            groups.append(DecodedGroup(indices[members], layout, candidates if same.all() else candidates[same]))
            pending = pending[~same]
    return groups
