"""ferlctl reward init/show, pairs and plan as a user runs them; the replay recording reads back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ferlctl.planning import read_trajectories
from tests.cli.conftest import SCENE
from tests.conftest import assert_user_error, run_cli


def test_reward_pairs_plan_and_replay(tmp_path: Path) -> None:
    reward, pairs, plans, replay = (tmp_path / n for n in ("r.json", "p.parquet", "t.parquet", "plan.mcap"))
    made = run_cli("reward", "init", "--term", "coffee=0", "--term", "table=10", "--term", "laptop=10", "-o", reward)
    assert made.code == 0, made.stderr
    shown = run_cli("reward", "show", reward)
    assert "laptop" in shown.stdout
    assert "0.3" in shown.stdout
    assert run_cli("pairs", "-n", "4", "--seed", "2", "-o", pairs).code == 0
    result = run_cli("plan", reward, "--scene", SCENE, "--pairs", pairs, "-o", plans, "--recording", replay)
    assert result.code == 0, result.stderr
    assert "better than the straight line on 4" in result.stdout
    planned = read_trajectories(plans)
    assert planned.waypoints.shape == (4, 41, 7)
    assert (planned.violation <= 0).all()
    traces = tmp_path / "replay.parquet"
    assert run_cli("ingest", replay, "--kind", "demos", "--trim", "0", "-o", traces).code == 0
    table = pq.read_table(traces).to_pandas()
    for k in range(4):
        rows = table[table["trace"] == k][planned.joints].to_numpy()
        assert np.array_equal(rows, planned.waypoints[k])


@pytest.mark.slow
def test_reward_and_plan_bad_input(tmp_path: Path) -> None:
    out = tmp_path / "x"
    assert_user_error(run_cli("reward", "init", "--term", "table=x", "-o", out), 2, "--term table=x")
    assert_user_error(run_cli("reward", "init", "--term", "table=inf", "-o", out), 2, "not finite")
    assert_user_error(run_cli("reward", "init", "--term", str(tmp_path / "gone") + "=1", "-o", out), 2, "gone")
    reward = tmp_path / "r.json"
    assert run_cli("reward", "init", "--term", "laptop=10", "-o", reward).code == 0
    assert_user_error(run_cli("plan", reward, "--start", "1,2,3", "--goal", "1,2,3", "-o", out), 1, "7")
    assert_user_error(run_cli("plan", reward, "-o", out), 2, "--pairs")
    q = ",".join(["0.5"] * 7)
    assert_user_error(run_cli("plan", reward, "--start", q, "--goal", q, "-o", out), 1, "laptop")
    assert_user_error(run_cli("plan", reward, "--start", "1,2,x", "--goal", q, "-o", out), 2, "--start 1,2,x")
    low = "1.228,6.106,4.217,3.338,5.285,3.057,2.99"  # the end effector half a metre below the table
    assert_user_error(run_cli("plan", reward, "--start", low, "--goal", q, "-o", out), 1, "starts row 0", "below")
    assert not out.exists()
