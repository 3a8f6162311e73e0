"""Derived column groups: joint frames relative to each scene object, computed on the fly, exact and differentiable."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ferlctl.errors import FeatureError
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel


def _states(count: int = 6) -> tuple[torch.Tensor, torch.Tensor, RawStateBuilder]:
    builder = RawStateBuilder(RobotModel.load(), ["human", "laptop"])
    draw = np.random.default_rng(3)
    q = torch.as_tensor(draw.uniform(0, 2 * np.pi, (count, 7)), dtype=torch.float64)
    objects = torch.as_tensor(draw.uniform(-1, 1, (count, 2, 3)))  # every state its own placement
    return q, objects, builder


def test_relative_columns_are_frame_minus_object_exactly() -> None:
    q, objects, builder = _states()
    layout = builder.layout
    x = builder(q, objects)
    columns = layout.select(["relative:laptop"])
    assert len(columns) == 3 * len(layout.frames)
    assert columns[-3:] == [f"j2s7s300_link_7.{a}-laptop.{a}" for a in "xyz"]
    assert layout.select(["ee_relative:laptop"]) == columns[-3:]
    _, frames = builder.model.frames(q, layout.frames)
    expected = (frames - objects[:, 1:2, :]).reshape(len(q), -1)
    assert torch.equal(layout.picker(columns)(x), expected)
    assert np.array_equal(layout.picker(columns).array(x.numpy()), expected.numpy())
    # stored columns come out bit-identical, also mixed with derived ones
    mixed = layout.select(["ee_position", "ee_relative:human"])
    assert mixed[:3] == layout.groups["ee_position"]
    picked = layout.picker(mixed)(x)
    assert torch.equal(picked[:, :3], x[:, [layout.columns.index(c) for c in mixed[:3]]])
    assert torch.equal(picked[:, 3:], frames[:, -1] - objects[:, 0])


def test_relative_columns_carry_the_gradient_to_joints_and_objects() -> None:
    q, objects, builder = _states()
    q.requires_grad_(True)
    objects.requires_grad_(True)
    picker = builder.layout.picker(builder.layout.select(["ee_relative:laptop"]))
    picker(builder(q, objects)).sum().backward()
    assert objects.grad is not None
    assert q.grad is not None
    assert torch.equal(objects.grad[:, 1], torch.full((len(q), 3), -1.0, dtype=torch.float64))
    assert torch.equal(objects.grad[:, 0], torch.zeros(len(q), 3, dtype=torch.float64))
    assert bool((q.grad[:, 0].abs() > 0).all())  # the base joint moves the end effector


def test_candidates_expand_per_object_and_unknown_groups_name_the_known() -> None:
    layout = _states()[2].layout
    expanded = layout.expand([("positions",), ("relative:*",), ("ee_relative:*", "ee_rotation"), ("positions",)])
    assert expanded == [
        ("positions",),
        ("relative:human",),
        ("relative:laptop",),
        ("ee_relative:human", "ee_rotation"),
        ("ee_relative:laptop", "ee_rotation"),
    ]
    with pytest.raises(FeatureError, match=r"unknown column group\(s\) relative:cup; known: .*relative:laptop"):
        layout.select(["relative:cup"])
    assert layout.missing(["j2s7s300_link_3.y-human.y", "j2s7s300_link_3.y-cup.y"]) == ["j2s7s300_link_3.y-cup.y"]
    bare = RawStateBuilder(RobotModel.load(), []).layout
    assert bare.expand([("positions",), ("relative:*",)]) == [("positions",)]
    with pytest.raises(FeatureError, match="stand for objects that move, and none does"):
        bare.expand([("relative:*",)])


def test_distance_columns_are_planar_norms_in_the_order_asked_for() -> None:
    q, objects, builder = _states()
    layout = builder.layout
    x = builder(q, objects)
    columns = layout.select(["ee_distances"])
    assert columns == ["|j2s7s300_link_7.xy-human.xy|", "|j2s7s300_link_7.xy-laptop.xy|"]
    _, frames = builder.model.frames(q, layout.frames)
    planar = frames[:, -1:, :2] - objects[:, :, :2]  # (B, objects, xy)
    expected = torch.linalg.vector_norm(planar, dim=2)
    assert torch.allclose(layout.picker(columns)(x), expected, rtol=0, atol=1e-9)
    assert np.allclose(layout.picker(columns).array(x.numpy()), expected.numpy(), rtol=0, atol=1e-9)
    # any mix of stored, differenced and distance columns keeps the asked-for order
    mixed = [columns[1], *layout.groups["ee_xy"], columns[0], "j2s7s300_link_7.z-human.z"]
    picked = layout.picker(mixed)(x)
    assert torch.equal(picked[:, 1:3], x[:, [layout.columns.index(c) for c in mixed[1:3]]])
    assert torch.allclose(picked[:, [0, 3]], expected[:, [1, 0]], rtol=0, atol=1e-9)
    assert torch.equal(picked[:, 4], frames[:, -1, 2] - objects[:, 0, 2])


def test_distance_gradient_is_finite_over_the_object_and_unit_length_elsewhere() -> None:
    q, objects, builder = _states(4)
    layout = builder.layout
    x = builder(q, objects).detach()
    over = x.clone()
    ee_xy = [layout.columns.index(c) for c in layout.groups["ee_xy"]]
    over[0, ee_xy] = over[0, [layout.columns.index("laptop.x"), layout.columns.index("laptop.y")]]
    over.requires_grad_(True)
    layout.picker(["|j2s7s300_link_7.xy-laptop.xy|"])(over).sum().backward()
    assert over.grad is not None
    assert bool(torch.isfinite(over.grad).all())
    assert torch.allclose(over.grad[1:, ee_xy].norm(dim=1), torch.ones(3, dtype=torch.float64))


def test_distances_need_objects_and_are_a_candidate_only_with_them() -> None:
    layout = _states()[2].layout
    assert layout.expand([("ee_xy",), ("ee_distances",)], objects=[]) == [("ee_xy",), ("ee_distances",)]
    bare = RawStateBuilder(RobotModel.load(), []).layout
    assert "ee_distances" not in bare.derived_groups
    assert bare.expand([("ee_xy",), ("ee_distances",)]) == [("ee_xy",)]
    with pytest.raises(FeatureError, match="ee_distances needs scene objects"):
        bare.expand([("ee_distances",)])
    with pytest.raises(FeatureError, match="need scene objects, and these states have none"):
        bare.select(["ee_distances"])
