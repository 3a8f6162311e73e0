"""ferlctl learn-feature on small inputs: one trace, bad inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from tests.conftest import assert_user_error, run_cli
from tests.features.helpers import line_states, phi_at


def test_a_single_trace_trains_and_selection_refuses_it(tmp_path: Path) -> None:
    states = line_states(tmp_path, [np.linspace(0, 1, 15)], [(None, None)])
    result = run_cli("learn-feature", states, "--subspace", "positions", "-o", tmp_path / "one")
    assert result.code == 0, result.stderr
    assert phi_at(tmp_path / "one", 0.9) > phi_at(tmp_path / "one", 0.1)
    refused = run_cli("learn-feature", states, "-o", tmp_path / "auto")
    assert_user_error(refused, 1, "needs at least two traces", "--subspace")
    assert not (tmp_path / "auto").exists()


def test_bad_inputs(tmp_path: Path) -> None:
    states = line_states(tmp_path, [np.linspace(0, 1, 6), np.linspace(0, 1, 6)], [(None, None), (None, None)])
    assert_user_error(run_cli("learn-feature", states, "--subspace", "elbows", "-o", tmp_path / "f"), 1, "elbows")
    assert_user_error(run_cli("learn-feature", states, "--traces", "9", "-o", tmp_path / "f"), 2, "--traces 9")
    table = pq.read_table(states)
    bad = table.set_column(table.column_names.index("ee.x"), "ee.x", pa.array(np.r_[np.nan, np.zeros(11)]))
    pq.write_table(bad.replace_schema_metadata(table.schema.metadata), tmp_path / "nan.parquet")
    assert_user_error(
        run_cli("learn-feature", tmp_path / "nan.parquet", "-o", tmp_path / "f"),
        1,
        "column ee.x: expected finite numbers",
    )
    labelled = line_states(tmp_path, [np.linspace(0, 1, 6), np.linspace(0, 1, 6)], [(1.5, None), (None, None)])
    assert_user_error(
        run_cli("learn-feature", labelled, "-o", tmp_path / "f"),
        1,
        "start_label: expected a number >= 0 and <= 1, got 1.5",
    )
    short = line_states(tmp_path, [np.linspace(0, 1, 6), np.array([0.3])], [(None, None), (None, None)])
    assert_user_error(run_cli("learn-feature", short, "-o", tmp_path / "f"), 1, "single state")
    no_cols = table.drop_columns(["ee.y"]).replace_schema_metadata(table.schema.metadata)
    pq.write_table(no_cols, tmp_path / "cols.parquet")
    assert_user_error(run_cli("learn-feature", tmp_path / "cols.parquet", "-o", tmp_path / "f"), 1, "ee.y")
    assert not (tmp_path / "f").exists()


def test_worker_processes_change_nothing_but_the_time(tmp_path: Path) -> None:
    """Four seeds in two forked workers equal the same seeds in one process (``--threads`` alone: no workers)."""
    from safetensors.numpy import load_file

    traces = [np.linspace(0, 1, 8) + 0.01 * k for k in range(4)]
    states = line_states(tmp_path, traces, [(None, None)] * 4)
    common = ("learn-feature", states, "--subspace", "positions", "--seeds", "0-3", "--epochs", "3")
    assert run_cli(*common, "--jobs", "2", "-o", tmp_path / "two").code == 0
    assert run_cli(*common, "--threads", "1", "-o", tmp_path / "one").code == 0
    for seed in range(4):
        two, one = (load_file(tmp_path / d / f"seed-{seed}" / "weights.safetensors") for d in ("two", "one"))
        assert two.keys() == one.keys()
        assert all(np.array_equal(two[k], one[k]) for k in two)


def test_members_on_the_same_traces_share_one_selected_subspace(tmp_path: Path) -> None:
    """Pooled over every member's split when the members share their traces; each its own with --traces."""
    import json

    traces = [np.linspace(0, 1, 8) + 0.02 * k for k in range(6)]
    states = line_states(tmp_path, traces, [(None, None)] * 6)
    common = ("learn-feature", states, "--seeds", "0-3", "--epochs", "2", "--contradicting", "off")
    shared = run_cli(*common, "-o", tmp_path / "shared")
    assert shared.code == 0, shared.stderr
    assert "share one subspace" in " ".join(shared.stderr.split())
    selections = [
        json.loads((tmp_path / "shared" / f"seed-{s}" / "feature.json").read_text())["subspace"]["selection"]
        for s in range(4)
    ]
    assert len({tuple(s["test_traces"]) for s in selections}) > 1  # every member splits its own way
    pooled = {n: float(np.mean([s["held_out_loss"][n] for s in selections])) for n in selections[0]["held_out_loss"]}
    assert all(s["ensemble_held_out_loss"] == pytest.approx(pooled) for s in selections)
    assert {s["chosen"] for s in selections} == {min(pooled, key=pooled.__getitem__)}
    subspace = tmp_path / "SUBSPACE.json"  # select-subspace alone makes the same choice
    assert run_cli("select-subspace", states, "--seeds", "0-3", "-o", subspace).code == 0
    assert json.loads(subspace.read_text())["choice"]["name"] == selections[0]["chosen"]
    apart = run_cli(*common, "--traces", "4", "-o", tmp_path / "apart")  # each member draws its own traces
    assert apart.code == 0, apart.stderr
    assert "share one subspace" not in " ".join(apart.stderr.split())
    document = json.loads((tmp_path / "apart" / "seed-0" / "feature.json").read_text())["subspace"]["selection"]
    assert "ensemble_held_out_loss" not in document
    assert document["chosen"] == min(document["held_out_loss"], key=document["held_out_loss"].__getitem__)
