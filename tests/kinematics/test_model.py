"""The chain and the raw state: pytorch-kinematics equality, a toy robot, gradients, the 97-column layout."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from tests.kinematics.helpers import TOY_URDF


@pytest.mark.parametrize("urdf", ["jaco2", "toy"])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_kernel_equals_pytorch_kinematics(tmp_path: Path, urdf: str, dtype: torch.dtype) -> None:
    if urdf == "toy":
        path = tmp_path / "toy.urdf"
        path.write_text(TOY_URDF)
        model = RobotModel.load(urdf=path)
    else:
        model = RobotModel.load()
    q = torch.rand(257, len(model.joint_names), dtype=torch.float64, generator=torch.Generator().manual_seed(0)) * 6
    chain = model.chain
    chain.to(dtype=torch.float64)
    chain._static_offsets = chain._static_offsets.double()  # pk's own (float32-parsed) origins
    chain.axes = chain.axes.double()
    expected = chain.forward_kinematics_tensor(q)  # (frames, B, 4, 4)
    names = [chain.idx_to_frame[i] for i in range(chain._num_frames)]
    rotations, positions = model.frames(q.to(dtype), names)
    # pk parses origins in float32: agreement is to ~1e-6, not to float64 precision
    assert torch.allclose(rotations.double(), expected[..., :3, :3].transpose(0, 1), atol=5e-6)
    assert torch.allclose(positions.double(), expected[..., :3, 3].transpose(0, 1), atol=5e-6)


def test_toy_robot_frames_and_layout(tmp_path: Path) -> None:
    path = tmp_path / "toy.urdf"
    path.write_text(TOY_URDF)
    model = RobotModel.load(urdf=path)
    assert model.joint_names == ["yaw", "lift", "wrist"]
    assert model.frame_names == ["a", "b", "c"]
    tool = RobotModel.load(urdf=path, ee="tool")
    assert tool.ee_frame == "tool"
    assert tool.frame_names == ["a", "b", "c", "tool"]
    layout = RawStateBuilder(tool, ["cup"]).layout
    assert len(layout.columns) == 3 + 9 * 4 + 3 * 4 + 3
    assert layout.groups["ee_position"] == ["tool.x", "tool.y", "tool.z"]
    assert layout.groups["ee_xy"] == ["tool.x", "tool.y"]  # over the table plane
    assert layout.groups["ee_z"] == ["tool.z"]
    # the fixed mount: tool = c * origin, independent of q beyond c
    q = torch.tensor([[0.3, 0.2, -1.0]], dtype=torch.float64)
    rotations, positions = tool.frames(q, ["c", "tool"])
    assert torch.allclose(
        positions[0, 1], positions[0, 0] + rotations[0, 0] @ torch.tensor([0, 0, 0.12], dtype=torch.float64)
    )
    sub = RobotModel.load(urdf=path, base="a", ee="c")
    assert sub.joint_names == ["lift", "wrist"]


def test_raw_state_is_differentiable() -> None:
    model = RobotModel.load()
    builder = RawStateBuilder(model, ["human", "laptop"])
    q = torch.rand(3, 7, dtype=torch.float64, requires_grad=True)
    objects = torch.tensor([[-0.2, -0.5, 0.6], [-0.8, 0.0, 0.0]], dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda x: builder(x, objects), (q,))


@pytest.mark.parametrize("urdf", ["jaco2", "toy"])
def test_the_jacobian_gradient_equals_autograd_through_the_frames(tmp_path: Path, urdf: str) -> None:
    # the raw state's gradient comes from the geometric Jacobian (revolute and, on the toy, prismatic joints,
    # and a fixed tool frame below them); autograd through the composed frames is the reference
    if urdf == "toy":
        path = tmp_path / "toy.urdf"
        path.write_text(TOY_URDF)
        model = RobotModel.load(urdf=path, ee="tool")
    else:
        model = RobotModel.load()
    generator = torch.Generator().manual_seed(1)
    q = torch.rand(64, len(model.joint_names), dtype=torch.float64, generator=generator) * 6 - 3
    builder = RawStateBuilder(model, [])
    columns = builder.layout.columns
    weights = torch.randn(64, len(columns), dtype=torch.float64, generator=generator)
    reference = q.clone().requires_grad_(True)
    rotations, positions = model.frames(reference, builder.layout.frames)
    state = torch.cat([reference, rotations.reshape(64, -1), positions.reshape(64, -1)], 1)
    assert torch.equal(state, builder(q))
    ee = model.ee_frame
    # every column; the end effector's rotation alone (a cup's orientation); its height alone (the table);
    # the angles alone (the backward pass skips the frames whose gradient is zero)
    for read in (columns, [c for c in columns if c.startswith(f"{ee}.r")], [f"{ee}.z"], model.joint_names):
        mask = torch.tensor([c in read for c in columns], dtype=torch.float64)
        mine = q.clone().requires_grad_(True)
        (gradient,) = torch.autograd.grad((builder(mine) * weights * mask).sum(), mine)
        (expected,) = torch.autograd.grad((state * weights * mask).sum(), reference, retain_graph=True)
        torch.testing.assert_close(gradient, expected, rtol=1e-12, atol=1e-12)
    (height,) = torch.autograd.grad(positions[:, builder.layout.frames.index(ee), 2].sum(), reference)
    torch.testing.assert_close(builder.height_gradient(state.detach()), height, rtol=1e-12, atol=1e-12)


def test_jaco2_layout_is_the_recorded_97_columns() -> None:
    layout = RawStateBuilder(RobotModel.load(), ["human", "laptop"]).layout
    columns = layout.columns
    index = {c: i for i, c in enumerate(columns)}
    groups = {k: [index[c] for c in v] for k, v in layout.groups.items()}
    assert len(columns) == 97
    assert groups["angles"] == list(range(7))
    assert groups["rotations"] == list(range(7, 70))
    assert groups["ee_rotation"] == list(range(61, 70))
    assert groups["positions"] == list(range(70, 97))
    assert groups["ee_position"] == list(range(88, 91))
    assert groups["objects"] == list(range(91, 97))
