"""The handle's inverse kinematics and the session folder that survives a closed tab or a crash."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ferlctl.errors import UsageError
from ferlctl.kinematics import RobotModel
from ferlctl.recordings import IngestOptions, ingest
from ferlctl.scene import load_scene
from ferlctl.teach import TeachSession, solve_ik
from ferlctl.teach.ik import ee_position
from ferlctl.vocabulary import Order
from tests.teach.conftest import LAPTOP

ARM = """<robot name="arm">
  <link name="base"/><link name="upper"/><link name="lower"/><link name="hand"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="elbow" type="continuous"><parent link="upper"/><child link="lower"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 1 0"/></joint>
  <joint name="wrist" type="fixed"><parent link="lower"/><child link="hand"/><origin xyz="0 0 0.3"/></joint>
</robot>
"""


def test_ik_reaches_a_target_near_where_the_arm_is() -> None:
    model = RobotModel.load()
    start = np.array([0.0, 3.6, 0.0, 1.0, 0.0, 1.5, 0.0])
    target = ee_position(model, start) + np.array([0.05, -0.03, 0.02])
    q = solve_ik(model, start, target)
    np.testing.assert_allclose(ee_position(model, q), target, atol=1e-5)
    assert np.abs(q - start).max() < 0.5  # a small move of the hand is a small move of the arm


def test_ik_respects_limits_and_never_wraps_continuous_joints(tmp_path: Path) -> None:
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(ARM)
    model = RobotModel.load(urdf=urdf)
    start = np.array([0.0, 2 * np.pi + 0.3])  # the elbow turned once round already
    q = solve_ik(model, start, np.array([0.8, 0.0, 0.3]))  # far beyond the shoulder's reach to the side
    assert -0.5 <= q[0] <= 0.5
    assert q[0] == pytest.approx(0.5)  # pressed against its limit
    assert q[1] > np.pi  # the continuous joint moved on from 2 pi + 0.3, not back into [-pi, pi]


def test_a_session_is_continued_from_disk(tmp_path: Path) -> None:
    model, scene = RobotModel.load(), load_scene(LAPTOP)
    folder = tmp_path / "s"
    session = TeachSession.open(folder, model, scene.objects, Order.decreasing, str(LAPTOP), ["laptop"])
    traces = [np.linspace(np.full(7, k * 0.1), np.full(7, k * 0.1 + 0.6), 5 + k) for k in range(3)]
    for k, trace in enumerate(traces):
        session.save("laptop", trace, (10.0, 0.0) if k == 0 else None)
    session.discard("laptop", 1)
    again = TeachSession.open(folder, model, scene.objects, Order.decreasing, str(LAPTOP), ["laptop", "table"])
    assert len(again.tasks["laptop"].traces) == 2
    np.testing.assert_array_equal(again.tasks["laptop"].traces[1], traces[2])
    assert again.tasks["laptop"].ratings == [(10.0, 0.0), None]
    read = ingest([folder / "laptop.mcap"], IngestOptions())
    assert len(read.traces) == 2
    assert read.traces[0]["objects"] == {k: list(v) for k, v in scene.objects.items()}
    with pytest.raises(UsageError, match="taught decreasing"):
        TeachSession.open(folder, model, scene.objects, Order.increasing, None, ["laptop"])
    with pytest.raises(UsageError, match="objects"):
        TeachSession.open(folder, model, {"laptop": (0.0, 0.0, 0.0)}, Order.decreasing, None, ["laptop"])
    with pytest.raises(UsageError, match="0-10"):
        again.save("laptop", traces[0], (11.0, 0.0))
    again.discard("laptop", -1)
    again.discard("laptop", -1)
    assert not (folder / "laptop.mcap").exists()  # no traces, no recording
