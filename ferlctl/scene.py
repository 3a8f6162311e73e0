"""Scene files: named objects with xyz positions in the robot's base frame (metres)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ferlctl.errors import UsageError

Objects = dict[str, tuple[float, float, float]]


@dataclass(frozen=True)
class Scene:
    """The objects of a scene, in the order the file lists them (the raw state keeps that order)."""

    objects: Objects
    source: str | None = None


def parse_objects(raw: Any, where: str) -> Objects:
    """Validate ``{name: [x, y, z]}``; ``where`` names the file or record for the error."""
    if not isinstance(raw, dict):
        msg = f"{where}: objects must be a mapping of name to [x, y, z]"
        raise UsageError(msg)
    objects: Objects = {}
    for name, xyz in raw.items():
        if not (isinstance(xyz, list | tuple) and len(xyz) == 3):
            msg = f"{where}: object {name!r} needs [x, y, z], got {xyz!r}"
            raise UsageError(msg)
        try:
            values = tuple(float(v) for v in xyz)
        except (TypeError, ValueError):
            msg = f"{where}: object {name!r} has a non-numeric coordinate in {xyz!r}"
            raise UsageError(msg) from None
        if not all(math.isfinite(v) for v in values):
            msg = f"{where}: object {name!r} has a non-finite coordinate"
            raise UsageError(msg)
        objects[str(name)] = (values[0], values[1], values[2])
    return objects


def load_scene(path: Path) -> Scene:
    """Read a scene YAML file (see schemas/scene.md)."""
    import yaml

    try:
        raw = yaml.safe_load(Path(path).read_text())
    except FileNotFoundError:
        msg = f"{path}: no such scene file"
        raise UsageError(msg) from None
    except yaml.YAMLError as err:
        msg = f"{path}: not valid YAML ({str(err).splitlines()[0]})"
        raise UsageError(msg) from None
    if not isinstance(raw, dict) or "objects" not in raw:
        msg = f"{path}: a scene needs an 'objects' mapping"
        raise UsageError(msg)
    return Scene(parse_objects(raw["objects"], str(path)), str(path))
