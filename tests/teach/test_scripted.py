"""A scripted teacher on the page's own API: the simulated teacher's moves become the session's MCAP, which
learns the same feature as the same traces written by `simulate traces`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ferlctl.kinematics import RobotModel
from ferlctl.recordings import IngestOptions, ingest
from ferlctl.scene import load_scene
from ferlctl.simulate import TeacherStyle, simulate_traces
from ferlctl.teach import learning
from tests.conftest import run_cli
from tests.teach.conftest import LAPTOP, start


def _teach(app: object, traces: list[np.ndarray]) -> None:
    """Put the arm at each trace's states in turn while recording, one sample per state, and save it."""
    for trace in traces:
        app.set_configuration(trace[0])  # type: ignore[attr-defined]
        app.record()  # type: ignore[attr-defined]
        for q in trace[1:]:
            app.set_configuration(q)  # type: ignore[attr-defined]
            app.sample()  # type: ignore[attr-defined]
        app.save()  # type: ignore[attr-defined]


@pytest.mark.slow
def test_scripted_teacher_learns_the_feature_simulate_traces_learns(tmp_path: Path) -> None:
    model, scene = RobotModel.load(), load_scene(LAPTOP)
    traces = simulate_traces(model, scene.trace_objects(10, 0), "laptop", 10, seed=0, style=TeacherStyle())
    served = start(tmp_path / "session", ["laptop"], practice="laptop", clock=False)  # practice: truth shown
    try:
        _teach(served.app, traces)
        served.app.learn(2).join()  # a bootstrap ensemble, so the page can ask
        loaded = learning.features(served.app.session, "laptop")
        assert loaded is not None
        shown = learning.view(loaded, learning.workspace_states(served.app.session), "laptop")
        asked = served.app.ask()
        status = served.app.status.learning
    finally:
        served.stop()
    assert "ensemble of 2" in status
    assert shown.mse is not None
    assert f"MSE {shown.mse:.3g}" in status
    session = tmp_path / "session"
    read = ingest([session / "laptop.mcap"], IngestOptions(scene=scene))
    assert read.dataset["order"] == "decreasing"
    joints = np.column_stack([read.table.column(j).to_numpy() for j in model.joint_names])
    trace_ids = read.table.column("trace").to_numpy()
    for k, trace in enumerate(traces):
        np.testing.assert_array_equal(joints[trace_ids == k], trace)  # the recording holds exactly the moves
    simulated = tmp_path / "sim.mcap"
    steps = [
        ("simulate", "traces", "--gt", "laptop", "--scene", LAPTOP, "-n", "10", "--seed", "0", "-o", simulated),
        ("ingest", simulated, "-o", tmp_path / "traces.parquet"),
        ("states", tmp_path / "traces.parquet", "--scene", LAPTOP, "-o", tmp_path / "states.parquet"),
        (
            "learn-feature",
            tmp_path / "states.parquet",
            "--seeds",
            "0,1",
            "--bootstrap",
            "--threads",
            "1",
            "--jobs",
            "1",
            "-o",
            tmp_path / "feature",
        ),
        ("testset", "-n", "2000", "--scene", LAPTOP, "-o", tmp_path / "test.parquet"),
    ]
    for step in steps:
        result = run_cli(*step)
        assert result.code == 0, (step, result.stderr)
    mse = {}
    runs = (
        ("page", session / "laptop" / "feature", tmp_path / "test.parquet"),
        ("cli", tmp_path / "feature", tmp_path / "test.parquet"),
        ("shown", session / "laptop" / "feature", session / "workspace.parquet"),  # what the page showed
    )
    for name, feature, testset in runs:
        report = tmp_path / f"report-{name}"
        result = run_cli("evaluate", feature, "--gt", "laptop", "--testset", testset, "-o", report)
        assert result.code == 0, result.stderr
        mse[name] = json.loads((report / "report.json").read_text())["groups"]["10"]["all"]["mse"]["mean"]
    assert mse["page"] == pytest.approx(mse["cli"], rel=1e-9, abs=1e-12)
    assert mse["page"] < 0.05  # and it is a feature, not noise
    assert shown.mse == pytest.approx(mse["shown"], rel=1e-9)  # the page's MSE is evaluate's on its workspace
    starts = tmp_path / "starts.parquet"
    result = run_cli(
        "suggest-starts",
        session / "laptop" / "feature",
        "--candidates",
        session / "workspace.parquet",
        "-k",
        "1",
        "-o",
        starts,
    )
    assert result.code == 0, result.stderr
    row = pq.read_table(starts).to_pylist()[0]
    np.testing.assert_array_equal(asked, [row[j] for j in model.joint_names])  # ask moved the arm there
