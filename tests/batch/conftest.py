"""Batch (make / Slurm) tests: slow, so skipped unless asked for.

Run them with `pytest -m slow tests/batch` or FERLCTL_SLOW_TESTS=1.
"""

from __future__ import annotations

import os

import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: takes tens of seconds (run with -m slow or FERLCTL_SLOW_TESTS=1)")
    config.addinivalue_line("markers", "slurm: brings up a one-node Slurm cluster (root, apt)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if os.environ.get("FERLCTL_SLOW_TESTS") or "slow" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="slow: run with -m slow or FERLCTL_SLOW_TESTS=1")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
