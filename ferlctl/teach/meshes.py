"""The robot's own look: the URDF's visuals (mesh files, boxes, cylinders, spheres) as triangle meshes in
their links' frames, loaded once before the page starts, so a mesh that is missing or does not load is a
one-line error naming the URDF, the link and the file.

Mesh filenames are resolved as ROS tools resolve them without a ROS install: relative to the URDF's folder,
``file://`` as a path, and ``package://NAME/rest`` in a folder NAME beside the URDF or above it (or the
folder above that is NAME itself). Files are read by trimesh (STL, OBJ, PLY, glTF, ...).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ferlctl.errors import KinematicsError
from ferlctl.kinematics.model import rpy_matrix
from ferlctl.kinematics.urdf import parse_visuals

if TYPE_CHECKING:
    from ferlctl.kinematics import RobotModel
    from ferlctl.kinematics.urdf import UrdfVisual


@dataclass(frozen=True)
class LinkMesh:
    """One visual of a link: vertices (V, 3) in the link's frame, faces (F, 3), and its URDF colour (RGBA 0-1)."""

    link: str
    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple[float, float, float, float] | None


def resolve(filename: str, urdf: Path) -> list[Path]:
    """The places a URDF's mesh filename may mean, in the order they are tried."""
    if filename.startswith("file://"):
        return [Path(filename.removeprefix("file://"))]
    if filename.startswith("package://"):
        package, _, rest = filename.removeprefix("package://").partition("/")
        folders = [urdf.parent.resolve(), *urdf.parent.resolve().parents]
        return [f / package / rest for f in folders] + [f / rest for f in folders if f.name == package]
    return [urdf.parent / filename]


def _shape(visual: UrdfVisual, urdf: Path, source: str) -> tuple[np.ndarray, np.ndarray]:
    """The visual's triangles in its own frame (before its origin)."""
    import trimesh

    if visual.shape == "box":
        mesh = trimesh.creation.box(extents=visual.size)
    elif visual.shape == "cylinder":
        mesh = trimesh.creation.cylinder(radius=visual.size[0], height=visual.size[1])
    elif visual.shape == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=visual.size[0])
    else:
        name = str(visual.filename)
        where = f"{source}: link {visual.link!r} names mesh {name!r}"
        found = next((p for p in resolve(name, urdf) if p.is_file()), None)
        if found is None:
            msg = f"{where}, which is not there (looked beside and above {urdf.parent})"
            raise KinematicsError(msg)
        try:
            mesh = trimesh.load(found, force="mesh")
        except Exception as err:  # trimesh raises what its readers raise, of any type
            msg = f"{where}, which does not load ({type(err).__name__}: {err})".splitlines()[0]
            raise KinematicsError(msg) from None
        if not isinstance(mesh, trimesh.Trimesh) or not len(mesh.faces):
            msg = f"{where}, which holds no triangles"
            raise KinematicsError(msg)
        return np.asarray(mesh.vertices) * np.asarray(visual.scale), np.asarray(mesh.faces)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def load_meshes(model: RobotModel) -> list[LinkMesh]:
    """The visuals of the robot's chain links (none for a URDF without visuals, as the embedded JACO2)."""
    visuals = [v for v in parse_visuals(model.urdf_text, model.source) if v.link in model.links]
    urdf = Path(model.source)
    meshes = []
    for visual in visuals:
        vertices, faces = _shape(visual, urdf, model.source)
        placed = vertices @ rpy_matrix(visual.rpy).T + np.asarray(visual.xyz)
        meshes.append(LinkMesh(visual.link, placed.astype(np.float32), faces.astype(np.uint32), visual.rgba))
    return meshes
