"""ingest --kind corrections and correct as a user runs them: the artefact holds the recording's pushes, bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from ferlctl.artefacts import sha256_path
from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.optimizer import Problem
from ferlctl.recordings.corrections import AUTHORS_BASELINE, SESSION_EVENT, Plan, read_correction
from ferlctl.recordings.corrections_parquet import read_corrections
from ferlctl.recordings.writers import CorrectionSession, write_correction
from ferlctl.reward.terms import make_reward, make_term, read_reward, write_reward
from ferlctl.scene import load_scene
from ferlctl.simulate.corrections import PusherStyle, simulate_push
from tests.cli.conftest import SCENE
from tests.conftest import assert_user_error, run_cli

START, GOAL = np.full(7, 3.0), np.array([3.6, 3.0, 3.0, 2.4, 3.0, 3.0, 3.0])


@pytest.fixture(scope="module")
def pushed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A recording of one simulated push (task 1's person) against a straight-line plan."""
    path = tmp_path_factory.mktemp("pushed") / "push.mcap"
    plan = Problem().upsample_matrix() @ np.linspace(START, GOAL, 5)
    truth = make_reward([make_term("coffee", 0.0), make_term("table", 10.0), make_term("laptop", 10.0)])
    simulate_push(path, RobotModel.load(), load_scene(SCENE).objects, plan, truth, seed=2, style=PusherStyle())
    return path


def test_ingest_corrections_keeps_every_push(pushed: Path, tmp_path: Path) -> None:
    artefact = tmp_path / "c.parquet"
    made = run_cli("ingest", pushed, "--kind", "corrections", "-o", artefact)
    assert made.code == 0, made.stderr
    assert "1 push(es)" in made.stdout
    direct, stored = read_correction(pushed), read_corrections(artefact)
    (push,), (again,) = direct.pushes, stored.pushes
    np.testing.assert_array_equal(again.torques, push.torques)
    np.testing.assert_array_equal(again.times, push.times)
    assert again.start_ns == push.start_ns
    assert push.plan is not None
    assert again.plan is not None
    np.testing.assert_array_equal(again.plan.waypoints, push.plan.waypoints)
    np.testing.assert_array_equal(again.plan.times, push.plan.times)
    np.testing.assert_allclose(stored.baseline, AUTHORS_BASELINE)
    np.testing.assert_array_equal(stored.positions, direct.positions[[0, -1]])
    assert stored.session["event"] == "correction_session"
    table = pq.read_table(artefact)
    assert {"push", "plan", "stamp_ns", "time_s", *direct.joints} <= set(table.column_names)
    inputs = json.loads((table.schema.metadata or {})[b"ferlctl.provenance"])["inputs"]
    assert inputs == [{"path": str(pushed), "sha256": sha256_path(pushed)}]


def _quiet(path: Path) -> Path:
    """A recording of a plan executed without anybody pushing (torques at the sensors' bias)."""
    plan = Problem().upsample_matrix() @ np.linspace(START, GOAL, 5)
    times = np.arange(0, 21) * 1_000_000_000 + 1_000
    positions = plan[::2]
    efforts = np.tile(AUTHORS_BASELINE, (21, 1))
    joints = list(RobotModel.load().joint_names)
    events = [(1_000, {"event": SESSION_EVENT, "torque_baseline": list(AUTHORS_BASELINE)})]
    write_correction(
        path, CorrectionSession(joints, times, positions, efforts, [Plan(plan, Problem().times(), 1_000)], events)
    )
    return path


_WITHOUT_PANDAS = """
import sys


class NoPandas:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "pandas":
            raise ImportError("pandas is a dev extra only")


sys.meta_path.insert(0, NoPandas())
from ferlctl.cli.app import main

sys.argv = ["ferlctl", *sys.argv[1:]]
main()
"""


def test_ingest_corrections_needs_no_pandas(pushed: Path, tmp_path: Path) -> None:
    """pandas is a dev extra: a plain install ingests corrections all the same."""
    import subprocess
    import sys

    artefact = tmp_path / "c.parquet"
    args = ["ingest", str(pushed), "--kind", "corrections", "-o", str(artefact)]
    done = subprocess.run([sys.executable, "-c", _WITHOUT_PANDAS, *args], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert "1 push(es)" in done.stdout
    assert pq.read_table(artefact).num_rows > 0


def test_ingest_refuses_a_recording_without_a_push_and_options_of_another_kind(pushed: Path, tmp_path: Path) -> None:
    quiet, out = _quiet(tmp_path / "quiet.mcap"), tmp_path / "c.parquet"
    assert_user_error(run_cli("ingest", quiet, "--kind", "corrections", "-o", out), 1, "quiet.mcap", "no push")
    misplaced = run_cli("ingest", pushed, "--kind", "corrections", "--trim", "0.1", "-o", out)
    assert_user_error(misplaced, 2, "--trim 0.1", "not corrections")
    assert_user_error(run_cli("ingest", pushed, "--epsilon", "1,2", "-o", out), 2, "--epsilon 1,2", "corrections")
    bad = run_cli("ingest", pushed, "--kind", "corrections", "--epsilon", "1,2", "-o", out)
    assert_user_error(bad, 2, "--epsilon", "7")
    assert not out.exists()


@pytest.mark.slow
def test_correct_reads_the_artefact_as_the_recording_and_refuses_bad_input(pushed: Path, tmp_path: Path) -> None:
    artefact, reward = tmp_path / "c.parquet", tmp_path / "r.json"
    assert run_cli("ingest", pushed, "--kind", "corrections", "-o", artefact).code == 0
    write_reward(reward, make_reward([make_term("coffee", 0.0), make_term("table", 10.0)]))
    written = []
    for source in (pushed, artefact):
        out = tmp_path / f"{source.suffix[1:]}.json"
        result = run_cli("correct", reward, source, "--scene", SCENE, "--expand", "laptop", "-o", out)
        assert result.code == 0, result.stderr
        assert "1 push(es)" in result.stdout
        written.append(read_reward(out).weights())
    assert written[0] == written[1]
    out = tmp_path / "u.json"
    quiet = _quiet(tmp_path / "quiet.mcap")
    assert_user_error(run_cli("correct", reward, quiet, "-o", out), 1, "quiet.mcap", "no push")
    other = tmp_path / "other.parquet"
    pq.write_table(pa.table({"x": [1.0]}), other)
    assert_user_error(run_cli("correct", reward, other, "-o", out), 1, "other.parquet", "--kind corrections")
    term = {"name": "laptop", "kind": "feature", "weight": 10, "range": 1.0, "path": "gone"}
    for name, broken, problem in (("gone", term, "gone does not exist"), ("nan", {**term, "weight": math.nan}, "nan")):
        bad = tmp_path / f"{name}.json"
        record = {"stage": "reward-init", "ferlctl_version": "0.1.0", "inputs": [], "parameters": {}}
        bad.write_text(
            json.dumps({"schema": "ferlctl.reward", "schema_version": 1, "terms": [broken], "provenance": record})
        )
        assert_user_error(run_cli("correct", bad, artefact, "-o", out), 1, f"{name}.json", problem)
    assert not out.exists()
