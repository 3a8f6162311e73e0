"""Odd arguments and values: a one-line error with the flag named, never a traceback or a silent oddity."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from tests.conftest import assert_user_error, run_cli

LEARN = ("--subspace", "positions", "--epochs", "1")


@pytest.mark.parametrize(
    ("extra", "fragments"),
    [
        (("--trace-ids", "0,0"), ("--trace-ids 0,0", "once")),
        (("--traces", "1", "--trace-ids", "0"), ("--traces 1", "not both")),
        (("--traces", "0"), ("--traces 0", "between 1 and")),
        (("--lr", "nan"), ("--lr nan", "positive")),
        (("--equivalence-repeat", "-1"), ("--equivalence-repeat -1",)),
        (("--selection-epochs", "0"), ("--selection-epochs 0",)),
        (("--seeds", "5-2"), ("--seeds 5-2", "backwards")),
    ],
)
def test_learn_feature_values(
    chain: dict[str, Path], tmp_path: Path, extra: tuple[str, ...], fragments: tuple[str, ...]
) -> None:
    result = run_cli("learn-feature", chain["states"], *LEARN, *extra, "-o", tmp_path / "f")
    assert_user_error(result, 2, *fragments)
    assert not (tmp_path / "f").exists()


@pytest.mark.slow
def test_wrong_artefacts_where_others_are_expected(chain: dict[str, Path], tmp_path: Path) -> None:
    assert_user_error(run_cli("states", chain["states"], "-o", tmp_path / "s"), 1, "states artefact, not traces")
    assert_user_error(run_cli("learn-feature", chain["traces"], *LEARN, "-o", tmp_path / "f"), 1, "states")
    assert_user_error(run_cli("show", chain["states"]), 1, "not a feature directory")
    assert_user_error(
        run_cli("evaluate", chain["states"], "--gt", "table", "--testset", chain["states"], "-o", tmp_path / "r"), 1
    )
    twice = run_cli(
        "evaluate",
        chain["ensemble"],
        chain["ensemble"] / "seed-0",
        "--gt",
        "table",
        "--testset",
        chain["states"],
        "-o",
        tmp_path / "r",
    )
    assert_user_error(twice, 1, "named twice")
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_empty_and_odd_states(chain: dict[str, Path], tmp_path: Path) -> None:
    table = pq.read_table(chain["states"])
    empty = tmp_path / "empty.parquet"
    pq.write_table(table.slice(0, 0), empty)
    for command in (
        ("learn-feature", empty, *LEARN),
        ("select-subspace", empty),
        ("apply", chain["ensemble"] / "seed-0", empty),
    ):
        # the rows were cut, the metadata kept: its counts say so
        assert_user_error(run_cli(*command, "-o", tmp_path / "out"), 1, "state_count: expected 0 (the rows), got 79")
        assert not (tmp_path / "out").exists()
    column = "j2s7s300_link_1.x"
    texts = table.set_column(table.column_names.index(column), column, pa.array(["a"] * table.num_rows))
    odd = tmp_path / "odd.parquet"
    pq.write_table(texts, odd)
    assert_user_error(
        run_cli("apply", chain["ensemble"] / "seed-0", odd, "-o", tmp_path / "v"), 1, column, 'got "string"'
    )
    assert not (tmp_path / "v").exists()


@pytest.mark.parametrize("gt", ["os:getcwd", ":", "no.such.module:f"])
def test_ground_truths_that_are_not(chain: dict[str, Path], tmp_path: Path, gt: str) -> None:
    result = run_cli("evaluate", chain["ensemble"], "--gt", gt, "--testset", chain["states"], "-o", tmp_path / "r")
    assert_user_error(result, 2, "--gt")
    assert not (tmp_path / "r").exists()


def test_ingest_values(chain: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "t.parquet"
    assert_user_error(run_cli("ingest", chain["bag"], "--joints", "a,a", "-o", out), 2, "--joints a,a", "once")
    assert_user_error(
        run_cli("ingest", chain["bag"], "--kind", "demos", "--order", "increasing", "-o", out), 2, "--order"
    )
    assert not out.exists()


def test_a_robot_without_scene_objects_gets_states_without_object_columns(
    chain: dict[str, Path], tmp_path: Path
) -> None:
    traces, states = tmp_path / "t.parquet", tmp_path / "s.parquet"
    assert run_cli("ingest", chain["bag"], "-o", traces).code == 0
    result = run_cli("states", traces, "-o", states)
    assert result.code == 0, result.stderr
    columns = pq.read_table(states).column_names
    assert len(columns) == 2 + 7 + 7 * 12


def test_default_in_a_candidate_list_stands_for_the_defaults() -> None:
    from ferlctl.cli.options import parse_candidates
    from ferlctl.features.options import DEFAULT_CANDIDATES

    assert parse_candidates("") == DEFAULT_CANDIDATES
    assert parse_candidates("default, ee_distances") == (*DEFAULT_CANDIDATES, ("ee_distances",))
    assert parse_candidates("ee_z+ee_distances,default,ee_xy") == (("ee_z", "ee_distances"), *DEFAULT_CANDIDATES)
