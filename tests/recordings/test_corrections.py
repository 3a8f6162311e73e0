"""Correction recordings: a simulated push round-trips through the reader in every container."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.optimizer import Problem
from ferlctl.recordings.corrections import AUTHORS_BASELINE, CorrectionOptions, read_correction
from ferlctl.reward.terms import make_reward, make_term
from ferlctl.scene import load_scene
from ferlctl.simulate.corrections import PusherStyle, simulate_push
from ferlctl.vocabulary import Format
from tests.reward.make_feature import LAPTOP_SCENE

OBJECTS = load_scene(LAPTOP_SCENE).objects


@pytest.mark.parametrize("fmt", list(Format))
def test_a_simulated_push_round_trips(tmp_path: Path, fmt: Format) -> None:
    model = RobotModel.load()
    start, goal = np.full(7, 3.0), np.array([3.6, 3.0, 3.0, 2.4, 3.0, 3.0, 3.0])
    plan = Problem().upsample_matrix() @ np.linspace(start, goal, 5)
    truth = make_reward([make_term("table", 10.0)])
    path = tmp_path / {Format.mcap: "c.mcap", Format.ros1: "c.bag", Format.ros2: "c"}[fmt]
    style = PusherStyle(sensor_noise=0.0)
    sim = simulate_push(path, model, OBJECTS, plan, truth, seed=3, style=style, fmt=fmt)
    again = simulate_push(tmp_path / "again.mcap", model, OBJECTS, plan, truth, seed=3, style=style)
    np.testing.assert_array_equal(again.torques, sim.torques)  # deterministic for a seed
    correction = read_correction(path)
    (push,) = correction.pushes
    np.testing.assert_allclose(push.times, sim.times, atol=1e-9)
    np.testing.assert_allclose(push.torques, sim.torques, atol=1e-9)
    np.testing.assert_allclose(correction.baseline, AUTHORS_BASELINE)  # from the session annotation
    assert push.plan is not None
    np.testing.assert_allclose(push.plan.waypoints, plan, atol=1e-12)
    np.testing.assert_allclose(push.plan.times, Problem().times(), atol=1e-9)
    assert correction.session["objects"] == {k: list(v) for k, v in OBJECTS.items()}
    # Without the baseline the bias of joint 2 (17 N m) reads as one push over the whole plan.
    biased = read_correction(path, CorrectionOptions(baseline=(0.0,) * 7))
    assert len(biased.pushes[0].times) > 150
