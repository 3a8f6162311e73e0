"""The FERL tuple set (paper Sec. "Learning a Feature Function"), as index arrays into one state matrix.

Monotonicity: every ordered pair (s_i, s_j), i < j, of a trace, labelled by the teaching direction.
Indistinguishability: across traces, start-start and end-end pairs labelled 0.5, repeated (data
augmentation, default 5x) and weighted (default 10x) as in the appendix "FERL Training Details".
|D| before augmentation = sum_i C(n_i + 1, 2) + 2 C(N, 2), n_i + 1 being trace i's state count.

Long recordings stay in bounded memory (all ordered pairs of a 30,000-state trace are 4.5e8 tuples):
when a set's monotonic pairs would exceed ``MAX_MONOTONIC``, every trace longer than m states is thinned
to m evenly spaced states (its first and last kept), m the largest that fits the bound; and with more
than 100 traces, each trace's start and end are compared with those of the next
``MAX_TRACE_PAIRS // N`` traces (at least one, cyclically) instead of every other trace. Both bound
the set at ~1e5 + 10 N tuples and only apply beyond what the paper's studies use (at most 45 states
and 20 traces); ``TupleSet.sampling`` records what was used (None: every pair).

Start/end labels (the person's ratings, in [0, 1]) enter as bonuses: a labelled state's output is
compared as phi(s) - (label - default) * range, in every tuple it takes part in (its trace's
monotonic tuples and the cross-trace ones), as the authors' reference code does. A trace rated at
both ends also takes its direction from its ratings: monotonic with equal end values means constant,
so a trace rated 6 -> 6 gives indistinguishable pairs (y = 0.5), and one rated 6 -> 4 in an
increasing data set runs downhill.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ferlctl.errors import FeatureError
from ferlctl.vocabulary import Order

if TYPE_CHECKING:
    from collections.abc import Sequence

    from ferlctl.features.options import LearnOptions


@dataclass(frozen=True)
class TraceSpec:
    """One training trace: its rows in the state matrix, in teaching order, and optional end labels."""

    rows: np.ndarray
    start_label: float | None = None
    end_label: float | None = None


@dataclass(frozen=True)
class TupleSet:
    """Tuples (a, b, y): P(phi(a) > phi(b)) = y; ``bonus_*``: label - default of labelled states, else 0."""

    a: np.ndarray
    b: np.ndarray
    y: np.ndarray
    weight: np.ndarray
    bonus_a: np.ndarray
    bonus_b: np.ndarray
    monotonic: int
    equivalence: int
    labelled: bool
    sampling: dict[str, int] | None = None  # what bounded the set (module docstring); None: every pair

    def __len__(self) -> int:
        return len(self.a)


def build_tuples(traces: list[TraceSpec], order: Order, *, repeat: int = 5, weight: float = 10.0) -> TupleSet:
    """All tuples of a trace set; ``repeat``/``weight`` apply to the indistinguishability tuples."""
    if not traces:
        msg = "no traces to learn from"
        raise FeatureError(msg)
    starts_default, ends_default = Order(order).labels  # when the teacher gave no label
    for label in (lab for t in traces for lab in (t.start_label, t.end_label)):
        if label is not None and not 0.0 <= label <= 1.0:
            msg = f"label {label} is outside [0, 1]"
            raise FeatureError(msg)
    start_bonus = np.array([0.0 if t.start_label is None else t.start_label - starts_default for t in traces])
    end_bonus = np.array([0.0 if t.end_label is None else t.end_label - ends_default for t in traces])
    for k, trace in enumerate(traces):
        if len(trace.rows) < 2:
            msg = f"trace {k} has {len(trace.rows)} state(s); a trace needs at least two"
            raise FeatureError(msg)
    keep = states_kept([len(t.rows) for t in traces])
    firsts, seconds, first_bonus, second_bonus, mono_y = [], [], [], [], []
    for k, trace in enumerate(traces):
        rows = (
            trace.rows
            if len(trace.rows) <= keep
            else trace.rows[np.linspace(0, len(trace.rows) - 1, keep).round().astype(np.int64)]
        )
        i, j = np.triu_indices(len(rows), 1)
        firsts.append(rows[i])
        seconds.append(rows[j])
        first_bonus.append(np.where(i == 0, start_bonus[k], 0.0))
        second_bonus.append(np.where(j == len(rows) - 1, end_bonus[k], 0.0))
        mono_y.append(np.full(len(i), _direction(trace, starts_default)))
    mono_a, mono_b = np.concatenate(firsts), np.concatenate(seconds)
    start_rows = np.array([t.rows[0] for t in traces])
    end_rows = np.array([t.rows[-1] for t in traces])
    first, second = trace_pairs(len(traces))
    eq_a = np.tile(np.concatenate([start_rows[second], end_rows[second]]), repeat)
    eq_b = np.tile(np.concatenate([start_rows[first], end_rows[first]]), repeat)
    eq_bonus_a = np.tile(np.concatenate([start_bonus[second], end_bonus[second]]), repeat)
    eq_bonus_b = np.tile(np.concatenate([start_bonus[first], end_bonus[first]]), repeat)
    n_mono, n_eq = len(mono_a), len(eq_a)
    labelled = bool(np.any(start_bonus != 0) or np.any(end_bonus != 0))
    return TupleSet(
        a=np.concatenate([mono_a, eq_a]).astype(np.int64),
        b=np.concatenate([mono_b, eq_b]).astype(np.int64),
        y=np.concatenate([*mono_y, np.full(n_eq, 0.5)]),
        weight=np.concatenate([np.ones(n_mono), np.full(n_eq, weight)]),
        bonus_a=np.concatenate([*first_bonus, eq_bonus_a]),
        bonus_b=np.concatenate([*second_bonus, eq_bonus_b]),
        monotonic=n_mono,
        equivalence=n_eq,
        labelled=labelled,
        sampling=_sampling(traces, keep, len(first)),
    )


#: Most monotonic tuples of one set before long traces are thinned (module docstring).
MAX_MONOTONIC = 100_000
#: Most pairs of traces whose starts (and ends) are all compared: C(100, 2).
MAX_TRACE_PAIRS = 4_950


def states_kept(lengths: Sequence[int]) -> int:
    """The most states a trace keeps: the largest m (at least 2) whose pairs over all traces fit the bound."""
    longest = max(lengths)
    counts = np.asarray(lengths, np.int64)

    def pairs(m: int) -> int:
        kept = np.minimum(counts, m)
        return int((kept * (kept - 1) // 2).sum())

    if pairs(longest) <= MAX_MONOTONIC:
        return longest
    low, high = 2, longest  # pairs(low) fits or low is the floor; pairs(high) does not fit
    while high - low > 1:
        mid = (low + high) // 2
        low, high = (mid, high) if pairs(mid) <= MAX_MONOTONIC else (low, mid)
    return low


def trace_pairs(count: int) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (first < second) of traces whose starts and ends are compared: all of them up to 100 traces,
    beyond that each with its next ``MAX_TRACE_PAIRS // count`` (at least 1), cyclically."""
    if count * (count - 1) // 2 <= MAX_TRACE_PAIRS:
        first, second = np.triu_indices(count, 1)
        return first, second
    ahead = max(1, MAX_TRACE_PAIRS // count)
    k = np.repeat(np.arange(count), ahead)
    other = (k + np.tile(np.arange(1, ahead + 1), count)) % count
    return np.minimum(k, other), np.maximum(k, other)


def _sampling(traces: list[TraceSpec], keep: int, pairs: int) -> dict[str, int] | None:
    """What bounded the set, for feature.json: states kept per trace and trace pairs compared; None: all."""
    longest, count = max(len(t.rows) for t in traces), len(traces)
    if keep >= longest and pairs == count * (count - 1) // 2:
        return None
    return {"states_per_trace": keep, "longest_trace": longest, "trace_pairs": pairs, "traces": count}


def _direction(trace: TraceSpec, unrated: float) -> float:
    """y of the pairs (s_i, s_j), i < j, of a trace: is s_i the higher one? From its ratings when it has both."""
    if trace.start_label is None or trace.end_label is None:
        return unrated
    if trace.start_label == trace.end_label:
        return 0.5
    return 1.0 if trace.start_label > trace.end_label else 0.0


def learning_tuples(traces: list[TraceSpec], order: Order, options: LearnOptions) -> TupleSet:
    """:func:`build_tuples` with the augmentation and weight that ``options`` ask for."""
    return build_tuples(traces, order, repeat=options.repeat, weight=options.equivalence_weight)
