"""Compute settings: how many worker processes and torch threads an ensemble's training gets."""

from __future__ import annotations

import subprocess
import sys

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


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_freed_tensors_memory_is_reused_rather_than_faulted_in_again() -> None:
    # tensors of several sizes with overlapping lives, as in a planner's iteration: by default glibc maps and
    # unmaps them and every later iteration faults their pages in again (about 6,000 faults an iteration here)
    script = """
import resource, torch
from ferlctl.runtime import keep_freed_memory
assert keep_freed_memory()
def faults(count):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(count):
        small, large = torch.ones(1 << 20), torch.ones(3 << 20)
        del small
        middle = torch.ones(2 << 20)
        del large, middle
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
print(faults(10), faults(20))
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, timeout=120)
    first, later = (int(n) for n in done.stdout.split())
    assert first > 1000  # the memory is faulted in once
    assert later < first / 10  # and reused by the next 20 iterations
