"""The FERL tuple set: the paper's count and labels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ferlctl.features.tuples import build_tuples
from tests.features.helpers import specs_of


@pytest.mark.parametrize("lengths", [[5], [3, 4], [10, 2, 7, 4]])
def test_tuple_count_is_the_papers(lengths: list[int]) -> None:
    tuples = build_tuples(specs_of(lengths), "decreasing", repeat=1, weight=1.0)
    n_traces = len(lengths)
    expected = sum(math.comb(n, 2) for n in lengths) + 2 * math.comb(n_traces, 2)  # states = n_i + 1
    assert len(tuples) == expected
    augmented = build_tuples(specs_of(lengths), "decreasing")
    assert augmented.equivalence == 5 * 2 * math.comb(n_traces, 2)
    assert np.all(augmented.weight[augmented.monotonic :] == 10.0)
    assert np.all(augmented.y[augmented.monotonic :] == 0.5)


def test_tuple_labels_follow_the_teaching_direction() -> None:
    for order, y in (("decreasing", 1.0), ("increasing", 0.0)):
        tuples = build_tuples(specs_of([4]), order)
        assert np.all(tuples.y == y)
        assert np.all(tuples.a < tuples.b)  # (s_i, s_j) with i < j
