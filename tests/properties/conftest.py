"""The session's valid artefacts (shared by the xdist workers) and the chosen Hypothesis profile."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings

from tests.properties.chain import Chain
from tests.properties.profiles import PROFILE

settings.load_profile(PROFILE)


@pytest.fixture(scope="session")
def chain(tmp_path_factory: pytest.TempPathFactory, worker_id: str) -> Chain:
    """Valid artefacts of every kind, each made once per session on first use."""
    base = tmp_path_factory.getbasetemp()
    shared = base.parent if worker_id != "master" else base
    return Chain(Path(shared) / "property-chain")


@pytest.fixture(scope="session")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Where each example's work folder goes."""
    return tmp_path_factory.mktemp("examples")
