"""Fixtures of the end-to-end tests: the real coffee traces as raw states, made once per module."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import ROOT, run_cli


@pytest.fixture(scope="module")
def coffee_states(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from tests.conftest import SHARED

    if not (SHARED / "ros2").is_dir():
        pytest.skip("../shared/data/ferl is not present")
    tmp = tmp_path_factory.mktemp("coffee")
    assert (
        run_cli(
            "ingest",
            SHARED / "ros2" / "coffee",
            "--scene",
            ROOT / "examples/scenes/laptop.yaml",
            "-o",
            tmp / "t.parquet",
        ).code
        == 0
    )
    assert run_cli("states", tmp / "t.parquet", "-o", tmp / "s.parquet").code == 0
    return tmp / "s.parquet"
