"""A small arm with visuals for the teaching page's tests: a ROS-style description package whose URDF names an
STL and an OBJ mesh (by a relative path and by package://) and has a cylinder and a box."""

from __future__ import annotations

from pathlib import Path

import numpy as np

# a tetrahedron, written as ASCII STL (facet normals are recomputed by readers)
TETRA = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]])
FACES = ((0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3))
ARM = """<robot name="arm">
  <material name="blue"><color rgba="0.1 0.2 0.9 1"/></material>
  <link name="base"><visual><geometry><cylinder radius="0.05" length="0.1"/></geometry></visual></link>
  <link name="upper"><visual>
    <origin xyz="0 0 0.15" rpy="0 0 1.5707963267948966"/>
    <geometry><mesh filename="../meshes/upper.stl" scale="2 2 2"/></geometry><material name="blue"/>
  </visual></link>
  <link name="lower"><visual><geometry><mesh filename="package://arm_description/meshes/lower.obj"/></geometry>
    </visual></link>
  <link name="hand"><visual><geometry><box size="0.05 0.05 0.02"/></geometry></visual></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="elbow" type="continuous"><parent link="upper"/><child link="lower"/>
    <origin xyz="0 0 0.3"/><axis xyz="1 0 0"/></joint>
  <joint name="wrist" type="fixed"><parent link="lower"/><child link="hand"/><origin xyz="0 0 0.3"/></joint>
</robot>
"""


def _stl() -> str:
    facets = "".join(
        "facet normal 0 0 0\n outer loop\n"
        + "".join(f"  vertex {' '.join(map(str, TETRA[i]))}\n" for i in face)
        + " endloop\nendfacet\n"
        for face in FACES
    )
    return f"solid upper\n{facets}endsolid upper\n"


def arm_package(tmp_path: Path, urdf: str = ARM) -> Path:
    """A ROS-style description package: urdf/arm.urdf, meshes/upper.stl and meshes/lower.obj."""
    package = tmp_path / "arm_description"
    (package / "urdf").mkdir(parents=True)
    (package / "meshes").mkdir()
    (package / "meshes" / "upper.stl").write_text(_stl())
    obj = "".join(f"v {' '.join(map(str, v))}\n" for v in TETRA) + "".join(
        f"f {' '.join(str(i + 1) for i in face)}\n" for face in FACES
    )
    (package / "meshes" / "lower.obj").write_text(obj)
    path = package / "urdf" / "arm.urdf"
    path.write_text(urdf)
    return path
