"""The reward-from-demonstrations commands as a user runs them, on simulated task-1 demonstrations."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ferlctl.reward import read_reward
from tests.cli.conftest import SCENE
from tests.conftest import assert_user_error, run_cli


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("demos")
    assert run_cli("simulate", "demos", "--task", "1", "--scene", SCENE, "-n", "3", "-o", tmp / "d.mcap").code == 0
    assert run_cli("ingest", tmp / "d.mcap", "--kind", "demos", "-o", tmp / "d.parquet").code == 0
    return tmp / "d.parquet"


@pytest.mark.slow
def test_irl_learn_reward_and_their_metrics(demos: Path, tmp_path: Path) -> None:
    short = ("--scene", SCENE, "--iterations", "2")
    irl = run_cli("irl", demos, "--known", "table", *short, "-o", tmp_path / "irl")
    assert irl.code == 0, irl.stderr
    assert (tmp_path / "irl" / "REWARD.json").is_file()
    again = run_cli("irl", demos, "--known", "table", *short, "-o", tmp_path / "irl")
    assert again.code == 0, again.stderr
    assert "replaced the existing reward" in again.stderr
    seeds = run_cli("irl", demos, "--known", "table", *short, "--demos", "2", "--seeds", "0-2", "-o", tmp_path / "irls")
    assert seeds.code == 0, seeds.stderr
    members = sorted(p.name for p in (tmp_path / "irls").iterdir())
    assert members == ["seed-0", "seed-1", "seed-2"]
    for written in [tmp_path / "irl" / "REWARD.json", *(tmp_path / "irls").glob("seed-*/REWARD.json")]:
        assert ".tmp" not in written.read_text(), written  # it names where it is, never the staging folder
    weights = run_cli(
        "learn-reward", demos, "--feature", "table", "--feature", "laptop", *short, "-o", tmp_path / "w.json"
    )
    assert weights.code == 0, weights.stderr
    assert set(read_reward(tmp_path / "w.json").weights()) == {"table", "laptop"}
    truth, tests, pairs = tmp_path / "truth.json", tmp_path / "t.parquet", tmp_path / "p.parquet"
    assert (
        run_cli("reward", "init", "--term", "coffee=0", "--term", "table=10", "--term", "laptop=10", "-o", truth).code
        == 0
    )
    assert run_cli("testset", "--scene", SCENE, "-n", "300", "-o", tests).code == 0
    assert run_cli("pairs", "-n", "3", "-o", pairs).code == 0
    given = ("--gt-reward", truth, "--testset", tests, "--pairs", pairs, "--scene", SCENE)
    scored = run_cli(
        "evaluate-reward",
        tmp_path / "irl",
        tmp_path / "irls",
        tmp_path / "w.json",
        truth,
        *given,
        "--behaviour",
        "all",
        "-o",
        tmp_path / "r",
    )
    assert scored.code == 0, scored.stderr
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    (own,) = [r for r in report["rewards"] if r["path"] == str(truth)]
    assert own["reward_mse"] == pytest.approx(0.0, abs=1e-12)
    assert own["method"] == "hand-written"
    assert all(0.0 <= r["reward_mse"] <= 1.0 for r in report["rewards"])
    irl_runs = [r for r in report["rewards"] if r["method"] == "ME-IRL"]
    assert sorted((r["amount"], r["seed"]) for r in irl_runs) == [(2, 0), (2, 1), (2, 2), (3, 0)]
    assert report["methods"]["ME-IRL"]["mse"]["2"]["n"] == 3
    assert all(r["behaviour"]["pairs"] == 3 for r in report["rewards"])
    assert 'id="maps"' in (tmp_path / "r" / "report.html").read_text()


@pytest.mark.slow
def test_demonstration_commands_refuse_bad_input(demos: Path, tmp_path: Path) -> None:
    out = tmp_path / "x"
    assert_user_error(run_cli("irl", demos, "--scene", SCENE, "--demos", "9", "-o", out), 2, "--demos 9", "holds 3")
    strata = tmp_path / "strata.csv"
    strata.write_text("demo,group\n0,known\n1,both\n")
    assert_user_error(
        run_cli("irl", demos, "--scene", SCENE, "--demos", "2", "--strata", strata, "-o", out), 2, "no group for"
    )
    traces = tmp_path / "traces.parquet"
    assert run_cli("simulate", "traces", "--gt", "table", "-n", "2", "-o", tmp_path / "s.mcap").code == 0
    assert run_cli("ingest", tmp_path / "s.mcap", "-o", traces).code == 0
    assert_user_error(run_cli("irl", traces, "--scene", SCENE, "-o", out), 1, "not task demonstrations")
    assert_user_error(run_cli("simulate", "demos", "--task", "7", "-o", out), 2, "--task 7")
    assert not out.exists()
