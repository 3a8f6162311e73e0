"""Test sets: seeded, uniform, optionally above the table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from tests.conftest import run_cli
from tests.evaluate.helpers import SCENE


def test_testset_is_seeded_uniform_and_can_stay_above_the_table(tmp_path: Path) -> None:
    a, b, up = tmp_path / "a.parquet", tmp_path / "b.parquet", tmp_path / "up.parquet"
    for path, extra in ((a, []), (b, []), (up, ["--above-table"])):
        assert run_cli("testset", "--scene", SCENE, "-n", "500", "--seed", "3", *extra, "-o", path).code == 0
    ta, tb = pq.read_table(a).to_pandas(), pq.read_table(b).to_pandas()
    assert ta.equals(tb)
    angles = ta[[f"j2s7s300_joint_{i}" for i in range(1, 8)]].to_numpy()
    assert angles.min() >= 0
    assert angles.max() < 2 * np.pi
    assert (ta["j2s7s300_link_7.z"] < 0).any()
    assert len(pq.read_table(up)) == 500
    assert (pq.read_table(up).column("j2s7s300_link_7.z").to_numpy() > 0).all()
    assert (ta["laptop.x"] == -0.8).all()
