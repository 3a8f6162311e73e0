"""Traces that contradict the others, found without ratings: k-fold over a member's traces.

Every fold network trains on the other traces (all folds of all members in one stacked training)
and scores the traces it did not see. A trace taught low -> high claims that its start is as low
as the other starts, its end as high as the other ends, and its end above its start; the fold
network's Bradley-Terry probabilities (the model's own P(phi(a) > phi(b)) = sigmoid(phi(a) - phi(b)))
test the three claims:

- *starts high*: mean over the others' ends of P(start above that end) > 0.5;
- *ends low*: mean over the others' starts of P(end below that start) > 0.5;
- *runs the wrong way*: P(start above its own end) > 0.5.

For decreasing traces the same holds with phi negated. Ends that carry a label (a rating) are not
checked, and are no reference for the others. What learning then does with a flagged trace
(``Contradicting``): nothing but say so (warn), leave it out (drop), reverse it (flip), or give its
flagged ends the fold network's estimate as labels (relabel), as a person's rating would.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.errors import FeatureError
from ferlctl.features.network import forward_raw
from ferlctl.features.trainer import MemberData, TrainedMember, train_ensemble
from ferlctl.features.tuples import TraceSpec, learning_tuples
from ferlctl.progress import SILENT
from ferlctl.seeding import Stream, check_seeds, rng
from ferlctl.vocabulary import Contradicting, Order

if TYPE_CHECKING:
    from ferlctl.features.options import LearnOptions
    from ferlctl.progress import Progress

#: fewer traces than this are not checked: a fold needs at least two others to compare with
MIN_TRACES = 3


@dataclass(frozen=True)
class TraceCheck:
    """One trace as the fold network that did not see it scores it (None: that end is labelled)."""

    trace: int
    starts_high: float | None
    ends_low: float | None
    wrong_way: float | None
    start_estimate: float
    end_estimate: float

    @property
    def reasons(self) -> list[str]:
        """What the trace contradicts, in words; empty when it agrees with the others."""
        named = (("starts high", self.starts_high), ("ends low", self.ends_low), ("runs the wrong way", self.wrong_way))
        return [name for name, p in named if p is not None and p > 0.5]

    def to_json(self) -> dict[str, Any]:
        """JSON form for feature.json."""
        return {
            "trace": self.trace,
            "p_starts_high": self.starts_high,
            "p_ends_low": self.ends_low,
            "p_wrong_way": self.wrong_way,
            "start_estimate": self.start_estimate,
            "end_estimate": self.end_estimate,
            "reasons": self.reasons,
        }


@dataclass(frozen=True)
class TraceChecks:
    """The check of one member's traces and what learning did about the flagged ones."""

    action: Contradicting
    folds: int
    epochs: int
    checks: list[TraceCheck]

    @property
    def flagged(self) -> list[int]:
        """Ids of the traces that contradict the others."""
        return [c.trace for c in self.checks if c.reasons]

    def to_json(self) -> dict[str, Any]:
        """JSON form for feature.json (``traces.contradictions``)."""
        return {
            "action": self.action,
            "folds": self.folds,
            "epochs": self.epochs,
            "flagged": self.flagged,
            "checks": [c.to_json() for c in self.checks],
        }


def fold_split(traces: list[int], folds: int, seed: int) -> list[list[int]]:
    """The held-out traces of each fold: a seeded permutation dealt round-robin into ``folds`` parts."""
    order = rng(seed, Stream.checks).permutation(len(traces))
    return [sorted(traces[i] for i in order[f::folds]) for f in range(folds)]


@dataclass(frozen=True)
class CheckPlan:
    """The fold networks of a check: one member per fold (seed, held-out traces, trained-on traces)."""

    folds: list[tuple[int, list[int], list[int]]]
    members: list[MemberData]


def plan_checks(
    specs_by_seed: dict[int, dict[int, TraceSpec]], order: Order, options: LearnOptions, source: int = 0
) -> CheckPlan:
    """The fold networks that check every member's traces (``specs_by_seed``: seed -> trace id -> spec).

    None when ``options.contradicting`` is off, nor for members with fewer than three traces or with
    every end rated. The members train ``options.check_epochs`` on state matrix ``source``.
    """
    folds: list[tuple[int, list[int], list[int]]] = []
    members: list[MemberData] = []
    if options.contradicting is Contradicting.off:
        return CheckPlan(folds, members)
    for seed, specs in specs_by_seed.items():
        ids = list(specs)
        rated = all(s.start_label is not None and s.end_label is not None for s in specs.values())
        if len(ids) < MIN_TRACES or rated:
            continue
        split = fold_split(ids, min(options.check_folds, len(ids)), seed)
        for held, network_seed in zip(split, check_seeds(seed, len(split)), strict=True):
            train = [t for t in ids if t not in held]
            train_specs = [specs[t] for t in train]
            tuples = learning_tuples(train_specs, order, options)
            rows = np.concatenate([s.rows for s in train_specs])
            members.append(MemberData(network_seed, tuples, rows, source, options.check_epochs, curve=False))
            folds.append((seed, held, train))
    return CheckPlan(folds, members)


def check_traces(
    x: np.ndarray,
    specs_by_seed: dict[int, dict[int, TraceSpec]],
    order: Order,
    options: LearnOptions,
    progress: Progress = SILENT,
) -> dict[int, TraceChecks]:
    """Check every member's traces with k-fold networks: :func:`plan_checks`, trained here, :func:`read_checks`."""
    plan = plan_checks(specs_by_seed, order, options)
    if not plan.members:
        return {}
    config = replace(options.config, epochs=options.check_epochs)
    progress.start(f"checking traces x{len(plan.members)}", config.epochs)
    trained = train_ensemble(x, plan.members, config, progress)
    return read_checks(x, plan, trained, specs_by_seed, order, options)


def read_checks(
    x: np.ndarray,
    plan: CheckPlan,
    trained: list[TrainedMember],
    specs_by_seed: dict[int, dict[int, TraceSpec]],
    order: Order,
    options: LearnOptions,
) -> dict[int, TraceChecks]:
    """What the trained fold networks of ``plan`` say about the traces they did not see."""
    states = torch.as_tensor(x, dtype=torch.float32)
    sign = 1.0 if order is Order.increasing else -1.0
    found: dict[int, list[TraceCheck]] = {seed: [] for seed, _, _ in plan.folds}
    for (seed, held, train), network in zip(plan.folds, trained, strict=True):
        with torch.no_grad():
            raw = forward_raw(network.params, states).double()
        scale = network.maximum - network.minimum
        specs = specs_by_seed[seed]
        starts = torch.stack([raw[specs[t].rows[0]] for t in train if specs[t].start_label is None] or [raw[:0]])
        ends = torch.stack([raw[specs[t].rows[-1]] for t in train if specs[t].end_label is None] or [raw[:0]])
        for t in held:
            spec = specs[t]
            start, end = raw[spec.rows[0]], raw[spec.rows[-1]]
            free_start, free_end = spec.start_label is None, spec.end_label is None
            found[seed].append(
                TraceCheck(
                    t,
                    _mean_p(sign * (start - ends)) if free_start else None,
                    _mean_p(sign * (starts - end)) if free_end else None,
                    _mean_p(sign * (start - end).reshape(1)) if free_start and free_end else None,
                    _unit((float(start) - network.minimum) / scale),
                    _unit((float(end) - network.minimum) / scale),
                )
            )
    return {
        seed: TraceChecks(
            options.contradicting,
            min(options.check_folds, len(specs_by_seed[seed])),
            options.check_epochs,
            sorted(checks, key=lambda c: c.trace),
        )
        for seed, checks in found.items()
    }


def _mean_p(differences: torch.Tensor) -> float | None:
    """Mean Bradley-Terry probability sigmoid(d) over the comparisons, None when there are none."""
    return float(torch.sigmoid(differences.flatten()).mean()) if differences.numel() else None


def _unit(value: float) -> float:
    return float(min(1.0, max(0.0, value)))


def resolve(specs: dict[int, TraceSpec], checks: TraceChecks | None) -> dict[int, TraceSpec]:
    """The traces learning trains on (by id) once the check's action is applied to the flagged ones."""
    if checks is None or checks.action in (Contradicting.off, Contradicting.warn):
        return dict(specs)
    flagged = {c.trace: c for c in checks.checks if c.reasons}
    if checks.action is Contradicting.drop:
        kept = {t: spec for t, spec in specs.items() if t not in flagged}
        if not kept:
            msg = f"every trace ({', '.join(map(str, specs))}) contradicts the others; nothing is left to learn from"
            raise FeatureError(msg)
        return kept
    resolved = {}
    for t, spec in specs.items():
        check = flagged.get(t)
        if check is None:
            resolved[t] = spec
        elif checks.action is Contradicting.flip:
            resolved[t] = TraceSpec(spec.rows[::-1].copy(), spec.end_label, spec.start_label)
        else:  # relabel: the flagged ends get the estimate; a trace that only runs the wrong way, both ends
            only_way = check.reasons == ["runs the wrong way"]
            start = check.start_estimate if "starts high" in check.reasons or only_way else spec.start_label
            end = check.end_estimate if "ends low" in check.reasons or only_way else spec.end_label
            resolved[t] = TraceSpec(spec.rows, start, end)
    return resolved
