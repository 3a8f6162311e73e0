"""Long recordings: learn-feature stays in bounded memory and says how it bounded the tuples (tuples.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import TYPE_CHECKING

import numpy as np
import pytest

from ferlctl.features.tuples import MAX_MONOTONIC, MAX_TRACE_PAIRS, build_tuples, states_kept, trace_pairs
from tests.features.helpers import line_states, specs_of

if TYPE_CHECKING:
    from pathlib import Path

LIMIT_KB = 4 * 1024 * 1024  # 4 GB


def _peak_kb(*args: object) -> tuple[int, subprocess.CompletedProcess[str]]:
    """Run ferlctl in a fresh wrapper process; the peak RSS (kB) of its only child, ferlctl."""
    wrapper = (
        "import resource, subprocess, sys\n"
        "done = subprocess.run([sys.executable, '-m', 'ferlctl', *sys.argv[1:]], capture_output=True, text=True)\n"
        "sys.stderr.write(done.stderr)\n"
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
        "sys.exit(done.returncode)\n"
    )
    done = subprocess.run([sys.executable, "-c", wrapper, *map(str, args)], capture_output=True, text=True, check=False)
    return int(done.stdout.split()[-1]), done


def test_small_sets_keep_every_pair() -> None:
    tuples = build_tuples(specs_of([45, 30, 20]), "increasing")
    assert tuples.sampling is None
    assert tuples.monotonic == 45 * 44 // 2 + 30 * 29 // 2 + 20 * 19 // 2


def test_a_long_trace_is_thinned_to_the_bound_keeping_its_ends() -> None:
    tuples = build_tuples(specs_of([30_000, 10]), "increasing")
    assert tuples.sampling is not None
    keep = tuples.sampling["states_per_trace"]
    assert keep * (keep - 1) // 2 + 45 <= MAX_MONOTONIC < (keep + 1) * keep // 2 + 45
    assert tuples.monotonic == keep * (keep - 1) // 2 + 45
    long_pairs = tuples.a[: keep * (keep - 1) // 2], tuples.b[: keep * (keep - 1) // 2]
    assert long_pairs[0].min() == 0
    assert long_pairs[1].max() == 29_999
    assert states_kept([2] * 200_000) == 2  # one pair per trace is the floor


def test_many_traces_compare_ends_with_their_next_ones() -> None:
    first, second = trace_pairs(100)
    assert len(first) == MAX_TRACE_PAIRS
    first, second = trace_pairs(10_000)
    assert len(first) == 10_000
    assert (first < second).all()
    assert np.bincount(np.concatenate([first, second]), minlength=10_000).min() == 2  # every trace, twice


@pytest.mark.slow
@pytest.mark.parametrize(
    "traces",
    [[np.linspace(0.0, 1.0, 30_000)], [np.array([0.0, 1.0]) + 1e-6 * k for k in range(100_000)]],
    ids=["one trace of 30000 states", "1e5 traces"],
)
def test_long_recordings_learn_under_4_gb(tmp_path: Path, traces: list[np.ndarray]) -> None:
    """A memory bound, not a timing one: the peak RSS of the learn-feature process."""
    states = line_states(tmp_path, traces, [(None, None)] * len(traces))
    options = ("--subspace", "positions", "--epochs", "1", "--contradicting", "off")
    peak, done = _peak_kb("learn-feature", states, *options, "-o", tmp_path / "f")
    assert done.returncode == 0, done.stderr
    assert peak < LIMIT_KB, f"peak RSS {peak / 1024:.0f} MB"
    sampling = json.loads((tmp_path / "f" / "feature.json").read_text())["traces"]["tuples"]["sampling"]
    assert sampling["traces"] == len(traces)
