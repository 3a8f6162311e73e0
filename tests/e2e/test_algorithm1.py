"""Algorithm 1 end to end on task 1: a simulated push is unexplained, the real laptop traces teach the
feature, ``correct --expand`` adds it, and the updated reward's plans are better under the true reward."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ferlctl.planning import read_pairs
from ferlctl.planning.problem import PLAN
from ferlctl.reward import read_reward
from ferlctl.reward.cost import reward_planner
from ferlctl.scene import load_scene
from tests.conftest import ROOT, run_cli

SCENE = ROOT / "examples" / "scenes" / "laptop.yaml"


@pytest.mark.slow
def test_push_traces_learn_expand_and_plan_better(shared: Path, tmp_path: Path) -> None:
    pushes = tmp_path / "pushes"
    assert run_cli("simulate", "corrections", "--task", "1", "--scene", SCENE, "-n", "1", "-o", pushes).code == 0
    initial, truth, recording = pushes / "initial.json", pushes / "truth.json", pushes / "correction-0.mcap"
    correct = ("correct", initial, recording, "--scene", SCENE, "--truth", truth)
    asked = run_cli(*correct, "-o", tmp_path / "r.json")
    assert asked.code == 3, asked.stderr
    assert "--expand" in asked.stderr
    traces, states, feature = tmp_path / "t.parquet", tmp_path / "s.parquet", tmp_path / "laptop"
    assert run_cli("ingest", shared / "ros2" / "laptop", "--scene", SCENE, "-o", traces).code == 0
    assert run_cli("states", traces, "-o", states).code == 0
    assert run_cli("learn-feature", states, "--traces", "10", "--subspace", "positions", "-o", feature).code == 0
    updated = tmp_path / "updated.json"
    expanded = run_cli(*correct, "--expand", feature, "-o", updated)
    assert expanded.code == 0, expanded.stderr
    assert read_reward(updated).weights()["laptop"] > 0
    pairs = tmp_path / "pairs.parquet"
    assert run_cli("pairs", "-n", "100", "--seed", "4", "-o", pairs).code == 0
    chosen, objects = read_pairs(pairs), load_scene(SCENE).objects
    judge = reward_planner(read_reward(truth), objects)
    costs, laptop = {}, {}
    for name, path in (("initial", initial), ("updated", updated)):  # planned as `plan` plans, by default
        plans = reward_planner(read_reward(path), objects).plan(chosen.starts, chosen.goals, PLAN)
        scores = judge.score(plans.waypoints)
        costs[name], laptop[name] = scores.total, scores.costs[:, scores.names.index("laptop")]
    assert np.mean(laptop["updated"]) < 0.5 * np.mean(laptop["initial"])  # the plans keep away from the laptop
    assert np.mean(costs["updated"]) < np.mean(costs["initial"])
