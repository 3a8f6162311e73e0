"""The teaching page's 3-D view on the server side (viser's scene state): the robot drawn with its URDF's meshes,
the learned feature on a slice the person moves, and a saved trace discarded from the recording."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import viser
from viser.transforms import SO3

from ferlctl.errors import KinematicsError
from ferlctl.kinematics import RobotModel
from ferlctl.recordings import IngestOptions, ingest
from ferlctl.scene import load_scene
from ferlctl.simulate import TeacherStyle, simulate_traces
from ferlctl.teach import learning, load_meshes
from ferlctl.teach.viewer import BESIDE, viridis
from tests.conftest import assert_user_error, run_cli
from tests.teach.conftest import LAPTOP, start
from tests.teach.robots import ARM, TETRA, arm_package


def test_a_urdf_with_meshes_is_drawn_with_them_posed_by_the_kinematics(tmp_path: Path) -> None:
    model = RobotModel.load(urdf=arm_package(tmp_path))
    meshes = load_meshes(model)
    assert [m.link for m in meshes] == ["base", "upper", "lower", "hand"]
    upper = meshes[1]
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # the visual's yaw of 90 degrees
    placed = np.sort((2 * TETRA) @ turn.T + [0.0, 0.0, 0.15], axis=0)
    np.testing.assert_allclose(np.sort(upper.vertices, axis=0), placed, atol=1e-6)
    assert upper.rgba == (0.1, 0.2, 0.9, 1.0)  # the robot's material of that name
    np.testing.assert_allclose(np.sort(meshes[2].vertices, axis=0), np.sort(TETRA, axis=0), atol=1e-7)
    assert load_meshes(RobotModel.load()) == []  # the embedded JACO2 names none: simple shapes
    served = start(tmp_path / "session", ["laptop"], model=model, meshes=meshes, clock=False)
    try:
        nodes = served.server.scene._handle_from_node_name
        assert isinstance(nodes.get("/robot/upper/visual1"), viser.MeshHandle)
        assert isinstance(nodes.get("/robot/hand/visual3"), viser.MeshHandle)
        assert "/robot/link0" not in nodes  # no stand-in cylinders beside the meshes
        q = served.app.set_configuration(np.array([0.4, 2 * np.pi + 0.7]))
        rotations, positions = model.frames(torch.as_tensor(q).reshape(1, -1), ["lower"])
        frame = nodes["/robot/lower"]
        np.testing.assert_allclose(frame.position, positions[0, 0].numpy(), atol=1e-6)
        np.testing.assert_allclose(SO3(np.asarray(frame.wxyz)).as_matrix(), rotations[0, 0].numpy(), atol=1e-6)
    finally:
        served.stop()
    plain = start(tmp_path / "plain", ["laptop"], clock=False)
    try:
        assert isinstance(plain.server.scene._handle_from_node_name.get("/robot/link0"), viser.CylinderHandle)
    finally:
        plain.stop()


def test_a_missing_or_broken_mesh_is_one_line_before_the_server_starts(tmp_path: Path) -> None:
    missing = arm_package(tmp_path / "a", ARM.replace("../meshes/upper.stl", "../meshes/gone.stl"))
    result = run_cli("teach", "--urdf", missing, "-o", tmp_path / "s")
    assert_user_error(result, 1, "arm.urdf", "link 'upper'", "gone.stl", "not there")
    assert not (tmp_path / "s").exists()
    broken = arm_package(tmp_path / "b")
    (broken.parent.parent / "meshes" / "upper.stl").write_bytes(b"\x00\x01 not a mesh")
    with pytest.raises(KinematicsError, match=r"arm.urdf: link 'upper' names mesh '../meshes/upper.stl', which") as err:
        load_meshes(RobotModel.load(urdf=broken))
    assert "\n" not in err.value.message


def _check_image(node: viser.ImageHandle, cut: learning.SliceStates, values: np.ndarray, beside: object = 0.0) -> None:
    """The slice's image lies in its plane, each state the arm has there drawn where its hand is, in its colour."""
    image = node._image
    rows, cols = np.nonzero(image[..., 3])
    height, width = image.shape[:2]
    local = np.column_stack(
        [((cols + 0.5) / width - 0.5) * node.render_width, (0.5 - (rows + 0.5) / height) * node.render_height, 0 * rows]
    )
    pixels = local @ SO3(np.asarray(node.wxyz)).as_matrix().T + np.asarray(node.position) - beside
    hands = cut.states.select([f"{cut.states.layout.ee_frame}.{a}" for a in "xyz"])
    distance = np.linalg.norm(hands[:, None] - pixels[None], axis=2)
    assert distance.min(axis=1).max() < cut.cell * 0.4  # every hand is inside its cell's pixels
    assert distance.min(axis=0).max() < cut.cell * 0.8  # every coloured pixel is some hand's cell
    nearest = distance.argmin(axis=1)
    np.testing.assert_array_equal(image[rows[nearest], cols[nearest], :3], viridis(values))


def test_the_slice_moves_and_a_saved_trace_is_discarded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    model, scene = RobotModel.load(), load_scene(LAPTOP)
    traces = simulate_traces(model, scene.trace_objects(4, 0), "laptop", 4, seed=0, style=TeacherStyle())
    served = start(tmp_path / "session", ["laptop"], practice="laptop", clock=False)
    app, nodes = served.app, served.server.scene._handle_from_node_name
    computed: list[tuple[str, float]] = []
    real = learning.slice_states

    def counted(*args: object) -> learning.SliceStates:
        computed.append((str(args[2]), float(args[3])))  # type: ignore[arg-type]
        return real(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(learning, "slice_states", counted)
    try:
        for trace in traces:
            app.set_configuration(trace[0])
            app.record()
            for q in trace[1:]:
                app.set_configuration(q)
                app.sample()
            app.save()
        assert app.discard_saved() == 3  # the fourth is gone from the session and its recording
        read = ingest([tmp_path / "session" / "laptop.mcap"], IngestOptions(scene=scene))  # as `ferlctl ingest`
        assert [t["trace"] for t in read.traces] == [0, 1, 2]
        joints = np.column_stack([read.table.column(j).to_numpy() for j in model.joint_names])
        np.testing.assert_array_equal(joints[read.table.column("trace").to_numpy() == 2], traces[2])
        assert "/traces/2" in nodes
        assert "/traces/3" not in nodes
        app.learn(1).join()
        assert "/feature/learned" in nodes
        app.show("slice")
        loaded = learning.features(app.session, "laptop")
        assert loaded is not None
        for axis, offset in (("z", 0.3), ("x", 0.2), ("z", 0.3)):
            app.move_slice(axis, offset)
            assert app.wait_slice(300.0)
            cut = app._slices[(axis, offset)]  # the states it drew
            shown = learning.on_slice(loaded, cut, "laptop")
            assert len(cut.states.x) > 100
            _check_image(nodes["/feature/slice/learned"], cut, shown.learned)
            assert shown.truth is not None
            _check_image(nodes["/feature/slice/true"], cut, shown.truth, beside=BESIDE)
        assert computed == [("z", 0.3), ("x", 0.2)]  # the slice at z = 0.3 again was not computed twice
        assert "/feature/learned" not in nodes  # the slice replaces the workspace's points
        assert abs(shown.learned - shown.truth).mean() < 0.2  # three traces teach laptop's shape on the slice
        assert app.discard_saved() == 2
        assert "learn again" in app.status.trace  # the feature shown was learned with the trace
        app.show("workspace")
        assert "/feature/learned" in nodes
        assert "/feature/slice/learned" not in nodes
    finally:
        served.stop()
