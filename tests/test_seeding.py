"""One seed, named streams: distinct, stable, and the documented derivations."""

from __future__ import annotations

import numpy as np

from ferlctl.seeding import Stream, baseline_seeds, rng


def test_streams_are_distinct_and_stable() -> None:
    draws = {s: rng(4, s).integers(0, 2**31, 8).tolist() for s in Stream}
    assert len({tuple(d) for d in draws.values()}) == len(Stream)
    assert draws[Stream.main] == np.random.default_rng(4).integers(0, 2**31, 8).tolist()
    assert draws[Stream.traces] == np.random.default_rng([4, 1]).integers(0, 2**31, 8).tolist()


def test_baseline_seeds_never_meet_member_seeds() -> None:
    assert baseline_seeds(0, 3) == [1_000_003, 1_000_004, 1_000_005]
    assert not set(baseline_seeds(7, 10)) & set(range(1_000_000))
