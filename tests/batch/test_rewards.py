"""make paper-rewards' task targets (experiments/rewards.mk) on the shared task-1 demonstrations: the
comparison runs end to end, a rerun does nothing, and an IRL parameter rebuilds only ME-IRL and the report."""

from __future__ import annotations

import json

import pytest

from .helpers import DATA, ferl_commands, make

pytestmark = [pytest.mark.slow, pytest.mark.shared]


@pytest.mark.skipif(not (DATA / "mcap" / "tablelaptop_case1.mcap").is_file(), reason="needs ../shared/data/ferl")
def test_reward_comparison_is_incremental(tmp_path):
    runs = tmp_path / "runs"
    base = [
        "-f",
        "experiments/paper.mk",
        "task1",
        f"RUNS={runs}",
        f"DATA={DATA}",
        "STUDIES=laptop",
        "TRACES=2",
        "SEEDS=0-1",
        "EPOCHS=3",
        "SUBSPACE=positions",
        "REWARD_N=2",
        "REWARD_SEEDS=0-1",
        "REWARD_TESTSET_N=300",
        "REWARD_PAIRS=2",
    ]
    first = ferl_commands(make(*base, "IRL_ITERATIONS=1"))
    assert [c for c in first if c.startswith("irl ")] == ["irl irl/demos-2"]
    assert sum(c.startswith("reward ") for c in first) == 3  # two FERL rewards and the truth
    report = json.loads((runs / "rewards" / "task1" / "report" / "report.json").read_text())
    kinds = sorted((r["method"], r["amount"], r["seed"]) for r in report["rewards"])
    assert kinds == [("FERL", 2, 0), ("FERL", 2, 1), ("ME-IRL", 2, 0), ("ME-IRL", 2, 1)]
    assert {"H4_reward_mse", "H5_standard_error"} <= set(report["hypotheses"])
    assert all(r["behaviour"]["pairs"] == 2 for r in report["rewards"])

    again = make(*base, "IRL_ITERATIONS=1")
    assert "Nothing to be done" in again
    assert not ferl_commands(again)
    assert ferl_commands(make(*base, "IRL_ITERATIONS=2")) == ["irl irl/demos-2", "evaluate-reward task1/report"]
