"""The teaching page in a real headless browser: dragging the handle records traces that ingest back as drawn."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import viser

from ferlctl.kinematics import RobotModel
from ferlctl.recordings import IngestOptions, ingest
from ferlctl.scene import load_scene
from ferlctl.teach import Served, load_meshes
from tests.teach.browser import Page, browse, drag, readout
from tests.teach.conftest import LAPTOP, start
from tests.teach.robots import arm_package

AXES = (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([-1.0, 0.0, 0.0]))


def _local_only(page: Page) -> None:
    assert page.requests, "the page fetched nothing"
    assert all(url.startswith(("http://127.0.0.1", "ws://127.0.0.1", "data:", "blob:")) for url in page.requests)


@pytest.mark.slow  # a real browser and WebGL in software: about 30 s, so with the slow tier
def test_page_loads_offline_and_the_handle_moves_the_arm(served: Served) -> None:
    with browse(served.url) as page:
        assert "Keep the hand off the laptop" in page.text("Keep the hand off the laptop")
        assert page.text("Traces saved:").endswith("Traces saved: 0")
        page.tab.get_by_text("Joints").click()
        before = served.app.q.copy()
        centre = np.asarray(served.app.handle.position)
        seen = drag(page, centre, AXES[0], 0.13, 3)
        assert not np.allclose(served.app.q, before)
        np.testing.assert_allclose(readout(seen[-1]), served.app.q, atol=1e-8)  # the readout is the arm's state
        _local_only(page)
        assert page.errors == []


def _is_subsequence(rows: np.ndarray, seen: list[np.ndarray]) -> bool:
    """Whether every row is one of the states the page showed, in the order it showed them."""
    position = 0
    for row in rows:
        while position < len(seen) and not np.allclose(row, seen[position], atol=1e-6, rtol=0):
            position += 1
        if position == len(seen):
            return False
    return True


@pytest.mark.slow
def test_three_dragged_traces_are_recorded_learned_and_shown(tmp_path: Path) -> None:
    served = start(tmp_path / "session", ["laptop"])
    try:
        with browse(served.url) as page:
            page.tab.get_by_text("Joints").click()
            drawn = []
            for k, axis in enumerate(AXES):
                if k == 0:
                    page.tab.get_by_label("Rate this trace").check()  # trace 0 rated 10 -> 0, the others not
                if k == 1:
                    page.tab.get_by_label("Rate this trace").uncheck()
                page.click("Record")
                page.text("[recording]")
                seen = drag(page, np.asarray(served.app.handle.position), axis, 0.13, 6)
                page.click("Stop")
                page.text("Stopped:")
                page.click("Save")
                page.text(f"Traces saved: {k + 1}")
                drawn.append(np.array([readout(s) for s in seen]))
            page.click("Record")  # a fourth trace, saved and then taken back
            page.text("[recording]")
            drag(page, np.asarray(served.app.handle.position), AXES[1], 0.13, 3)
            page.click("Save")
            page.text("Traces saved: 4")
            page.click("Discard last saved")
            page.text("Traces saved: 3")
            page.click("Learn")
            page.tab.get_by_text("workspace states").wait_for(timeout=900_000)  # training: minutes when loaded
            shown = page.text("workspace states")
            assert "Learned (one network)" in shown
            page.tab.get_by_label("Show feature").click()
            page.tab.get_by_role("option", name="slice").click()
            assert page.text("cells the arm reaches").startswith("Slice z = 0.3 m:")
            if os.environ.get("FERLCTL_TEACH_SCREENSHOT"):
                page.tab.get_by_text("Joints").click()
                page.tab.locator(".mantine-Notification-closeButton").click()  # the software-WebGL notice
                page.tab.screenshot(path=os.environ["FERLCTL_TEACH_SCREENSHOT"])
            _local_only(page)
            assert page.errors == []
    finally:
        served.stop()
    assert served.server.scene._handle_from_node_name.get("/feature/slice/learned") is not None  # the view drawn
    read = ingest([tmp_path / "session" / "laptop.mcap"], IngestOptions(scene=load_scene(LAPTOP)))  # no 4th trace
    assert read.dataset["order"] == "decreasing"
    assert [t["trace"] for t in read.traces] == [0, 1, 2]
    assert (read.traces[0].get("start_label"), read.traces[0].get("end_label")) == (1.0, 0.0)
    assert read.traces[1].get("start_label") is None
    joints = np.column_stack([read.table.column(j).to_numpy() for j in served.app.session.model.joint_names])
    ids = read.table.column("trace").to_numpy()
    for k, seen in enumerate(drawn):
        rows = joints[ids == k]
        np.testing.assert_array_equal(rows, served.app.session.tasks["laptop"].traces[k])
        assert len(rows) >= 3
        assert _is_subsequence(rows, list(seen)), k  # each recorded state is one the IK produced, in order
    assert (tmp_path / "session" / "laptop" / "feature" / "feature.json").is_file()


@pytest.mark.slow
def test_a_robot_with_meshes_is_drawn_without_page_errors(tmp_path: Path) -> None:
    model = RobotModel.load(urdf=arm_package(tmp_path))
    served = start(tmp_path / "session", ["laptop"], model=model, meshes=load_meshes(model))
    try:
        with browse(served.url) as page:
            page.tab.get_by_text("Joints").click()
            page.text("q = ")
            _local_only(page)
            assert page.errors == []
        assert isinstance(served.server.scene._handle_from_node_name.get("/robot/upper/visual1"), viser.MeshHandle)
    finally:
        served.stop()
