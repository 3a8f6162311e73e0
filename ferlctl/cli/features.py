"""``ferlctl learn-feature``, ``select-subspace``, ``show`` and ``apply``: the feature stages."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ferlctl.cli.evaluate import GtOption
from ferlctl.cli.options import (
    ForceOption,
    JobsOption,
    OutputFile,
    SeedsOption,
    ThreadsOption,
    TraceIdsOption,
    TracesOption,
    claim,
    parameters,
    parse_candidates,
    parse_int_list,
    parse_seeds,
    parse_subspace,
)
from ferlctl.features.options import DEFAULT_CANDIDATES, LearnOptions, TrainConfig
from ferlctl.vocabulary import Contradicting

if TYPE_CHECKING:
    from ferlctl.features.learn import LearnedFeature, StatesData

_TRAIN = TrainConfig()
_LEARN = LearnOptions()
StatesArgument = Annotated[Path, typer.Argument(metavar="STATES", help="States Parquet from `ferlctl states`.")]
CandidatesOption = Annotated[
    str,
    typer.Option(
        metavar="LIST",
        help="Comma-separated candidate subspaces (groups joined by +) for automatic selection; "
        "`default` stands for the defaults (`default,ee_distances` adds one).",
    ),
]
SelectionEpochsOption = Annotated[int, typer.Option(metavar="N", help="Epochs per candidate in subspace selection.")]
SelectionFoldsOption = Annotated[
    int, typer.Option(metavar="1|2", help="1: the paper's single half split; 2: both halves held out in turn.")
]
_CANDIDATES = ",".join("+".join(c) for c in DEFAULT_CANDIDATES)


RatingsOption = Annotated[
    Path | None,
    typer.Option(
        metavar="FILE", help="Start/end ratings (0-10) per trace: trace,start_rating,end_rating (`ferlctl rate`)."
    ),
]


def _states_data(path: Path, ratings: Path | None) -> StatesData:
    """The states as learning reads them, with a ratings file's labels on the traces it rates."""
    from ferlctl.features.learn import StatesData
    from ferlctl.features.ratings import read_ratings
    from ferlctl.kinematics.states import read_states

    data = StatesData.from_states(read_states(path))
    return data if ratings is None else data.with_labels({r.trace: r.labels for r in read_ratings(ratings)})


def learn_feature(
    states: StatesArgument,
    output: Annotated[
        Path,
        typer.Option(
            "-o", "--output", metavar="DIR", help="FEATURE_DIR to write (an ensemble of seed-<s>/ for several seeds)."
        ),
    ],
    subspace: Annotated[
        str,
        typer.Option(
            metavar="GROUPS", help="'auto' (held-out selection) or column groups, e.g. positions+ee_rotation."
        ),
    ] = "auto",
    candidates: CandidatesOption = _CANDIDATES,
    subspace_from: Annotated[
        Path | None, typer.Option(metavar="FILE", help="Reuse the choice in a SUBSPACE.json from `select-subspace`.")
    ] = None,
    traces: TracesOption = None,
    trace_ids: TraceIdsOption = None,
    seeds: SeedsOption = "0",
    layers: Annotated[int, typer.Option(metavar="N", help="Hidden layers.")] = _TRAIN.layers,
    units: Annotated[int, typer.Option(metavar="N", help="Units per hidden layer.")] = _TRAIN.units,
    epochs: Annotated[int, typer.Option(metavar="N", help="Training epochs.")] = _TRAIN.epochs,
    batch: Annotated[int, typer.Option(metavar="N", help="Tuples per batch.")] = _TRAIN.batch,
    lr: Annotated[float, typer.Option(metavar="LR", help="Adam learning rate.")] = _TRAIN.lr,
    weight_decay: Annotated[float, typer.Option(metavar="WD", help="Adam (L2) weight decay.")] = _TRAIN.weight_decay,
    equivalence_repeat: Annotated[
        int, typer.Option(metavar="N", help="Copies of every start-start/end-end tuple.")
    ] = _LEARN.repeat,
    equivalence_weight: Annotated[
        float, typer.Option(metavar="W", help="Loss weight of those tuples.")
    ] = _LEARN.equivalence_weight,
    selection_epochs: SelectionEpochsOption = _LEARN.selection_epochs,
    selection_folds: SelectionFoldsOption = _LEARN.selection_folds,
    bootstrap: Annotated[
        bool,
        typer.Option(
            "--bootstrap", help="Each seed trains on a resample of its traces (with replacement), for suggest-starts."
        ),
    ] = _LEARN.bootstrap,
    ratings: RatingsOption = None,
    contradicting: Annotated[
        Contradicting,
        typer.Option(help="Traces that contradict the others (k-fold check): off, warn, drop, flip or relabel."),
    ] = _LEARN.contradicting,
    check_folds: Annotated[int, typer.Option(metavar="K", help="Folds of the contradiction check.")] = (
        _LEARN.check_folds
    ),
    check_epochs: Annotated[int, typer.Option(metavar="N", help="Epochs of each check network.")] = (
        _LEARN.check_epochs
    ),
    threads: ThreadsOption = None,
    jobs: JobsOption = None,
    force: ForceOption = False,
) -> None:
    """Learn a feature from feature traces with the FERL preference loss (paper Eq. 1-3)."""
    recorded = parameters(locals(), exclude=("states", "force"))
    from ferlctl.artefacts import provenance
    from ferlctl.cli import display
    from ferlctl.errors import UsageError
    from ferlctl.runtime import ensemble_compute, set_threads, set_workers

    if subspace_from is not None and subspace != "auto":
        raise UsageError("give either `subspace` or `subspace_from`")
    kind = "ferlctl.feature" if len(parse_seeds(seeds)) == 1 else "ferlctl.ensemble"
    claim(output, kind, [states, subspace_from, ratings], force=force)
    origin = None
    if subspace_from is not None:
        from ferlctl.features.learn import subspace_from_file

        origin = subspace_from_file(subspace_from)
    groups = list(origin.choice["groups"]) if origin else None if subspace == "auto" else parse_subspace(subspace)
    options = LearnOptions(
        subspace=groups,
        subspace_origin=origin,
        candidates=parse_candidates(candidates),
        traces=traces,
        trace_ids=parse_int_list(trace_ids, "trace_ids"),
        seeds=parse_seeds(seeds),
        config=TrainConfig(layers=layers, units=units, epochs=epochs, batch=batch, lr=lr, weight_decay=weight_decay),
        selection_epochs=selection_epochs,
        selection_folds=selection_folds,
        repeat=equivalence_repeat,
        equivalence_weight=equivalence_weight,
        bootstrap=bootstrap,
        contradicting=contradicting,
        check_folds=check_folds,
        check_epochs=check_epochs,
    )
    from ferlctl.features.learn import learn_features
    from ferlctl.features.store import write_features

    jobs, threads = ensemble_compute(threads, jobs, len(options.seeds))
    set_workers(jobs)
    threads = set_threads(threads)
    data = _states_data(states, ratings)
    with display.progress_bar("learning") as bar:
        learned = learn_features(data, options, bar)
    inputs = [p for p in (states, subspace_from, ratings) if p is not None]
    record = provenance("learn-feature", inputs, {**recorded, "seeds": list(options.seeds)})
    write_features(output, learned, data, options, threads, record)
    display.table(
        f"{output}: {len(learned)} feature(s)",
        ("seed", "subspace", "inputs", "traces", "tuples", "final loss", "held-out losses"),
        (
            (
                str(f.member.seed),
                "+".join(f.groups),
                str(len(f.columns)),
                str(len(f.traces)),
                str(len(f.tuples)),
                f"{f.member.losses[-1]:.4f}",
                ", ".join(f"{k} {v:.3f}" for k, v in f.selection.scores.items()) if f.selection else "-",
            )
            for f in learned
        ),
    )
    pooled = next((f.selection.ensemble_scores for f in learned if f.selection and f.selection.ensemble_scores), None)
    if pooled:
        display.note(
            f"the {len(learned)} members share their traces, so they share one subspace: the lowest held-out loss "
            f"over all their splits ({', '.join(f'{k} {v:.3f}' for k, v in pooled.items())})"
        )
    _contradiction_warnings(learned)
    for f in learned:
        if f.member.degenerate:
            display.warning(
                f"seed {f.member.seed}: the network collapsed to a constant output over its training states; "
                "this feature is 0 everywhere (try another seed or more traces)"
            )


def _contradiction_warnings(learned: list[LearnedFeature]) -> None:
    """One warning per member whose check flagged traces: which ones, why, and what was done."""
    from ferlctl.cli import display

    done = {
        Contradicting.warn: "kept as recorded (--contradicting drop|flip|relabel to act on them)",
        Contradicting.drop: "left out of training",
        Contradicting.flip: "trained reversed",
        Contradicting.relabel: "trained with the check's estimates as start/end labels",
    }
    for f in learned:
        if f.checks is None or not f.checks.flagged:
            continue
        why = "; ".join(f"{c.trace} {' and '.join(c.reasons)}" for c in f.checks.checks if c.reasons)
        display.warning(
            f"seed {f.member.seed}: trace(s) {','.join(map(str, f.checks.flagged))} contradict the others "
            f"({why}, as {f.checks.folds}-fold networks trained without them score it; a trace into ground the others "
            f"never cover can look the same); {done[f.checks.action]}"
        )


def rate(
    states: StatesArgument,
    gt: GtOption,
    output: Annotated[Path, typer.Option("-o", "--output", metavar="FILE", help="Ratings CSV to write.")],
    force: ForceOption = False,
) -> None:
    """Simulated start/end ratings (0-10) of every trace: the ground truth there, rounded (for --ratings)."""
    recorded = parameters(locals(), exclude=("states", "force"))
    from ferlctl.artefacts import provenance
    from ferlctl.cli import display
    from ferlctl.features.ratings import RATINGS_KIND, simulated_ratings, write_ratings
    from ferlctl.kinematics.states import read_states

    claim(output, RATINGS_KIND, [states], force=force)
    ratings = simulated_ratings(read_states(states), gt)
    write_ratings(output, ratings, provenance("rate", [states], recorded))
    high = [r.trace for r in ratings if r.start is not None and r.start > 0]
    low = [r.trace for r in ratings if r.end is not None and r.end < 10]
    display.out.print(
        f"{output}: {len(ratings)} traces rated 0-10 by {gt}; {len(high)} start above 0"
        + (f" ({','.join(map(str, high))})" if high else "")
        + f", {len(low)} end below 10"
    )


def select_subspace(
    states: StatesArgument,
    output: Annotated[Path, typer.Option("-o", "--output", metavar="FILE", help="SUBSPACE.json to write.")],
    candidates: CandidatesOption = _CANDIDATES,
    traces: TracesOption = None,
    trace_ids: TraceIdsOption = None,
    seeds: SeedsOption = "0",
    selection_epochs: SelectionEpochsOption = _LEARN.selection_epochs,
    selection_folds: SelectionFoldsOption = _LEARN.selection_folds,
    ratings: RatingsOption = None,
    threads: ThreadsOption = None,
    jobs: JobsOption = None,
    force: ForceOption = False,
) -> None:
    """Choose the input subspace: train each candidate on half the traces, score the FERL loss on the rest."""
    recorded = parameters(locals(), exclude=("states", "force"))
    from ferlctl.artefacts import provenance, write_json
    from ferlctl.cli import display
    from ferlctl.runtime import ensemble_compute, set_threads, set_workers

    options = LearnOptions(
        candidates=parse_candidates(candidates),
        traces=traces,
        trace_ids=parse_int_list(trace_ids, "trace_ids"),
        seeds=parse_seeds(seeds),
        selection_epochs=selection_epochs,
        selection_folds=selection_folds,
    )
    claim(output, "ferlctl.subspace", [states, ratings], force=force)
    from ferlctl.features.learn import select_subspace_document

    jobs, threads = ensemble_compute(threads, jobs, len(options.seeds))
    set_workers(jobs)
    set_threads(threads)
    data = _states_data(states, ratings)
    inputs = [p for p in (states, ratings) if p is not None]
    with display.progress_bar("selecting") as bar:
        document = select_subspace_document(data, options, provenance("select-subspace", inputs, recorded), bar)
    write_json(output, document)
    display.table(
        f"{output}: choice {document['choice']['name']}",
        ("candidate", "votes", "mean held-out loss"),
        ((c["name"], str(c["votes"]), f"{c['mean_held_out_loss']:.4f}") for c in document["candidates"]),
        right=("votes", "mean held-out loss"),
    )


def show(
    feature_dir: Annotated[
        Path,
        typer.Argument(metavar="FEATURE", help="A FEATURE_DIR or an ensemble folder from `ferlctl learn-feature`."),
    ],
) -> None:
    """Summarise a learned feature (or every member of an ensemble)."""
    from ferlctl.cli import display
    from ferlctl.features.store import load_features

    features = load_features([feature_dir])
    if len(features) > 1:
        losses = [f.document["loss_curve"][-1] for f in features]
        display.table(
            f"{feature_dir}: ensemble of {len(features)} features (final loss {min(losses):.4f} .. {max(losses):.4f})",
            ("member", "subspace", "traces", "trace ids", "final loss"),
            (
                (
                    f.path.name,
                    "+".join(f.document["subspace"]["groups"]),
                    str(len(f.document["traces"]["ids"])),
                    ",".join(map(str, f.document["traces"]["ids"])),
                    f"{f.document['loss_curve'][-1]:.4f}",
                )
                for f in features
            ),
            right=("traces", "final loss"),
        )
        return
    doc = features[0].document
    sub, arch, tr, t = doc["subspace"], doc["architecture"], doc["traces"], doc["training"]
    rows = [("subspace", f"{'+'.join(sub['groups'])} ({len(sub['columns'])} columns, {sub['mode']})")]
    if sub.get("selection") and "held_out_loss" in sub["selection"]:
        rows.append(
            ("held-out losses", ", ".join(f"{k} {v:.4f}" for k, v in sub["selection"]["held_out_loss"].items()))
        )
    rows += [
        (
            "network",
            f"{arch['layers']} x {arch['units']} {arch['hidden_activation']}, {arch['output_activation']} output",
        ),
        ("traces", f"{len(tr['ids'])} ({tr['order']}), {tr['states']} states, {tr['tuples']['total']} tuples"),
        ("trace ids", ",".join(map(str, tr["ids"]))),
        *_trace_facts(tr),
        (
            "training",
            f"seed {t['seed']}, {t['epochs']} epochs, batch {t['batch']}, lr {t['lr']}, "
            f"weight decay {t['weight_decay']}, {t['threads']} thread(s)",
        ),
        ("loss", f"{doc['loss_curve'][0]:.4f} -> {doc['loss_curve'][-1]:.4f}"),
        ("normaliser", f"[{doc['normaliser']['min']:.4g}, {doc['normaliser']['max']:.4g}]"),
        ("ferlctl", doc["provenance"]["ferlctl_version"]),
    ]
    display.facts(str(feature_dir), rows)


def _trace_facts(traces: dict[str, Any]) -> list[tuple[str, str]]:
    """show's rows on the traces' labels and on those that contradict the others (when feature.json has them)."""
    rows = []
    if traces.get("labels"):
        rows.append(("labels", ", ".join(f"{t}: {s} -> {e}" for t, (s, e) in traces["labels"].items())))
    found = traces.get("contradictions")
    if found:
        flagged = [c for c in found["checks"] if c["reasons"]]
        what = "; ".join(f"{c['trace']} {' and '.join(c['reasons'])}" for c in flagged) or "none"
        rows.append(("contradicting", f"{what} ({found['action']}; {found['folds']}-fold check)"))
    return rows


def apply(
    feature_dir: Annotated[Path, typer.Argument(metavar="FEATURE", help="A FEATURE_DIR.")],
    states: Annotated[
        Path, typer.Argument(metavar="STATES", help="States Parquet (states or a test set with the feature's columns).")
    ],
    output: OutputFile,
    clip: Annotated[bool, typer.Option("--clip/--no-clip", help="Clip the normalised value to [0, 1].")] = True,
    force: ForceOption = False,
) -> None:
    """Evaluate a learned feature on states."""
    from ferlctl.artefacts import provenance, write_table
    from ferlctl.cli import display

    claim(output, "ferlctl.apply", [feature_dir, states], force=force)
    from ferlctl.features.store import apply_feature, load_feature, values_summary
    from ferlctl.kinematics.states import read_states

    feature = load_feature(feature_dir, clip=clip)
    result = apply_feature(feature, read_states(states))
    meta = {
        "values": {"feature": str(feature_dir), "clip": clip},
        "provenance": provenance("apply", [feature_dir, states], {"clip": clip}),
    }
    write_table(output, result, meta)
    mean, low, high = values_summary(result)
    display.out.print(f"{output}: {result.num_rows} values, mean {mean:.4f}, range [{low:.4f}, {high:.4f}]")
