"""The learn-feature and select-subspace stages: states -> trained FERL features (one per seed)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.errors import FeatureError, UsageError
from ferlctl.features.network import Architecture, forward_raw, init_member
from ferlctl.features.trainer import MemberData, TrainConfig, TrainedMember, ferl_loss, train_ensemble
from ferlctl.features.tuples import TraceSpec, TupleSet, build_tuples
from ferlctl.kinematics.layout import StateLayout

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    import pyarrow as pa

    from ferlctl.features.network import FeatureModule

DEFAULT_CANDIDATES = ("positions", "ee_rotation")
FEATURE_SCHEMA = "ferlctl.feature"
SUBSPACE_SCHEMA = "ferlctl.subspace"


def parse_subspace(text: str) -> list[str]:
    """``positions`` or ``positions+ee_rotation``: the column groups of one subspace."""
    groups = [g.strip() for g in text.split("+") if g.strip()]
    if not groups:
        msg = f"empty subspace {text!r}"
        raise UsageError(msg)
    return groups


@dataclass
class StatesData:
    """A states artefact as learning needs it: the matrix, its layout, and the traces."""

    x: np.ndarray
    layout: StateLayout
    order: str
    rows: dict[int, np.ndarray]
    labels: dict[int, tuple[float | None, float | None]]
    meta: dict[str, Any]

    @classmethod
    def from_table(cls, table: pa.Table, meta: dict[str, Any], where: str) -> StatesData:
        """Validate and index a states table (rows of each trace sorted by step)."""
        layout = StateLayout.from_json(meta["states"]["layout"])
        missing = [c for c in layout.columns if c not in table.column_names]
        if missing:
            msg = f"{where}: states lack column(s) {', '.join(missing[:5])}"
            raise FeatureError(msg)
        x = np.column_stack([table.column(c).to_numpy() for c in layout.columns]).astype(np.float64)
        if not np.isfinite(x).all():
            row = int(np.argwhere(~np.isfinite(x))[0][0])
            msg = f"{where}: row {row} holds a non-finite state value"
            raise FeatureError(msg)
        trace = table.column("trace").to_numpy()
        step = table.column("step").to_numpy()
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
        order_name = meta.get("dataset", {}).get("order", "increasing")
        return cls(x, layout, order_name, rows, labels, meta)

    def specs(self, trace_ids: list[int]) -> list[TraceSpec]:
        """Training traces in the given order."""
        return [TraceSpec(self.rows[t], *self.labels.get(t, (None, None))) for t in trace_ids]

    def columns(self, groups: list[str]) -> tuple[list[str], np.ndarray]:
        """Column names and the state matrix of a subspace."""
        names = self.layout.select(groups)
        index = [self.layout.columns.index(c) for c in names]
        return names, self.x[:, index]


@dataclass(frozen=True)
class LearnOptions:
    """How to pick traces and subspace, and how to train."""

    subspace: list[str] | None = None  # None: automatic selection
    candidates: tuple[tuple[str, ...], ...] = tuple((c,) for c in DEFAULT_CANDIDATES)
    traces: int | None = None
    trace_ids: list[int] | None = None
    seeds: tuple[int, ...] = (0,)
    config: TrainConfig = field(default_factory=TrainConfig)
    selection_epochs: int = 10
    selection_folds: int = 2  # 1: the paper's single split; 2: the halves also swap roles, scores averaged
    repeat: int = 5
    equivalence_weight: float = 10.0


def choose_traces(data: StatesData, options: LearnOptions, seed: int) -> list[int]:
    """The training traces of one seed: explicit ids, K sampled with the seed, or all."""
    available = sorted(data.rows)
    if options.trace_ids is not None:
        unknown = [t for t in options.trace_ids if t not in data.rows]
        if unknown:
            msg = f"--trace-ids: no trace(s) {unknown} (have {available[0]}..{available[-1]})"
            raise UsageError(msg)
        return list(options.trace_ids)
    if options.traces is not None:
        if not 1 <= options.traces <= len(available):
            msg = f"--traces {options.traces}: the states hold {len(available)} traces"
            raise UsageError(msg)
        rng = np.random.default_rng([seed, 1])
        return sorted(int(t) for t in rng.choice(available, size=options.traces, replace=False))
    return available


@dataclass
class Selection:
    """Subspace selection of one seed: the split, every candidate's held-out loss, and the choice."""

    seed: int
    train_traces: list[int]
    test_traces: list[int]
    scores: dict[str, float]
    chosen: str
    folds: int = 2

    def to_json(self) -> dict[str, Any]:
        """JSON form for feature.json and SUBSPACE.json."""
        return {
            "seed": self.seed,
            "train_traces": self.train_traces,
            "test_traces": self.test_traces,
            "held_out_loss": self.scores,
            "chosen": self.chosen,
            "folds": self.folds,
        }


def _tuples(data: StatesData, traces: list[int], options: LearnOptions) -> TupleSet:
    return build_tuples(data.specs(traces), data.order, repeat=options.repeat, weight=options.equivalence_weight)


def select_subspaces(
    data: StatesData,
    traces_by_seed: dict[int, list[int]],
    options: LearnOptions,
    progress: Callable[[int], None] | None = None,
) -> list[Selection]:
    """The appendix heuristic: per candidate, train 10 epochs on half the traces, score the FERL loss on the
    other half. With ``selection_folds`` 2 the halves then swap roles and the two scores are averaged,
    which halves the variance of the choice (right subspace in 37 of 40 runs on the shared data,
    against 28 of 40 with one split)."""
    if options.selection_folds not in (1, 2):
        msg = "--selection-folds must be 1 (the paper's single split) or 2 (both halves held out in turn)"
        raise UsageError(msg)
    splits = {}
    for seed, traces in traces_by_seed.items():
        if len(traces) < 2:
            msg = (
                f"automatic subspace selection needs at least two traces (seed {seed} has {len(traces)}); "
                "pass --subspace GROUP"
            )
            raise FeatureError(msg)
        shuffled = [traces[i] for i in np.random.default_rng([seed, 2]).permutation(len(traces))]
        half = len(traces) // 2
        splits[seed] = (sorted(shuffled[:half]), sorted(shuffled[half:]))
    folds = [splits] if options.selection_folds == 1 else [splits, {s: (b, a) for s, (a, b) in splits.items()}]
    scores: dict[int, dict[str, float]] = {seed: {} for seed in traces_by_seed}
    config = TrainConfig(**{**options.config.__dict__, "epochs": options.selection_epochs})
    for candidate in options.candidates:
        name = "+".join(candidate)
        _, x = data.columns(list(candidate))
        for fold in folds:
            members = [
                MemberData(seed, _tuples(data, train, options), np.concatenate([data.rows[t] for t in train]))
                for seed, (train, _test) in fold.items()
            ]
            for member, (seed, (_train, test)) in zip(train_ensemble(x, members, config), fold.items(), strict=True):
                rows = np.concatenate([data.rows[t] for t in test])
                loss = ferl_loss(x, member.params, _tuples(data, test, options), rows)
                scores[seed][name] = scores[seed].get(name, 0.0) + loss / len(folds)
        if progress is not None:
            progress(1)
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


def learn_features(
    data: StatesData,
    options: LearnOptions,
    progress: Callable[[str, int, int], None] | None = None,
) -> list[LearnedFeature]:
    """Select traces and subspace per seed, then train every seed (grouped by subspace) as an ensemble."""
    traces_by_seed = {seed: choose_traces(data, options, seed) for seed in options.seeds}
    selections: dict[int, Selection] = {}
    if options.subspace is None:
        if progress is not None:
            progress("selecting subspace", 0, len(options.candidates))
        advance = (lambda n: progress("selecting subspace", n, len(options.candidates))) if progress else None
        selections = {s.seed: s for s in select_subspaces(data, traces_by_seed, options, advance)}
        groups_by_seed = {seed: list(selections[seed].chosen.split("+")) for seed in options.seeds}
    else:
        data.layout.select(options.subspace)  # unknown groups fail here, before any training
        groups_by_seed = {seed: list(options.subspace) for seed in options.seeds}
    learned: list[LearnedFeature] = []
    for groups in sorted({tuple(g) for g in groups_by_seed.values()}):
        seeds = [s for s in options.seeds if tuple(groups_by_seed[s]) == groups]
        columns, x = data.columns(list(groups))
        tuple_sets = {s: _tuples(data, traces_by_seed[s], options) for s in seeds}
        members = [
            MemberData(s, tuple_sets[s], np.concatenate([data.rows[t] for t in traces_by_seed[s]])) for s in seeds
        ]
        label = f"training {'+'.join(groups)} x{len(seeds)}"
        if progress is not None:
            progress(label, 0, options.config.epochs)
        advance = (lambda n, label=label: progress(label, n, options.config.epochs)) if progress else None
        arch = Architecture(x.shape[1], options.config.layers, options.config.units)
        trained = train_ensemble(x, members, options.config, advance)
        learned.extend(
            LearnedFeature(
                member,
                list(groups),
                columns,
                traces_by_seed[member.seed],
                tuple_sets[member.seed],
                selections.get(member.seed),
                untrained_baseline(arch, x[source.rows], member.seed),
            )
            for member, source in zip(trained, members, strict=True)
        )
    return sorted(learned, key=lambda f: options.seeds.index(f.member.seed))


BASELINE_NETWORKS = 10


def untrained_baseline(arch: Architecture, train_x: np.ndarray, seed: int) -> dict[str, Any]:
    """Seeds and normalisers (min/max over the training states) of the paper's 10 untrained networks."""
    seeds = [1_000_003 * (seed + 1) + i for i in range(BASELINE_NETWORKS)]
    states = torch.as_tensor(train_x, dtype=torch.float32)
    lows, highs = [], []
    with torch.no_grad():
        for s in seeds:
            out = forward_raw(init_member(arch, s), states)
            lows.append(float(out.min()))
            highs.append(float(out.max()))
    return {"seeds": seeds, "min": lows, "max": highs}


def feature_json(
    feature: LearnedFeature, data: StatesData, options: LearnOptions, threads: int, provenance: dict[str, Any]
) -> dict[str, Any]:
    """The feature.json document of one learned feature."""
    config = options.config
    return {
        "schema": FEATURE_SCHEMA,
        "schema_version": 1,
        "architecture": {
            "inputs": len(feature.columns),
            "layers": config.layers,
            "units": config.units,
            "hidden_activation": "leaky_relu(0.01)",
            "output_activation": "softplus",
        },
        "subspace": {
            "groups": feature.groups,
            "columns": feature.columns,
            "mode": "auto" if feature.selection else "explicit",
            "selection": feature.selection.to_json() if feature.selection else None,
        },
        "normaliser": {
            "min": feature.member.minimum,
            "max": feature.member.maximum,
            "degenerate": feature.member.degenerate,
        },
        "training": {
            "seed": feature.member.seed,
            "epochs": config.epochs,
            "batch": config.batch,
            "lr": config.lr,
            "weight_decay": config.weight_decay,
            "optimiser": "Adam (L2 weight decay)",
            "equivalence_repeat": options.repeat,
            "equivalence_weight": options.equivalence_weight,
            "selection_epochs": options.selection_epochs,
            "selection_folds": options.selection_folds,
            "threads": threads,
            "dtype": "float32",
        },
        "traces": {
            "ids": feature.traces,
            "order": data.order,
            "states": int(sum(len(data.rows[t]) for t in feature.traces)),
            "tuples": {
                "monotonic": feature.tuples.monotonic,
                "equivalence": feature.tuples.equivalence,
                "total": len(feature.tuples),
            },
            "labelled": feature.tuples.labelled,
        },
        "loss_curve": feature.member.losses,
        "baseline": feature.baseline,
        "layout": data.layout.to_json(),
        "robot": data.meta["states"].get("robot"),
        "provenance": provenance,
    }


def write_feature(directory: Path, feature: LearnedFeature, document: dict[str, Any]) -> None:
    """FEATURE_DIR/{feature.json, weights.safetensors} (the caller makes the directory appear atomically)."""
    import json

    from ferlctl.features.network import save_weights

    directory.mkdir(parents=True, exist_ok=True)
    save_weights(str(directory / "weights.safetensors"), feature.member.params)
    (directory / "feature.json").write_text(json.dumps(document, indent=2, sort_keys=True) + "\n")


def subspace_document(selections: list[Selection], options: LearnOptions, provenance: dict[str, Any]) -> dict[str, Any]:
    """SUBSPACE.json: per seed the split, the held-out losses and the choice; overall, the majority choice."""
    names = ["+".join(c) for c in options.candidates]
    votes = {n: sum(s.chosen == n for s in selections) for n in names}
    mean_loss = {n: float(np.mean([s.scores[n] for s in selections])) for n in names}
    choice = max(names, key=lambda n: (votes[n], -mean_loss[n]))
    return {
        "schema": SUBSPACE_SCHEMA,
        "schema_version": 1,
        "candidates": [
            {"name": n, "groups": list(c), "votes": votes[n], "mean_held_out_loss": mean_loss[n]}
            for n, c in zip(names, options.candidates, strict=True)
        ],
        "per_seed": [s.to_json() for s in selections],
        "choice": {"name": choice, "groups": choice.split("+")},
        "selection_epochs": options.selection_epochs,
        "selection_folds": options.selection_folds,
        "provenance": provenance,
    }


@dataclass
class LoadedFeature:
    """A feature directory read back: its document and its differentiable module."""

    path: Path
    document: dict[str, Any]
    module: FeatureModule

    @property
    def columns(self) -> list[str]:
        """The raw-state columns the feature reads, in order."""
        return list(self.document["subspace"]["columns"])


def load_feature(directory: Path, *, clip: bool = False) -> LoadedFeature:
    """Read a FEATURE_DIR as a torch module (differentiable; weights via safetensors only)."""
    from ferlctl.artefacts import read_json
    from ferlctl.errors import ArtefactError
    from ferlctl.features.network import Architecture, FeatureModule, load_weights

    document = read_json(directory / "feature.json", "feature.json")
    if document.get("schema") != FEATURE_SCHEMA:
        msg = f"{directory}: not a ferlctl feature directory"
        raise ArtefactError(msg)
    arch_doc = document["architecture"]
    arch = Architecture(int(arch_doc["inputs"]), int(arch_doc["layers"]), int(arch_doc["units"]))
    params = load_weights(str(directory / "weights.safetensors"), arch)
    norm = document["normaliser"]
    module = FeatureModule(params, float(norm["min"]), float(norm["max"]), clip=clip)
    return LoadedFeature(directory, document, module)
