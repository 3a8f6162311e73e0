"""Compute settings: how many worker processes and torch threads an ensemble's training gets."""

from __future__ import annotations

import pytest

from ferlctl import runtime
from ferlctl.errors import UsageError


def test_ensembles_get_one_single_threaded_worker_per_core(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(runtime, "cores", lambda: 2)
    monkeypatch.setattr(runtime, "CAN_FORK", True)
    assert runtime.ensemble_compute(None, None, 10) == (2, 1)
    assert runtime.ensemble_compute(None, None, 3) == (1, 1)  # small ensembles stay in one process
    assert runtime.ensemble_compute(1, None, 10) == (1, 1)  # a thread count alone: one process, as under make -jN
    assert runtime.ensemble_compute(2, None, 10) == (1, 2)
    assert runtime.ensemble_compute(None, 3, 10) == (3, 1)
    with pytest.raises(UsageError, match="`jobs` or `threads`"):
        runtime.ensemble_compute(2, 2, 10)
    monkeypatch.setattr(runtime, "CAN_FORK", False)
    assert runtime.ensemble_compute(None, None, 10) == (1, 2)  # no fork: the old default, two threads


def test_worker_counts_are_checked() -> None:
    with pytest.raises(UsageError, match="choose between 1 and"):
        runtime.set_workers(0)
    assert runtime.set_workers(1) == 1
