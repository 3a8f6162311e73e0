"""The FERL tuple set: the paper's count and labels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ferlctl.features.tuples import TraceSpec, build_tuples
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


def test_labels_are_bonuses_on_every_tuple_of_their_state() -> None:
    """A rated start/end enters as label - default in its trace's monotonic tuples and the cross-trace ones."""
    plain, rated = specs_of([3, 3])
    rated = TraceSpec(rated.rows, start_label=0.4, end_label=None)
    tuples = build_tuples([plain, rated], "increasing", repeat=1, weight=1.0)
    mono = slice(0, tuples.monotonic)
    first_of_rated = (tuples.a[mono] == rated.rows[0]).nonzero()[0]
    assert len(first_of_rated) == 2
    assert np.all(tuples.bonus_a[first_of_rated] == 0.4)
    assert np.count_nonzero(tuples.bonus_a[mono]) == 2
    assert not np.any(tuples.bonus_b[mono])
    starts = tuples.monotonic  # the start-start pair: the rated trace's start carries its bonus
    assert (tuples.a[starts], tuples.bonus_a[starts], tuples.bonus_b[starts]) == (rated.rows[0], 0.4, 0.0)
    assert tuples.labelled
    ends = TraceSpec(plain.rows, end_label=0.7)  # end 0.7 in an increasing set: 0.3 below the default 1
    end_tuples = build_tuples([ends, rated], "increasing", repeat=1, weight=1.0)
    assert np.allclose(end_tuples.bonus_b[:3][end_tuples.b[:3] == plain.rows[-1]], -0.3)


@pytest.mark.parametrize(("start", "end", "y"), [(0.6, 0.6, 0.5), (0.7, 0.2, 1.0), (0.1, 0.9, 0.0), (0.5, None, 0.0)])
def test_a_trace_rated_at_both_ends_takes_its_direction_from_them(start: float, end: float | None, y: float) -> None:
    (spec,) = specs_of([4])
    tuples = build_tuples([TraceSpec(spec.rows, start, end)], "increasing")
    assert np.all(tuples.y[: tuples.monotonic] == y)
