"""A feature on relative columns is applied, evaluated and planned with through the same derivation, differentiably."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from ferlctl.errors import ArtefactError
from ferlctl.evaluate.scoring import evaluate_features
from ferlctl.features import load_feature
from ferlctl.features.store import apply_feature
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from ferlctl.kinematics.states import States
from ferlctl.reward.cost import build_cost
from ferlctl.reward.terms import make_reward, make_term
from tests.reward.make_feature import make_feature


@pytest.fixture(scope="module")
def relative(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_feature(tmp_path_factory.mktemp("relative") / "f", 0, subspace=("relative:laptop",))


def _moved_states(count: int = 64) -> States:
    """Random arm configurations, the laptop somewhere else in every state."""
    builder = RawStateBuilder(RobotModel.load(), ["human", "laptop"])
    draw = np.random.default_rng(1)
    q = draw.uniform(0, 2 * np.pi, (count, 7))
    objects = np.stack([np.tile([-0.2, -0.5, 0.6], (count, 1)), draw.uniform(-0.9, -0.4, (count, 3))], 1)
    x = builder.build(q, objects)
    return States(x, builder.layout, np.zeros(count, np.int32), np.arange(count, dtype=np.int32), {}, "moved")


def test_apply_evaluate_and_the_reward_agree_on_derived_columns(relative: Path) -> None:
    feature = load_feature(relative)
    assert feature.document["subspace"]["groups"] == ["relative:laptop"]
    assert feature.columns[-1] == "j2s7s300_link_7.z-laptop.z"
    states = _moved_states()
    expected = feature.module(
        torch.as_tensor(states.layout.picker(feature.columns).array(states.x), dtype=torch.float32)
    )
    applied = apply_feature(feature, states).column("value").to_numpy()
    np.testing.assert_allclose(applied, expected.detach().double().numpy(), rtol=1e-6)
    (result,), _, _ = evaluate_features([feature], "laptop", states, clip=False)
    np.testing.assert_allclose(result.values, applied, rtol=1e-6)
    cost = build_cost(make_reward([make_term(str(relative), 1.0)]), states.layout, dtype=torch.float64)
    np.testing.assert_allclose(cost(torch.as_tensor(states.x)).detach().numpy(), applied, rtol=1e-5, atol=1e-6)


def test_the_cost_is_translation_invariant_and_its_gradient_reaches_the_laptop(relative: Path) -> None:
    states = _moved_states(16)
    layout = states.layout
    cost = build_cost(make_reward([make_term(str(relative), 1.0)]), layout, dtype=torch.float64)
    x = torch.as_tensor(states.x).requires_grad_(True)
    cost(x).sum().backward()
    assert x.grad is not None
    grad = {c: x.grad[:, i] for i, c in enumerate(layout.columns)}
    for a in "xyz":  # d/d laptop = - sum over frames of d/d frame: the feature reads only differences
        frames = sum(grad[f"{f}.{a}"] for f in layout.frames)
        torch.testing.assert_close(grad[f"laptop.{a}"], -frames)
        assert bool((grad[f"laptop.{a}"] != 0).any())
    moved = torch.as_tensor(states.x).clone()  # every frame and the laptop shifted together
    shift = torch.tensor([0.3, -0.2, 0.1], dtype=torch.float64)
    for name in [*layout.frames, "laptop"]:
        moved[:, [layout.columns.index(f"{name}.{a}") for a in "xyz"]] += shift
    torch.testing.assert_close(cost(moved), cost(torch.as_tensor(states.x)), rtol=1e-5, atol=1e-6)


def test_a_scene_without_the_object_is_refused_naming_it(relative: Path) -> None:
    layout = RawStateBuilder(RobotModel.load(), ["human"]).layout
    with pytest.raises(ArtefactError, match=r"needs object\(s\) laptop, which the scene's raw state lacks"):
        build_cost(make_reward([make_term(str(relative), 1.0)]), layout)


def test_a_distance_feature_agrees_everywhere_and_is_rotation_invariant(tmp_path: Path) -> None:
    distances = make_feature(tmp_path / "d", 0, subspace=("ee_distances",))
    feature = load_feature(distances)
    assert feature.columns == ["|j2s7s300_link_7.xy-human.xy|", "|j2s7s300_link_7.xy-laptop.xy|"]
    states = _moved_states(32)
    applied = apply_feature(feature, states).column("value").to_numpy()
    (result,), _, _ = evaluate_features([feature], "laptop", states, clip=False)
    np.testing.assert_allclose(result.values, applied, rtol=1e-6)
    cost = build_cost(make_reward([make_term(str(distances), 1.0)]), states.layout, dtype=torch.float64)
    x = torch.as_tensor(states.x).requires_grad_(True)
    value = cost(x)
    np.testing.assert_allclose(value.detach().numpy(), applied, rtol=1e-5, atol=1e-6)
    value.sum().backward()
    assert x.grad is not None
    column = {c: i for i, c in enumerate(states.layout.columns)}
    assert bool((x.grad[:, column["laptop.x"]] != 0).any())
    assert bool((x.grad[:, column["laptop.z"]] == 0).all())  # a distance over the table plane
    # turning the end effector and both objects about the vertical axis changes no distance
    turned = torch.as_tensor(states.x).clone()
    c, s = np.cos(0.7), np.sin(0.7)
    for name in ["j2s7s300_link_7", "human", "laptop"]:
        px, py = turned[:, column[f"{name}.x"]].clone(), turned[:, column[f"{name}.y"]].clone()
        turned[:, column[f"{name}.x"]], turned[:, column[f"{name}.y"]] = c * px - s * py, s * px + c * py
    torch.testing.assert_close(cost(turned), value.detach(), rtol=1e-5, atol=1e-6)
    without = RawStateBuilder(RobotModel.load(), ["laptop"]).layout
    with pytest.raises(ArtefactError, match=r"needs object\(s\) human, which the scene's raw state lacks"):
        build_cost(make_reward([make_term(str(distances), 1.0)]), without)
