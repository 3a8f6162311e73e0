"""The 3-D view: the robot, the table, the scene's objects, the saved traces and a learned feature's colour
over the workspace or on a slice, drawn with viser's scene primitives.

A robot whose URDF has visuals is drawn with them (meshes, boxes, ...; ``meshes``), each link's posed at its
frame by the model's own forward kinematics, so the drawing is the chain the IK moves. The embedded JACO2
has none: it is drawn as a cylinder per link between consecutive joint frames and a sphere at each joint.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:
    from collections.abc import Sequence

    import viser

    from ferlctl.kinematics import RobotModel
    from ferlctl.scene import Objects
    from ferlctl.teach.learning import FeatureView, SliceStates
    from ferlctl.teach.meshes import LinkMesh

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
    """The arm in the scene, re-posed for every configuration: the URDF's visuals at their links' frames when it
    has them, else link cylinders and joint spheres."""

    def __init__(
        self, scene: viser.SceneApi, model: RobotModel, q: np.ndarray, meshes: Sequence[LinkMesh] = ()
    ) -> None:
        self.model = model
        self.links = list(dict.fromkeys(m.link for m in meshes))
        self.frames = [scene.add_frame(f"/robot/{_node(link)}", show_axes=False) for link in self.links]
        for k, mesh in enumerate(meshes):
            rgba = mesh.rgba or (*(c / 255 for c in LINK_COLOUR), 1.0)
            scene.add_mesh_simple(
                f"/robot/{_node(mesh.link)}/visual{k}",
                mesh.vertices,
                mesh.faces,
                color=(round(255 * rgba[0]), round(255 * rgba[1]), round(255 * rgba[2])),
                opacity=rgba[3] if rgba[3] < 1.0 else None,
            )
        self.cylinders: list[viser.CylinderHandle] = []
        self.joints: list[viser.IcosphereHandle] = []
        if not meshes:
            lengths = np.linalg.norm(np.diff(_frames(model, q), axis=0), axis=1)
            self.cylinders = [
                scene.add_cylinder(f"/robot/link{i}", radius=LINK_RADIUS, height=max(float(n), 1e-4), color=LINK_COLOUR)
                for i, n in enumerate(lengths)
            ]
            self.joints = [
                scene.add_icosphere(f"/robot/joint{i}", radius=LINK_RADIUS * 1.25, color=JOINT_COLOUR)
                for i in range(len(lengths) + 1)
            ]
        self.pose(q)

    def pose(self, q: np.ndarray) -> None:
        """Move the drawing to configuration ``q``."""
        if self.links:
            from viser.transforms import SO3

            with torch.no_grad():
                rotations, positions = self.model.frames(
                    torch.as_tensor(q, dtype=torch.float64).reshape(1, -1), self.links
                )
            for frame, rotation, position in zip(self.frames, rotations[0].numpy(), positions[0].numpy(), strict=True):
                frame.wxyz = SO3.from_matrix(rotation).wxyz
                frame.position = position
            return
        origins = _frames(self.model, q)
        for link, start, end in zip(self.cylinders, origins[:-1], origins[1:], strict=True):
            span = end - start
            length = float(np.linalg.norm(span))
            link.position = (start + end) / 2
            link.wxyz = _z_to(span / length) if length > 1e-9 else np.array([1.0, 0.0, 0.0, 0.0])
        for joint, origin in zip(self.joints, origins, strict=True):
            joint.position = origin


def _node(link: str) -> str:
    """A link's name as one level of viser's scene tree."""
    return link.replace("/", "_")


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


#: A slice's image: RGBA, each grid cell PIXELS x PIXELS so cells stay sharp; its local x and y axes run along
#: the plane's two axes (xyz order), its normal along the slice's axis.
PIXELS = 4
SLICE_OPACITY = 220  # of 255: the objects under a slice show through
PLANES = {
    "x": np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "z": np.eye(3),
}


def slice_image(values: np.ndarray, cut: SliceStates) -> np.ndarray:
    """The slice as an RGBA image: each reached cell coloured by its value, the cells the arm cannot reach clear.
    Row 0 is the plane's far edge along its second axis, as an image's top row is drawn."""
    across_u, across_v = cut.shape
    image = np.zeros((across_v, across_u, 4), dtype=np.uint8)
    image[across_v - 1 - cut.cells[:, 1], cut.cells[:, 0], :3] = viridis(values)
    image[across_v - 1 - cut.cells[:, 1], cut.cells[:, 0], 3] = SLICE_OPACITY
    sharp: np.ndarray = np.repeat(np.repeat(image, PIXELS, axis=0), PIXELS, axis=1)
    return sharp


def draw_slice(scene: viser.SceneApi, shown: FeatureView, cut: SliceStates) -> None:
    """The learned feature on the slice as an image in its plane, with the plane's outline, and the true feature
    on the same slice beside it when known (replacing the slice drawn before)."""
    from viser.transforms import SO3

    scene.remove_by_name("/feature/slice")
    rotation = PLANES[cut.axis]
    size = np.array(cut.shape) * cut.cell
    centre = rotation @ np.array([*(cut.low + size / 2), cut.offset])
    corners = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]) * [*size / 2, 0.0]
    outline = np.stack([corners, np.roll(corners, -1, axis=0)], axis=1)
    wxyz = SO3.from_matrix(rotation).wxyz
    for name, values, beside in (("learned", shown.learned, np.zeros(3)), ("true", shown.truth, BESIDE)):
        if values is not None:
            node = f"/feature/slice/{name}"
            image = slice_image(values, cut)
            width, height = float(size[0]), float(size[1])
            where = centre + beside
            scene.add_image(
                node, image, width, height, cast_shadow=False, receive_shadow=False, wxyz=wxyz, position=where
            )
            scene.add_line_segments(f"{node}/outline", outline, (60, 60, 60), thickness=0.004)
