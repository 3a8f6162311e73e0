"""The learn-feature and select-subspace stages: states -> trained FERL features (one per seed).

Writing, loading and applying a feature directory is the feature store's job (``store``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.artefacts import read_json
from ferlctl.errors import FeatureError, UsageError
from ferlctl.features.contradictions import CheckPlan, TraceChecks, plan_checks, read_checks, resolve
from ferlctl.features.network import Architecture, forward_raw, init_member
from ferlctl.features.options import LearnOptions, SubspaceOrigin, TrainConfig
from ferlctl.features.trainer import MemberData, TrainedMember, ferl_loss, train_ensemble
from ferlctl.features.tuples import TraceSpec, TupleSet, learning_tuples
from ferlctl.progress import SILENT
from ferlctl.seeding import Stream, baseline_seeds, rng
from ferlctl.vocabulary import Contradicting, Order

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.kinematics.layout import StateLayout
    from ferlctl.kinematics.states import States
    from ferlctl.progress import Progress

SUBSPACE_SCHEMA = "ferlctl.subspace"
#: Seeds from which selection's candidates and the trace check train as runs of their own: with 10 seeds the
#: fused runs were 11% slower (arithmetic-bound, members idle in others' steps), with one 10% faster.
FUSE_BELOW = 4


def subspace_from_file(path: Path) -> SubspaceOrigin:
    """The choice recorded in a SUBSPACE.json from select-subspace."""
    return SubspaceOrigin(path, read_json(path, "subspace selection", "subspace")["choice"])


@dataclass
class StatesData:
    """A states artefact as learning needs it: the matrix, its layout, and the traces."""

    x: np.ndarray
    layout: StateLayout
    order: Order
    rows: dict[int, np.ndarray]
    labels: dict[int, tuple[float | None, float | None]]
    meta: dict[str, Any]

    @classmethod
    def from_states(cls, states: States) -> StatesData:
        """Index a states artefact by trace (rows of each trace sorted by step) and check its labels."""
        where, meta, trace, step = states.where, states.meta, states.trace, states.step
        if meta.get("dataset", {}).get("kind") == "demos":
            msg = f"{where}: holds task demonstrations, not feature traces (ingested with kind demos)"
            raise FeatureError(msg)
        if not len(trace):
            msg = f"{where}: holds no states"
            raise FeatureError(msg)
        order = np.lexsort((step, trace))
        ids, starts = np.unique(trace[order], return_index=True)
        rows = {int(t): part for t, part in zip(ids, np.split(order, starts[1:]), strict=True)}
        labels = {int(t["trace"]): (t.get("start_label"), t.get("end_label")) for t in meta.get("traces", [])}
        for t, part in rows.items():
            if len(part) < 2:
                msg = f"{where}: trace {t} has a single state; a feature trace needs at least two"
                raise FeatureError(msg)
            for label in labels.get(t, (None, None)):
                if label is not None and not 0.0 <= float(label) <= 1.0:
                    msg = f"{where}: trace {t} has label {label} outside [0, 1]"
                    raise FeatureError(msg)
        order_name = Order(meta.get("dataset", {}).get("order", Order.increasing))
        return cls(states.x, states.layout, order_name, rows, labels, meta)

    def specs(self, trace_ids: list[int]) -> list[TraceSpec]:
        """Training traces in the given order."""
        return [TraceSpec(self.rows[t], *self.labels.get(t, (None, None))) for t in trace_ids]

    def with_labels(self, labels: dict[int, tuple[float | None, float | None]]) -> StatesData:
        """The same states with these traces' start/end labels replaced (ratings given after recording)."""
        unknown = sorted(set(labels) - set(self.rows))
        if unknown:
            msg = f"rated trace(s) {unknown} are not in the states (they hold {min(self.rows)}..{max(self.rows)})"
            raise UsageError(msg, parameter="ratings", value=unknown)
        return replace(self, labels={**self.labels, **labels})

    def columns(self, groups: list[str]) -> tuple[list[str], np.ndarray]:
        """Column names and the state matrix of a subspace."""
        names = self.layout.select(groups)
        return names, self.layout.picker(names).array(self.x)


def choose_traces(data: StatesData, options: LearnOptions, seed: int) -> list[int]:
    """The training traces of one seed: explicit ids, K sampled with the seed, or all."""
    available = sorted(data.rows)
    if options.trace_ids is not None:
        unknown = [t for t in options.trace_ids if t not in data.rows]
        if unknown:
            msg = f"no trace(s) {unknown} in the states (they hold {available[0]}..{available[-1]})"
            raise UsageError(msg, parameter="trace_ids", value=options.trace_ids)
        return list(options.trace_ids)
    if options.traces is not None:
        if not 1 <= options.traces <= len(available):
            msg = f"choose between 1 and the {len(available)} traces the states hold"
            raise UsageError(msg, parameter="traces", value=options.traces)
        draw = rng(seed, Stream.traces)
        return sorted(int(t) for t in draw.choice(available, size=options.traces, replace=False))
    return available


def resample_traces(traces: list[int], seed: int) -> list[int]:
    """A bootstrap resample of a member's traces (as many, drawn with replacement), so an ensemble's members
    disagree where the traces leave the feature open."""
    draw = rng(seed, Stream.bootstrap)
    return sorted(int(t) for t in draw.choice(traces, size=len(traces), replace=True))


@dataclass
class Selection:
    """Subspace selection of one seed: the split, every candidate's held-out loss, and the choice."""

    seed: int
    train_traces: list[int]
    test_traces: list[int]
    scores: dict[str, float]
    chosen: str
    folds: int = 2
    ensemble_scores: dict[str, float] | None = None  # the mean over members that share these traces

    def to_json(self) -> dict[str, Any]:
        """JSON form for feature.json and SUBSPACE.json."""
        document = {
            "seed": self.seed,
            "train_traces": self.train_traces,
            "test_traces": self.test_traces,
            "held_out_loss": self.scores,
            "chosen": self.chosen,
            "folds": self.folds,
        }
        if self.ensemble_scores is not None:
            document["ensemble_held_out_loss"] = self.ensemble_scores
        return document


def pool_selections(selections: list[Selection], traces_by_seed: dict[int, list[int]]) -> list[Selection]:
    """One choice for members that learn from the same traces: the lowest held-out loss averaged over their
    splits (each member splits the traces its own way, so k members score every candidate on 2k halves).
    Chosen apart, members differ by the inputs one split favoured, not by what the traces say."""
    shared = len({tuple(traces) for traces in traces_by_seed.values()}) == 1
    if len(selections) < 2 or not shared:
        return selections
    names = list(selections[0].scores)
    pooled = {n: float(np.mean([s.scores[n] for s in selections])) for n in names}
    chosen = min(names, key=pooled.__getitem__)
    return [replace(s, chosen=chosen, ensemble_scores=pooled) for s in selections]


def _tuples(data: StatesData, traces: list[int], options: LearnOptions) -> TupleSet:
    return learning_tuples(data.specs(traces), data.order, options)


def select_subspaces(
    data: StatesData,
    traces_by_seed: dict[int, list[int]],
    options: LearnOptions,
    progress: Progress = SILENT,
) -> list[Selection]:
    """The appendix heuristic: per candidate, train 10 epochs on half the traces, score the FERL loss on the
    other half. With ``selection_folds`` 2 the halves then swap roles and the two scores are averaged,
    which halves the variance of the choice (right subspace in 37 of 40 runs on the shared data,
    against 28 of 40 with one split)."""
    candidates = data.layout.expand(options.candidates, data.layout.moving(data.x))  # one per object that moves
    splits = {}
    for seed, traces in traces_by_seed.items():
        if len(traces) < 2:
            msg = (
                f"automatic subspace selection needs at least two traces (seed {seed} has {len(traces)}); "
                "name the `subspace`"
            )
            raise FeatureError(msg)
        shuffled = [traces[i] for i in rng(seed, Stream.selection).permutation(len(traces))]
        half = len(traces) // 2
        splits[seed] = (sorted(shuffled[:half]), sorted(shuffled[half:]))
    folds = [splits] if options.selection_folds == 1 else [splits, {s: (b, a) for s, (a, b) in splits.items()}]
    runs = [(seed, train, test) for fold in folds for seed, (train, test) in fold.items()]
    train_sets = [_tuples(data, train, options) for _seed, train, _test in runs]
    test_sets = [_tuples(data, test, options) for _seed, _train, test in runs]
    train_rows = [np.concatenate([data.rows[t] for t in train]) for _seed, train, _test in runs]
    test_rows = [np.concatenate([data.rows[t] for t in test]) for _seed, _train, test in runs]
    inputs = [data.columns(list(candidate))[1] for candidate in candidates]
    # every candidate x run is one member of a single stacked training (they are independent)
    members = [
        MemberData(seed, train_sets[r], train_rows[r], source=c, curve=False)
        for c in range(len(candidates))
        for r, (seed, _train, _test) in enumerate(runs)
    ]
    config = TrainConfig(**{**options.config.__dict__, "epochs": options.selection_epochs})
    # one stacked run while steps are launch-bound (few seeds); with many, a run per candidate wastes less
    batches = (
        [members]
        if len(traces_by_seed) < FUSE_BELOW
        else [[m for m in members if m.source == c] for c in range(len(candidates))]
    )
    progress.start(f"selecting subspace ({len(candidates)} candidates x{len(runs)})", config.epochs * len(batches))
    trained = [network for batch in batches for network in train_ensemble(inputs, batch, config, progress)]
    scores: dict[int, dict[str, float]] = {seed: {} for seed in traces_by_seed}
    for i, (member, network) in enumerate(zip(members, trained, strict=True)):
        r = i % len(runs)
        seed, name = runs[r][0], "+".join(candidates[member.source])
        loss = ferl_loss(inputs[member.source], network.params, test_sets[r], test_rows[r])
        scores[seed][name] = scores[seed].get(name, 0.0) + loss / len(folds)
    return [
        Selection(seed, train, test, scores[seed], min(scores[seed], key=scores[seed].__getitem__), len(folds))
        for seed, (train, test) in splits.items()
    ]


@dataclass
class LearnedFeature:
    """One trained feature and everything feature.json records about it."""

    member: TrainedMember
    groups: list[str]
    columns: list[str]
    traces: list[int]
    tuples: TupleSet
    selection: Selection | None
    baseline: dict[str, Any] = field(default_factory=dict)
    checks: TraceChecks | None = None
    trained: dict[int, TraceSpec] = field(default_factory=dict)  # trace id -> what was trained on


def learn_features(
    data: StatesData,
    options: LearnOptions,
    progress: Progress = SILENT,
) -> list[LearnedFeature]:
    """Select traces and subspace per seed, check the traces against each other, then train every seed
    (grouped by subspace) as an ensemble."""
    traces_by_seed = {seed: choose_traces(data, options, seed) for seed in options.seeds}
    selections: dict[int, Selection] = {}
    if options.subspace is None:
        chosen = pool_selections(select_subspaces(data, traces_by_seed, options, progress), traces_by_seed)
        selections = {s.seed: s for s in chosen}
        groups_by_seed = {seed: list(selections[seed].chosen.split("+")) for seed in options.seeds}
    else:
        data.layout.select(options.subspace)  # unknown groups fail here, before any training
        groups_by_seed = {seed: list(options.subspace) for seed in options.seeds}
    if options.bootstrap:  # after selection, which splits distinct traces
        traces_by_seed = {seed: resample_traces(traces, seed) for seed, traces in traces_by_seed.items()}
    subspaces = sorted({tuple(g) for g in groups_by_seed.values()})
    seeds_of = {groups: [s for s in options.seeds if tuple(groups_by_seed[s]) == groups] for groups in subspaces}
    inputs = [data.columns(list(groups)) for groups in subspaces]
    given = {s: dict(zip(traces_by_seed[s], data.specs(traces_by_seed[s]), strict=True)) for s in options.seeds}
    plans = [
        plan_checks({s: given[s] for s in seeds_of[groups]}, data.order, options, source)
        for source, groups in enumerate(subspaces)
    ]
    checks: dict[int, TraceChecks] = {}
    check_members = [m for plan in plans for m in plan.members]
    xs = [x for _, x in inputs]
    fused = options.contradicting is Contradicting.warn and len(options.seeds) < FUSE_BELOW
    if fused:  # the check changes nothing: its networks train beside the features
        finals = _final_members(data, subspaces, seeds_of, given, options)
        progress.start(f"training x{len(finals)}, checking traces x{len(check_members)}", options.config.epochs)
        trained = train_ensemble(xs, check_members + finals, options.config, progress)
        checks = _read(xs, plans, trained[: len(check_members)], given, data, options)
        trained = trained[len(check_members) :]
    elif check_members:
        progress.start(f"checking traces x{len(check_members)}", options.check_epochs)
        trained = train_ensemble(xs, check_members, options.config, progress)
        checks = _read(xs, plans, trained, given, data, options)
    specs = {s: resolve(given[s], checks.get(s)) for s in options.seeds}
    if not fused:
        finals = _final_members(data, subspaces, seeds_of, specs, options)
        progress.start(f"training x{len(finals)}", options.config.epochs)
        trained = train_ensemble(xs, finals, options.config, progress)
    learned: list[LearnedFeature] = []
    for member, source in zip(trained, finals, strict=True):
        groups = subspaces[source.source]
        columns, x = inputs[source.source]
        arch = Architecture(x.shape[1], options.config.layers, options.config.units)
        learned.append(
            LearnedFeature(
                member,
                list(groups),
                columns,
                traces_by_seed[member.seed],
                source.tuples,
                selections.get(member.seed),
                untrained_baseline(arch, x[source.rows], member.seed),
                checks.get(member.seed),
                specs[member.seed],
            )
        )
    return sorted(learned, key=lambda f: options.seeds.index(f.member.seed))


def _final_members(
    data: StatesData,
    subspaces: list[tuple[str, ...]],
    seeds_of: dict[tuple[str, ...], list[int]],
    specs: dict[int, dict[int, TraceSpec]],
    options: LearnOptions,
) -> list[MemberData]:
    """One member per seed on its subspace's columns (``source``: the subspace's index) and its traces."""
    return [
        MemberData(s, learning_tuples(list(specs[s].values()), data.order, options), _rows(specs[s]), source)
        for source, groups in enumerate(subspaces)
        for s in seeds_of[groups]
    ]


def _rows(specs: dict[int, TraceSpec]) -> np.ndarray:
    return np.concatenate([t.rows for t in specs.values()])


def _read(
    xs: list[np.ndarray],
    plans: list[CheckPlan],
    trained: list[TrainedMember],
    given: dict[int, dict[int, TraceSpec]],
    data: StatesData,
    options: LearnOptions,
) -> dict[int, TraceChecks]:
    """Every subspace's check, read from its fold networks (``trained``: all plans' members in order)."""
    checks: dict[int, TraceChecks] = {}
    start = 0
    for x, plan in zip(xs, plans, strict=True):
        networks = trained[start : start + len(plan.members)]
        start += len(plan.members)
        seeds = {seed for seed, _, _ in plan.folds}
        checks.update(read_checks(x, plan, networks, {s: given[s] for s in seeds}, data.order, options))
    return checks


BASELINE_NETWORKS = 10


def untrained_baseline(arch: Architecture, train_x: np.ndarray, seed: int) -> dict[str, Any]:
    """Seeds and normalisers (min/max over the training states) of the paper's 10 untrained networks."""
    seeds = baseline_seeds(seed, BASELINE_NETWORKS)
    states = torch.as_tensor(train_x, dtype=torch.float32)
    lows, highs = [], []
    with torch.no_grad():
        for s in seeds:
            out = forward_raw(init_member(arch, s), states)
            lows.append(float(out.min()))
            highs.append(float(out.max()))
    return {"seeds": seeds, "min": lows, "max": highs}


def subspace_document(selections: list[Selection], options: LearnOptions, provenance: dict[str, Any]) -> dict[str, Any]:
    """SUBSPACE.json: per seed the split, the held-out losses and the choice; overall, the majority choice."""
    names = list(selections[0].scores)  # the candidates as selection expanded them, in order
    votes = {n: sum(s.chosen == n for s in selections) for n in names}
    mean_loss = {n: float(np.mean([s.scores[n] for s in selections])) for n in names}
    choice = max(names, key=lambda n: (votes[n], -mean_loss[n]))
    return {
        "schema": SUBSPACE_SCHEMA,
        "schema_version": 1,
        "candidates": [
            {"name": n, "groups": n.split("+"), "votes": votes[n], "mean_held_out_loss": mean_loss[n]} for n in names
        ],
        "per_seed": [s.to_json() for s in selections],
        "choice": {"name": choice, "groups": choice.split("+")},
        "selection_epochs": options.selection_epochs,
        "selection_folds": options.selection_folds,
        "provenance": provenance,
    }


def select_subspace_document(
    data: StatesData, options: LearnOptions, provenance: dict[str, Any], progress: Progress = SILENT
) -> dict[str, Any]:
    """The select-subspace stage: choose each seed's traces, run the selection (pooled as learn-feature pools it,
    so ``--subspace-from`` gets the choice learn-feature would make), and make SUBSPACE.json."""
    traces = {seed: choose_traces(data, options, seed) for seed in options.seeds}
    selections = pool_selections(select_subspaces(data, traces, options, progress), traces)
    return subspace_document(selections, options, provenance)
