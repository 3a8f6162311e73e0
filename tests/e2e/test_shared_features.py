"""Feature learning on the real coffee traces: select, reuse, reproduce, and the authors' quality."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import torch

from ferlctl.features import load_feature
from tests.conftest import run_cli
from tests.features.helpers import quality


@pytest.mark.slow
def test_select_subspace_then_reuse_and_artefacts(coffee_states: Path, tmp_path: Path) -> None:
    sub = tmp_path / "sub.json"
    result = run_cli("select-subspace", coffee_states, "--traces", "8", "--seeds", "0-1", "-o", sub)
    assert result.code == 0, result.stderr
    doc = json.loads(sub.read_text())
    assert doc["choice"]["groups"] == ["ee_rotation"]  # coffee lives in the EE orientation
    assert {s["seed"] for s in doc["per_seed"]} == {0, 1}
    candidates = {"positions", "ee_rotation", "ee_position", "ee_xy", "ee_xy+ee_distances"}
    assert all(set(s["held_out_loss"]) == candidates for s in doc["per_seed"])
    assert doc["selection_folds"] == 2
    assert all(s["folds"] == 2 for s in doc["per_seed"])
    single = tmp_path / "single.json"
    assert run_cli("select-subspace", coffee_states, "--traces", "8", "--selection-folds", "1", "-o", single).code == 0
    paper = json.loads(single.read_text())
    assert paper["per_seed"][0]["folds"] == 1
    # the first fold is the paper's split: the same halves in both documents
    assert paper["per_seed"][0]["train_traces"] == doc["per_seed"][0]["train_traces"]
    assert paper["per_seed"][0]["held_out_loss"] != doc["per_seed"][0]["held_out_loss"]
    feature = tmp_path / "feat"
    learned = run_cli(
        "learn-feature",
        coffee_states,
        "--subspace-from",
        sub,
        "--traces",
        "3",
        "--epochs",
        "5",
        "--seeds",
        "2,3",
        "-o",
        feature,
    )
    assert learned.code == 0, learned.stderr
    for seed in (2, 3):
        document = json.loads((feature / f"seed-{seed}" / "feature.json").read_text())
        assert document["subspace"]["mode"] == "from-file"
        assert len(document["subspace"]["columns"]) == 9
        assert len(document["loss_curve"]) == 5
        assert len(document["traces"]["ids"]) == 3
        assert document["training"]["threads"] == 1
        assert document["provenance"]["inputs"][0]["sha256"]
    shown = run_cli("show", feature / "seed-2")
    assert shown.code == 0
    assert "ee_rotation" in shown.stdout
    values = tmp_path / "v.parquet"
    applied = run_cli("apply", feature / "seed-2", coffee_states, "-o", values)
    assert applied.code == 0, applied.stderr
    v = pq.read_table(values).column("value").to_numpy()
    assert v.min() >= 0.0
    assert v.max() <= 1.0
    # the module is differentiable: the gradient flows back to the raw state
    loaded = load_feature(feature / "seed-2")
    x = torch.rand(4, 9, requires_grad=True)
    loaded.module(x).sum().backward()
    assert x.grad is not None
    assert torch.any(x.grad != 0)


def test_same_command_same_weights(coffee_states: Path, tmp_path: Path) -> None:
    for name in ("a", "b"):
        assert (
            run_cli(
                "learn-feature",
                coffee_states,
                "--subspace",
                "ee_rotation",
                "--traces",
                "4",
                "--epochs",
                "4",
                "--seeds",
                "7",
                "-o",
                tmp_path / name,
            ).code
            == 0
        )
    assert (tmp_path / "a" / "weights.safetensors").read_bytes() == (
        tmp_path / "b" / "weights.safetensors"
    ).read_bytes()


@pytest.mark.slow
def test_quality_matches_the_authors_on_real_traces(coffee_states: Path) -> None:
    """Authors' code at 10 traces, 3 seeds: coffee 0.052 (laptop 0.006 checked in the bench)."""
    assert quality(coffee_states, "coffee", None, (0, 1, 2)) < 0.08
