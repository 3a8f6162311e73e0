"""The 3-D view: the robot as simple shapes on its own chain, the table, the scene's objects, the saved
traces and a learned feature's colour over the workspace, drawn with viser's scene primitives.

The embedded URDFs carry no meshes, so every robot is drawn the same way: a cylinder per link between
consecutive joint frames and a sphere at each joint, posed by the model's forward kinematics.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:
    import viser

    from ferlctl.kinematics import RobotModel
    from ferlctl.scene import Objects
    from ferlctl.teach.learning import FeatureView

LINK_RADIUS = 0.035
LINK_COLOUR = (70, 74, 86)
JOINT_COLOUR = (170, 174, 186)
TRACE_COLOURS = ((230, 97, 1), (94, 60, 153), (27, 158, 119), (217, 95, 2), (231, 41, 138), (102, 166, 30))
OBJECT_COLOURS = ((230, 171, 2), (31, 120, 180), (227, 26, 28), (51, 160, 44))
BESIDE = np.array([0.0, 2.6, 0.0])  # the true feature is drawn this far along +y from the learned one


def _frames(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Origins (F + 1, 3) of the base and of every raw-state frame, in chain order."""
    with torch.no_grad():
        _, positions = model.frames(torch.as_tensor(q, dtype=torch.float64).reshape(1, -1))
    origins: np.ndarray = np.concatenate([np.zeros((1, 3)), positions[0].numpy()])
    return origins


def _z_to(direction: np.ndarray) -> np.ndarray:
    """The quaternion (w, x, y, z) turning +z onto unit ``direction``."""
    cross = np.cross((0.0, 0.0, 1.0), direction)
    w = 1.0 + float(direction[2])
    if w < 1e-9:
        return np.array([0.0, 1.0, 0.0, 0.0])
    quaternion = np.array([w, *cross])
    result: np.ndarray = quaternion / np.linalg.norm(quaternion)
    return result


def viridis(values: np.ndarray) -> np.ndarray:
    """RGB (N, 3) uint8 colours of values in [0, 1] on matplotlib's viridis map."""
    from matplotlib import colormaps

    colours: np.ndarray = (colormaps["viridis"](np.clip(values, 0.0, 1.0))[:, :3] * 255).astype(np.uint8)
    return colours


class RobotDrawing:
    """The arm in the scene: link cylinders and joint spheres, re-posed for every configuration."""

    def __init__(self, scene: viser.SceneApi, model: RobotModel, q: np.ndarray) -> None:
        self.model = model
        origins = _frames(model, q)
        lengths = np.linalg.norm(np.diff(origins, axis=0), axis=1)
        self.links = [
            scene.add_cylinder(f"/robot/link{i}", radius=LINK_RADIUS, height=max(float(n), 1e-4), color=LINK_COLOUR)
            for i, n in enumerate(lengths)
        ]
        self.joints = [
            scene.add_icosphere(f"/robot/joint{i}", radius=LINK_RADIUS * 1.25, color=JOINT_COLOUR)
            for i in range(len(origins))
        ]
        self.pose(q)

    def pose(self, q: np.ndarray) -> np.ndarray:
        """Move the drawing to configuration ``q``; returns the frame origins."""
        origins = _frames(self.model, q)
        for link, start, end in zip(self.links, origins[:-1], origins[1:], strict=True):
            span = end - start
            length = float(np.linalg.norm(span))
            link.position = (start + end) / 2
            link.wxyz = _z_to(span / length) if length > 1e-9 else np.array([1.0, 0.0, 0.0, 0.0])
        for joint, origin in zip(self.joints, origins, strict=True):
            joint.position = origin
        return origins


def draw_scene(scene: viser.SceneApi, objects: Objects) -> None:
    """The table (the plane z = 0) and every object as a labelled sphere."""
    scene.set_up_direction("+z")
    scene.add_box("/table", color=(222, 205, 178), dimensions=(2.4, 2.4, 0.02), position=(0.0, 0.0, -0.011))
    scene.add_grid("/table/grid", width=2.4, height=2.4, cell_size=0.1, section_size=0.5, position=(0.0, 0.0, 0.011))
    for k, (name, where) in enumerate(objects.items()):
        colour = OBJECT_COLOURS[k % len(OBJECT_COLOURS)]
        scene.add_icosphere(f"/objects/{name}", radius=0.06, color=colour, position=where)
        scene.add_label(f"/objects/{name}/label", name, position=(0.0, 0.0, 0.1))


def draw_traces(scene: viser.SceneApi, paths: list[np.ndarray], name: str = "/traces") -> None:
    """End-effector paths as polylines, one colour per trace (replacing those drawn before)."""
    scene.remove_by_name(name)
    for k, path in enumerate(paths):
        segments = np.stack([path[:-1], path[1:]], axis=1)
        colour = TRACE_COLOURS[k % len(TRACE_COLOURS)]
        scene.add_line_segments(f"{name}/{k}", segments, colour, thickness=0.012)
        scene.add_icosphere(f"{name}/{k}/start", radius=0.02, color=colour, position=path[0])


def draw_feature(scene: viser.SceneApi, shown: FeatureView) -> None:
    """The learned feature's colour over the workspace and, when known, the true feature beside it."""
    scene.add_point_cloud(
        "/feature/learned", shown.points, viridis(shown.learned), point_size=0.014, point_shape="circle"
    )
    if shown.truth is not None:
        scene.add_label("/feature/learned/label", "learned", position=(0.0, 0.0, 1.1))
        scene.add_point_cloud(
            "/feature/true", shown.points, viridis(shown.truth), point_size=0.014, point_shape="circle", position=BESIDE
        )
        scene.add_label("/feature/true/label", "true", position=(0.0, 0.0, 1.1))
