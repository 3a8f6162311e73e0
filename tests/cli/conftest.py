"""A small real chain (the embedded Kinova bag -> traces -> states -> a 2-seed ensemble) made once per module."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.conftest import ROOT, run_cli

BAG = ROOT / "examples" / "teaching_session.bag"
SCENE = ROOT / "examples" / "scenes" / "laptop.yaml"


@pytest.fixture(scope="package")
def chain(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A bag, its traces, states and a 2-seed ensemble (2 epochs), made once."""
    tmp = tmp_path_factory.mktemp("chain")
    paths = {"bag": tmp / "session.bag", "traces": tmp / "t.parquet", "states": tmp / "s.parquet"}
    shutil.copy(BAG, paths["bag"])
    assert run_cli("ingest", paths["bag"], "--scene", SCENE, "-o", paths["traces"]).code == 0
    assert run_cli("states", paths["traces"], "-o", paths["states"]).code == 0
    paths["ensemble"] = tmp / "ens"
    learn = ("--subspace", "positions", "--epochs", "2")
    assert run_cli("learn-feature", paths["states"], *learn, "--seeds", "0-1", "-o", paths["ensemble"]).code == 0
    return paths
