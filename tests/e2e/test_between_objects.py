"""Between objects on the shared real traces: the feature is learned (issue 14).

With ratings from 10 traces on the default candidates (`ee_xy+ee_distances` among them); from 10, rated
or not, once the EE's distances alone (`ee_distances`) are among the candidates.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import ROOT, SHARED, run_cli

SCENE = ROOT / "examples" / "scenes" / "between_objects.yaml"


@pytest.fixture(scope="module")
def between(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The shared between-objects traces as states, the simulated rater's ratings, and a uniform test set."""
    recording = SHARED / "ros2" / "betweenobjects"
    if not recording.is_dir():
        pytest.skip("../shared/data/ferl is not present")
    work = tmp_path_factory.mktemp("between")
    paths = {
        name: work / f"{name}{suffix}"
        for name, suffix in (("traces", ".parquet"), ("states", ".parquet"), ("ratings", ".csv"), ("test", ".parquet"))
    }
    assert run_cli("ingest", recording, "--scene", SCENE, "-o", paths["traces"]).code == 0
    assert run_cli("states", paths["traces"], "-o", paths["states"]).code == 0
    assert run_cli("rate", paths["states"], "--gt", "between_objects", "-o", paths["ratings"]).code == 0
    assert run_cli("testset", "--scene", SCENE, "-o", paths["test"]).code == 0
    return paths


def _scores(between: dict[str, Path], feature: Path, traces: int) -> dict[str, dict[str, float]]:
    report = feature.parent / f"{feature.name}.report"
    evaluated = run_cli("evaluate", feature, "--gt", "between_objects", "--testset", between["test"], "-o", report)
    assert evaluated.code == 0, evaluated.stderr
    scores: dict[str, dict[str, float]] = json.loads((report / "report.json").read_text())["groups"][str(traces)]["all"]
    return scores


@pytest.mark.slow
def test_rated_between_objects_beats_predicting_zero(between: dict[str, Path], tmp_path: Path) -> None:
    """10 rated traces, seeds 0-2, default selection: measured 0.0033 raw MSE against 0.043 for 0
    (0.001, 0.002, 0.007; `ee_xy+ee_distances` for all three)."""
    feature = tmp_path / "feature"
    learned = run_cli(
        "learn-feature",
        between["states"],
        "--traces",
        "10",
        "--seeds",
        "0-2",
        "--ratings",
        between["ratings"],
        "-o",
        feature,
    )
    assert learned.code == 0, learned.stderr
    for seed in range(3):
        document = json.loads((feature / f"seed-{seed}" / "feature.json").read_text())
        assert document["traces"]["labelled"]
    scores = _scores(between, feature, 10)
    assert scores["mse"]["mean"] < 0.5 * scores["mse_zero"]["mean"]
    assert scores["mse_balanced"]["mean"] < 0.5 * scores["mse_balanced_zero"]["mean"]


@pytest.mark.slow
@pytest.mark.parametrize("rated", [True, False], ids=["rated", "unrated"])
def test_ten_traces_learn_it_through_the_distances_to_the_objects(
    between: dict[str, Path], tmp_path: Path, rated: bool
) -> None:
    """10 traces, seeds 0-2, `--candidates default,ee_distances`: measured 0.0008 rated and 0.019 unrated
    (predicting 0: 0.043); selection chose `ee_distances`, and `ee_xy+ee_distances` for seed 2 unrated (0.047)."""
    feature = tmp_path / "feature"
    ratings = ("--ratings", between["ratings"]) if rated else ()
    learned = run_cli(
        "learn-feature",
        between["states"],
        "--traces",
        "10",
        "--seeds",
        "0-2",
        "--candidates",
        "default,ee_distances",
        *ratings,
        "-o",
        feature,
    )
    assert learned.code == 0, learned.stderr
    chosen = [json.loads((feature / f"seed-{s}" / "feature.json").read_text())["subspace"]["groups"] for s in range(3)]
    assert all("ee_distances" in groups for groups in chosen)
    scores = _scores(between, feature, 10)
    assert scores["mse"]["mean"] < 0.5 * scores["mse_zero"]["mean"]
    assert scores["mse_balanced"]["mean"] < 0.5 * scores["mse_balanced_zero"]["mean"]
