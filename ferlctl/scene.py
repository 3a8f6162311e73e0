"""Scene files: named objects with xyz positions in the robot's base frame (metres).

An optional ``per_trace`` section moves objects between simulated traces (uniform ranges per axis,
or a list of positions taken in turn); only the simulated teacher reads it, every other stage uses
``objects``. See schemas/scene.md.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ferlctl.errors import UsageError
from ferlctl.inputs import load_yaml, read_user_text

Objects = dict[str, tuple[float, float, float]]
_AXES = ("x", "y", "z")
#: An object's name becomes column names (``laptop.x``): a word of letters, digits, ``_`` and ``-``.
OBJECT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]*")
#: More objects than any table top holds; each one adds three raw-state columns.
MAX_OBJECTS = 256
#: The longest ``per_trace`` list of positions (one per simulated trace, taken in turn).
MAX_POSITIONS = 10_000
#: A scene of MAX_OBJECTS objects with long position lists is well under this.
MAX_SCENE_BYTES = 1024 * 1024


@dataclass(frozen=True)
class Placement:
    """Where one object is in each trace: uniform in a range per axis (other axes stay put), or listed positions."""

    ranges: dict[int, tuple[float, float]] = field(default_factory=dict)  # axis index -> (low, high)
    positions: tuple[tuple[float, float, float], ...] = ()  # trace k takes entry k mod len


@dataclass(frozen=True)
class Scene:
    """The objects of a scene, in the order the file lists them (the raw state keeps that order)."""

    objects: Objects
    source: str | None = None
    per_trace: dict[str, Placement] = field(default_factory=dict)

    def trace_objects(self, count: int, seed: int) -> list[Objects]:
        """The objects of each of ``count`` traces: ``objects`` with the ``per_trace`` placements applied.

        Ranges are drawn uniformly from the seed's objects stream (object by object, axis by axis), so
        a scene without ``per_trace`` gives ``objects`` for every trace and draws nothing.
        """
        import numpy as np

        from ferlctl.seeding import Stream, rng

        draw = rng(seed, Stream.objects)
        names = list(self.objects)
        placed = np.tile(np.array([self.objects[n] for n in names], dtype=np.float64).reshape(-1, 3), (count, 1, 1))
        for name, placement in self.per_trace.items():
            i = names.index(name)
            for axis, (low, high) in placement.ranges.items():
                placed[:, i, axis] = draw.uniform(low, high, size=count)
            if placement.positions:
                placed[:, i] = np.array(placement.positions)[np.arange(count) % len(placement.positions)]
        return [
            {n: (float(x), float(y), float(z)) for n, (x, y, z) in zip(names, trace, strict=True)} for trace in placed
        ]


def parse_objects(raw: Any, where: str) -> Objects:
    """Validate ``{name: [x, y, z]}``; ``where`` names the file or record for the error."""
    if not isinstance(raw, dict):
        msg = f"{where}: objects must be a mapping of name to [x, y, z]"
        raise UsageError(msg)
    if len(raw) > MAX_OBJECTS:
        msg = f"{where}: {len(raw)} objects, more than the {MAX_OBJECTS} a scene may hold"
        raise UsageError(msg)
    objects: Objects = {}
    for name, xyz in raw.items():
        if not (isinstance(name, str) and OBJECT_NAME.fullmatch(name)):
            msg = f"{where}: object name {name!r} must be a word (a letter, then letters, digits, _ or -)"
            raise UsageError(msg)
        if not (isinstance(xyz, list | tuple) and len(xyz) == 3):
            msg = f"{where}: object {name!r} needs [x, y, z], got {xyz!r}"
            raise UsageError(msg)
        try:
            if any(isinstance(v, bool) for v in xyz):  # float(True) is 1.0: a flag is no coordinate
                raise TypeError
            values = tuple(float(v) for v in xyz)  # numbers, or numeric text (a segments CSV's cells)
        except (TypeError, ValueError):
            msg = f"{where}: object {name!r} has a non-numeric coordinate in {xyz!r}"
            raise UsageError(msg) from None
        if not all(math.isfinite(v) for v in values):
            msg = f"{where}: object {name!r} has a non-finite coordinate"
            raise UsageError(msg)
        objects[str(name)] = (values[0], values[1], values[2])
    return objects


def _positions(spec: list[Any], where: str) -> list[tuple[float, float, float]]:
    """A list of [x, y, z] positions, each checked as an object's position is."""
    if len(spec) > MAX_POSITIONS:
        msg = f"{where}: {len(spec)} positions, more than the {MAX_POSITIONS} a list may hold"
        raise UsageError(msg)
    return list(parse_objects({f"position{k}": p for k, p in enumerate(spec)}, where).values())


def _finite_pair(bounds: Any) -> tuple[float, float] | None:
    """``[low, high]`` as finite floats with low <= high, else None."""
    if not (isinstance(bounds, list) and len(bounds) == 2) or any(isinstance(b, bool) for b in bounds):
        return None
    try:
        low, high = float(bounds[0]), float(bounds[1])
    except (TypeError, ValueError):
        return None
    return (low, high) if math.isfinite(low) and math.isfinite(high) and low <= high else None


def parse_placements(raw: Any, objects: Objects, where: str) -> dict[str, Placement]:
    """Validate ``per_trace``: per object of the scene, ``{x: [low, high], ...}`` or a list of [x, y, z]."""
    if not isinstance(raw, dict):
        msg = f"{where}: per_trace must map object names to ranges or lists of positions"
        raise UsageError(msg)
    placements: dict[str, Placement] = {}
    for name, spec in raw.items():
        if name not in objects:
            msg = f"{where}: per_trace names {name!r}, which is not among the scene's objects"
            raise UsageError(msg)
        if isinstance(spec, list) and spec:
            listed = _positions(spec, f"{where} per_trace {name}")
            placements[str(name)] = Placement(positions=tuple(listed))
            continue
        if not (isinstance(spec, dict) and spec and set(spec) <= set(_AXES)):
            msg = f"{where}: per_trace {name!r} needs a list of [x, y, z] or ranges like x: [low, high]"
            raise UsageError(msg)
        ranges = {}
        for axis, bounds in spec.items():
            pair = _finite_pair(bounds)
            if pair is None:
                msg = f"{where}: per_trace {name}.{axis} needs [low, high] with low <= high, got {bounds!r}"
                raise UsageError(msg)
            ranges[_AXES.index(axis)] = pair
        placements[str(name)] = Placement(ranges=ranges)
    return placements


def load_scene(path: Path) -> Scene:
    """Read a scene YAML file (see schemas/scene.md)."""
    raw = load_yaml(read_user_text(Path(path), "scene file", limit=MAX_SCENE_BYTES), str(path))
    if not isinstance(raw, dict) or "objects" not in raw:
        msg = f"{path}: a scene needs an 'objects' mapping"
        raise UsageError(msg)
    objects = parse_objects(raw["objects"], str(path))
    unknown = sorted(set(raw) - {"objects", "per_trace"})
    if unknown:
        msg = f"{path}: unknown scene key(s) {', '.join(map(str, unknown))} (known: objects, per_trace)"
        raise UsageError(msg)
    per_trace = parse_placements(raw["per_trace"], objects, str(path)) if "per_trace" in raw else {}
    return Scene(objects, str(path), per_trace)
