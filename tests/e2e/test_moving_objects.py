"""The paper's "test laptop location": 10 simulated traces, the laptop moved in every one, tested where none had it.

The teacher guides the hand (``--moves task``); learn-feature runs with its defaults, so automatic subspace
selection has to find the laptop-relative candidate among the default ones.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import ROOT, run_cli

MOVING = ROOT / "examples" / "scenes" / "moving_laptop.yaml"
UNSEEN = ROOT / "examples" / "scenes" / "laptop.yaml"  # the laptop at the paper's position: no trace used it


def _teach(tmp: Path, seed: int) -> Path:
    """Simulate, ingest and turn into states 10 traces whose laptop moves (as a lab's recording would)."""
    sim, traces, states = tmp / f"{seed}.mcap", tmp / f"{seed}.traces", tmp / f"{seed}.states"
    taught = run_cli(
        "simulate",
        "traces",
        "--gt",
        "laptop",
        "--scene",
        MOVING,
        "-n",
        10,
        "--moves",
        "task",
        "--seed",
        seed,
        "-o",
        sim,
    )
    assert taught.code == 0, taught.stderr
    assert run_cli("ingest", sim, "-o", traces).code == 0
    assert run_cli("states", traces, "-o", states).code == 0
    return states


@pytest.mark.slow
def test_a_relative_laptop_feature_generalises_to_an_unseen_laptop_position(tmp_path: Path) -> None:
    testset = tmp_path / "test.parquet"
    assert run_cli("testset", "--scene", UNSEEN, "-o", testset).code == 0
    features = []
    for seed in (0, 1, 2):
        states = _teach(tmp_path, seed)
        laptops = {tuple(t["objects"]["laptop"]) for t in json.loads(_meta(states))}
        assert len(laptops) == 10  # the laptop stood somewhere else in every trace
        feature = tmp_path / f"f{seed}"
        learned = run_cli("learn-feature", states, "--seeds", seed, "-o", feature)  # automatic subspace selection
        assert learned.code == 0, learned.stderr
        subspace = json.loads((feature / "feature.json").read_text())["subspace"]
        assert subspace["mode"] == "auto"
        # a candidate that moves with the laptop wins: the EE relative to it, or its distance to it
        assert subspace["groups"] in (["ee_relative:laptop"], ["ee_xy", "ee_distances"])
        features.append(feature)
    report = tmp_path / "report"
    result = run_cli("evaluate", *features, "--gt", "laptop", "--testset", testset, "-o", report)
    assert result.code == 0, result.stderr
    assert "balanced MSE" in result.stdout
    group = json.loads((report / "report.json").read_text())["groups"]["10"]["all"]
    assert group["mse"]["mean"] < group["mse_zero"]["mean"]
    assert group["mse_balanced"]["mean"] <= 0.5 * group["mse_balanced_zero"]["mean"]
    assert "balanced MSE" in (report / "report.html").read_text()


def _meta(states: Path) -> bytes:
    import pyarrow.parquet as pq

    metadata = pq.read_schema(states).metadata
    assert metadata is not None
    return metadata[b"ferlctl.traces"]
