"""Between objects on the shared real traces: with start/end ratings the feature is learned (issue 14)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import ROOT, SHARED, run_cli

SCENE = ROOT / "examples" / "scenes" / "between_objects.yaml"


@pytest.mark.slow
def test_rated_between_objects_beats_predicting_zero(tmp_path: Path) -> None:
    """20 rated traces, seeds 0-2, default selection: measured 0.0016 raw MSE against 0.043 for 0."""
    recording = SHARED / "ros2" / "betweenobjects"
    if not recording.is_dir():
        pytest.skip("../shared/data/ferl is not present")
    traces, states, ratings = tmp_path / "t.parquet", tmp_path / "s.parquet", tmp_path / "ratings.csv"
    assert run_cli("ingest", recording, "--scene", SCENE, "-o", traces).code == 0
    assert run_cli("states", traces, "-o", states).code == 0
    assert run_cli("rate", states, "--gt", "between_objects", "-o", ratings).code == 0
    assert run_cli("testset", "--scene", SCENE, "-o", tmp_path / "test.parquet").code == 0
    feature = tmp_path / "feature"
    learned = run_cli("learn-feature", states, "--traces", "20", "--seeds", "0-2", "--ratings", ratings, "-o", feature)
    assert learned.code == 0, learned.stderr
    for seed in range(3):
        document = json.loads((feature / f"seed-{seed}" / "feature.json").read_text())
        assert document["traces"]["labelled"]
    report = tmp_path / "report"
    evaluated = run_cli(
        "evaluate", feature, "--gt", "between_objects", "--testset", tmp_path / "test.parquet", "-o", report
    )
    assert evaluated.code == 0, evaluated.stderr
    scores = json.loads((report / "report.json").read_text())["groups"]["20"]["all"]
    assert scores["mse"]["mean"] < 0.5 * scores["mse_zero"]["mean"]
    assert scores["mse_balanced"]["mean"] < 0.5 * scores["mse_balanced_zero"]["mean"]
