"""The simulated table pipeline (one recording, a 3-seed ensemble, evaluated once per module) the report tests read."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import run_cli
from tests.evaluate.helpers import SCENE, pipeline


@pytest.fixture(scope="module")
def table_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path], Path]:
    tmp = tmp_path_factory.mktemp("table")
    testset = tmp / "test.parquet"
    assert run_cli("testset", "--scene", SCENE, "--above-table", "-n", "10000", "-o", testset).code == 0
    ensemble = pipeline(tmp, "table", 0, [], seeds="0-2")
    features = sorted(ensemble.glob("seed-*"))
    report = tmp / "report"
    result = run_cli("evaluate", *features, "--gt", "table", "--testset", testset, "-o", report)
    assert result.code == 0, result.stderr
    assert "report.html" in result.stdout
    return report, features, testset
