"""What each CLI command does between parsing and printing: call a stage, write, summarise."""

from __future__ import annotations

from contextlib import contextmanager
from typing import TYPE_CHECKING

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator
    from pathlib import Path

    from ferlctl.features.learn import LearnOptions, StatesData

console = Console(stderr=True)
out = Console()


@contextmanager
def progress_bar(description: str) -> Iterator[Callable[[str, int, int], None]]:
    """A rich progress bar fed by ``update(label, advance, total)``; silent when not a terminal."""
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=True,
        disable=not console.is_terminal,
    ) as bar:
        task = bar.add_task(description, total=None)

        def update(label: str, advance: int, total: int) -> None:
            if advance == 0:
                bar.reset(task, total=total, description=f"{description} {label}")
            else:
                bar.advance(task, advance)

        yield update


def ingest_command(
    inputs: list[Path], output: Path, *, fields: str | None, scene: Path | None, **options: object
) -> None:
    """Ingest recordings, write the traces artefact atomically and print a summary table."""
    from ferlctl.artefacts import provenance, write_table
    from ferlctl.recordings.ingest import IngestOptions, ingest
    from ferlctl.recordings.joints import FieldSpec
    from ferlctl.recordings.sources import expand_inputs
    from ferlctl.scene import load_scene

    opts = IngestOptions(
        fields=FieldSpec.parse(fields) if fields else None,
        scene=load_scene(scene) if scene else None,
        **options,  # type: ignore[arg-type]
    )
    with progress_bar("reading") as update:
        result = ingest(inputs, opts, update)
    extra = [opts.segments] if opts.segments else []
    extra += [scene] if scene else []
    meta = {
        "dataset": result.dataset,
        "traces": result.traces,
        "provenance": provenance("ingest", expand_inputs(inputs) + extra, opts.parameters()),
    }
    write_table(output, result.table, meta)
    for note in result.notes:
        console.print(f"[yellow]note:[/] {note}")
    summary = Table(title=f"{output}: {len(result.traces)} {opts.kind}, {result.table.num_rows} states")
    for column in ("trace", "source", "states", "duration (s)", "trimmed"):
        summary.add_column(column, justify="right" if column != "source" else "left")
    for trace in result.traces:
        summary.add_row(
            str(trace["trace"]),
            f"{trace['source'].rsplit('/', 1)[-1]}#{trace['source_trace']}",
            str(trace["states"]),
            f"{trace['duration_s']:.1f}",
            f"{trace['trimmed_start']}+{trace['trimmed_end']}",
        )
    out.print(summary)
    dataset = result.dataset
    out.print(
        f"joints: {', '.join(dataset['joints'])}; order: {dataset['order']} (from {dataset['order_source']}); "
        f"time: {opts.time}"
    )


def states_command(
    traces: Path,
    output: Path,
    *,
    robot: str | None,
    urdf: Path | None,
    base: str | None,
    ee: str | None,
    scene: Path | None,
    dtype: str,
    threads: int,
) -> None:
    """Build raw states of a traces dataset and write them with the layout and provenance."""
    import torch

    from ferlctl.artefacts import provenance, read_table, write_table
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.kinematics.states import build_states
    from ferlctl.runtime import set_threads
    from ferlctl.scene import load_scene

    set_threads(threads)
    table, meta = read_table(traces, "traces", ("dataset", "traces"))
    model = RobotModel.load(robot, urdf, base=base, ee=ee)
    loaded_scene = load_scene(scene) if scene else None
    with progress_bar("kinematics") as update:
        update("", 0, table.num_rows)
        result = build_states(
            table,
            meta,
            model,
            loaded_scene,
            where=str(traces),
            dtype=getattr(torch, dtype),
            progress=lambda n: update("", n, table.num_rows),
        )
    inputs = [traces] + ([urdf] if urdf else []) + ([scene] if scene else [])
    params = {
        "robot": robot,
        "urdf": str(urdf) if urdf else None,
        "base": base,
        "ee": ee,
        "scene": str(scene) if scene else None,
        "dtype": dtype,
        "threads": threads,
    }
    write_table(output, result.table, {**result.metadata, "provenance": provenance("states", inputs, params)})
    layout = result.metadata["states"]["layout"]
    summary = Table(title=f"{output}: {result.table.num_rows} raw states of {len(layout['columns'])} columns")
    summary.add_column("group")
    summary.add_column("columns", justify="right")
    summary.add_column("first .. last")
    for name, cols in layout["groups"].items():
        summary.add_row(name, str(len(cols)), f"{cols[0]} .. {cols[-1]}" if cols else "-")
    out.print(summary)
    out.print(
        f"robot: {model.name} ({model.source}), end effector {model.ee_frame}, objects: "
        f"{', '.join(layout['objects']) or 'none'}"
    )


def kinematics_check_command(
    against: list[Path],
    *,
    robot: str | None,
    urdf: Path | None,
    base: str | None,
    ee: str | None,
    dtype: str,
    tolerance: float | None,
) -> None:
    """Print the per-frame error of a robot model against recorded frames."""
    import numpy as np
    import torch

    from ferlctl.errors import KinematicsError
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.kinematics.states import check_against, load_recorded_frames
    from ferlctl.runtime import set_threads

    set_threads(1)
    model = RobotModel.load(robot, urdf, base=base, ee=ee)
    recorded = np.concatenate([load_recorded_frames(p, model) for p in against])
    errors = check_against(model, recorded, getattr(torch, dtype))
    summary = Table(title=f"{model.source} vs {len(recorded)} recorded states ({dtype})")
    for column in ("frame", "max |rotation error|", "max |position error| (m)"):
        summary.add_column(column, justify="right" if column != "frame" else "left")
    for e in errors:
        summary.add_row(e.frame, f"{e.rotation:.2e}", f"{e.position:.2e}")
    out.print(summary)
    worst = max(max(e.rotation, e.position) for e in errors)
    out.print(f"worst error: {worst:.2e}")
    if tolerance is not None and worst > tolerance:
        msg = f"worst frame error {worst:.2e} exceeds --tolerance {tolerance:g}"
        raise KinematicsError(msg)


def parse_seeds(text: str) -> tuple[int, ...]:
    """``0``, ``0,3,5`` or ``0-9``."""
    from ferlctl.errors import UsageError

    seeds: list[int] = []
    try:
        for part in filter(None, (p.strip() for p in text.split(","))):
            lo, _, hi = part.partition("-")
            seeds += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    except ValueError:
        msg = f"--seeds {text!r}: use 0, 0,3,5 or 0-9"
        raise UsageError(msg) from None
    if not seeds or len(set(seeds)) != len(seeds):
        msg = f"--seeds {text!r}: give distinct seeds"
        raise UsageError(msg)
    return tuple(seeds)


def _learn_options(candidates: str, seeds: str, **options: object) -> LearnOptions:
    """LearnOptions from the command line's candidate list and seeds (shared by learn and select)."""
    from ferlctl.features.learn import DEFAULT_CANDIDATES, LearnOptions, parse_subspace

    names = candidates.split(",") if candidates else list(DEFAULT_CANDIDATES)
    return LearnOptions(
        candidates=tuple(tuple(parse_subspace(c)) for c in names),
        seeds=parse_seeds(seeds),
        **options,  # type: ignore[arg-type]
    )


def _learn_inputs(states: Path) -> StatesData:
    from ferlctl.artefacts import read_table
    from ferlctl.features.learn import StatesData

    table, meta = read_table(states, "states", ("states",))
    return StatesData.from_table(table, meta, str(states))


def learn_feature_command(
    states: Path,
    output: Path,
    *,
    subspace: str,
    candidates: str,
    subspace_from: Path | None,
    seeds: str,
    threads: int | None,
    parameters: dict[str, object],
    **options: object,
) -> None:
    """Train FERL features (one per seed) and write FEATURE_DIR(s) atomically."""
    from ferlctl.artefacts import atomic_directory, provenance, read_json
    from ferlctl.errors import UsageError
    from ferlctl.features.learn import (
        feature_json,
        learn_features,
        parse_subspace,
        write_feature,
    )
    from ferlctl.runtime import set_threads, threads_for_ensemble

    data = _learn_inputs(states)
    loaded = None
    if subspace_from is not None:
        if subspace != "auto":
            msg = "give either --subspace or --subspace-from"
            raise UsageError(msg)
        loaded = read_json(subspace_from, "subspace selection")
        groups: list[str] | None = list(loaded.get("choice", {}).get("groups", []))
        if not groups:
            msg = f"{subspace_from}: no subspace choice in it"
            raise UsageError(msg)
    else:
        groups = None if subspace == "auto" else parse_subspace(subspace)
    opts = _learn_options(candidates, seeds, subspace=groups, **options)
    threads = set_threads(threads_for_ensemble(threads, len(opts.seeds)))
    with progress_bar("learning") as update:
        learned = learn_features(data, opts, update)
    inputs = [states] + ([subspace_from] if subspace_from else [])
    record = provenance("learn-feature", inputs, {**parameters, "subspace": subspace, "seeds": list(opts.seeds)})
    with atomic_directory(output) as tmp:
        for feature in learned:
            document = feature_json(feature, data, opts, threads, record)
            if loaded is not None:
                document["subspace"]["mode"] = "from-file"
                document["subspace"]["selection"] = {"file": str(subspace_from), "choice": loaded["choice"]}
            target = tmp if len(learned) == 1 else tmp / f"seed-{feature.member.seed}"
            write_feature(target, feature, document)
    summary = Table(title=f"{output}: {len(learned)} feature(s)")
    for column in ("seed", "subspace", "inputs", "traces", "tuples", "final loss", "held-out losses"):
        summary.add_column(column)
    for f in learned:
        held = ", ".join(f"{k} {v:.3f}" for k, v in f.selection.scores.items()) if f.selection else "-"
        summary.add_row(
            str(f.member.seed),
            "+".join(f.groups),
            str(len(f.columns)),
            str(len(f.traces)),
            str(len(f.tuples)),
            f"{f.member.losses[-1]:.4f}",
            held,
        )
    out.print(summary)
    for f in learned:
        if f.member.degenerate:
            console.print(
                f"[yellow]warning:[/] seed {f.member.seed}: the network collapsed to a constant output "
                "over its training states; this feature is 0 everywhere (try another seed or more traces)"
            )


def select_subspace_command(
    states: Path,
    output: Path,
    *,
    candidates: str,
    seeds: str,
    threads: int | None,
    parameters: dict[str, object],
    **options: object,
) -> None:
    """Run the subspace-selection heuristic alone and write SUBSPACE.json."""
    from ferlctl.artefacts import provenance, write_json
    from ferlctl.features.learn import (
        choose_traces,
        select_subspaces,
        subspace_document,
    )
    from ferlctl.runtime import set_threads, threads_for_ensemble

    data = _learn_inputs(states)
    opts = _learn_options(candidates, seeds, **options)
    set_threads(threads_for_ensemble(threads, len(opts.seeds)))
    traces = {seed: choose_traces(data, opts, seed) for seed in opts.seeds}
    with progress_bar("selecting") as update:
        update("", 0, len(opts.candidates))
        selections = select_subspaces(data, traces, opts, lambda n: update("", n, len(opts.candidates)))
    document = subspace_document(selections, opts, provenance("select-subspace", [states], parameters))
    write_json(output, document)
    summary = Table(title=f"{output}: choice {document['choice']['name']}")
    summary.add_column("candidate")
    summary.add_column("votes", justify="right")
    summary.add_column("mean held-out loss", justify="right")
    for c in document["candidates"]:
        summary.add_row(c["name"], str(c["votes"]), f"{c['mean_held_out_loss']:.4f}")
    out.print(summary)


def show_command(feature_dir: Path) -> None:
    """Print what a feature directory holds."""
    from ferlctl.features.learn import load_feature

    doc = load_feature(feature_dir).document
    t = doc["training"]
    info = Table(title=str(feature_dir), show_header=False)
    info.add_column("key", style="bold")
    info.add_column("value")
    sub = doc["subspace"]
    info.add_row("subspace", f"{'+'.join(sub['groups'])} ({len(sub['columns'])} columns, {sub['mode']})")
    if sub.get("selection") and "held_out_loss" in sub["selection"]:
        info.add_row("held-out losses", ", ".join(f"{k} {v:.4f}" for k, v in sub["selection"]["held_out_loss"].items()))
    a = doc["architecture"]
    info.add_row("network", f"{a['layers']} x {a['units']} {a['hidden_activation']}, {a['output_activation']} output")
    tr = doc["traces"]
    info.add_row("traces", f"{len(tr['ids'])} ({tr['order']}), {tr['states']} states, {tr['tuples']['total']} tuples")
    info.add_row(
        "training",
        f"seed {t['seed']}, {t['epochs']} epochs, batch {t['batch']}, lr {t['lr']}, "
        f"weight decay {t['weight_decay']}, {t['threads']} thread(s)",
    )
    curve = doc["loss_curve"]
    info.add_row("loss", f"{curve[0]:.4f} -> {curve[-1]:.4f}")
    info.add_row("normaliser", f"[{doc['normaliser']['min']:.4g}, {doc['normaliser']['max']:.4g}]")
    info.add_row("ferlctl", doc["provenance"]["ferlctl_version"])
    out.print(info)


def apply_command(feature_dir: Path, states: Path, output: Path, *, clip: bool) -> None:
    """Evaluate a feature on every row of a states artefact."""
    import numpy as np
    import pyarrow as pa
    import torch

    from ferlctl.artefacts import provenance, read_table, write_table
    from ferlctl.errors import FeatureError
    from ferlctl.features.learn import load_feature

    feature = load_feature(feature_dir, clip=clip)
    table, _ = read_table(states, "states", ())
    missing = [c for c in feature.columns if c not in table.column_names]
    if missing:
        msg = f"{states}: lacks the feature's input column(s) {', '.join(missing[:5])}"
        raise FeatureError(msg)
    x = torch.as_tensor(np.column_stack([table.column(c).to_numpy() for c in feature.columns]), dtype=torch.float32)
    with torch.no_grad():
        raw = feature.module.raw(x)
        value = feature.module(x)
    keys = {k: table.column(k) for k in ("trace", "step") if k in table.column_names}
    result = pa.table({**keys, "value": pa.array(value.double().numpy()), "raw": pa.array(raw.double().numpy())})
    write_table(
        output,
        result,
        {
            "values": {"feature": str(feature_dir), "clip": clip},
            "provenance": provenance("apply", [feature_dir, states], {"clip": clip}),
        },
    )
    out.print(
        f"{output}: {result.num_rows} values, mean {float(value.mean()):.4f}, "
        f"range [{float(value.min()):.4f}, {float(value.max()):.4f}]"
    )


def testset_command(
    output: Path, *, scene: Path | None, robot: str | None, urdf: Path | None, count: int, seed: int, above_table: bool
) -> None:
    """Write an evaluation test set: uniform joint angles through the kinematics stage."""
    import pyarrow as pa

    from ferlctl.artefacts import provenance, write_table
    from ferlctl.evaluate.testset import make_testset
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.kinematics.states import robot_json
    from ferlctl.runtime import set_threads
    from ferlctl.scene import load_scene

    set_threads(1)
    model = RobotModel.load(robot, urdf)
    objects = load_scene(scene).objects if scene else {}
    x, layout = make_testset(model, objects, count, seed=seed, above_table=above_table)
    import numpy as np

    columns = {"trace": pa.array(np.zeros(len(x), np.int32)), "step": pa.array(np.arange(len(x), dtype=np.int32))}
    columns |= {c: pa.array(x[:, i]) for i, c in enumerate(layout.columns)}
    params = {
        "scene": str(scene) if scene else None,
        "robot": robot,
        "urdf": str(urdf) if urdf else None,
        "n": count,
        "seed": seed,
        "above_table": above_table,
    }
    meta = {
        "states": {
            "schema": "ferlctl.states",
            "schema_version": 1,
            "layout": layout.to_json(),
            "robot": robot_json(model),
            "dtype": "float64",
            "scene": {k: list(v) for k, v in objects.items()},
        },
        "testset": {"n": count, "seed": seed, "above_table": above_table, "angles": "uniform [0, 2pi)"},
        "provenance": provenance("testset", [p for p in (scene, urdf) if p], params),
    }
    write_table(output, pa.table(columns), meta)
    z = x[:, layout.columns.index(f"{layout.ee_frame}.z")]
    out.print(
        f"{output}: {len(x)} test states of {len(layout.columns)} columns, "
        f"{int((z > 0).sum())} with the end effector above the table"
    )


def evaluate_command(feature_dirs: list[Path], output: Path, *, gt: str, testset: Path, clip: bool) -> None:
    """Score features against a ground truth on a test set; write report.json and report.html."""
    import json

    from ferlctl.artefacts import atomic_directory, provenance, read_table
    from ferlctl.evaluate.scoring import TestSet, evaluate_features, feature_summary
    from ferlctl.evaluate.report import build_figures, render
    from ferlctl.groundtruth import resolve
    from ferlctl.runtime import set_threads

    set_threads(1)
    resolve(gt)
    table, meta = read_table(testset, "test set", ("states",))
    tests = TestSet.from_table(table, meta)
    with progress_bar("evaluating") as update:
        update("", 0, 1)
        results, truth, groups = evaluate_features(feature_dirs, gt, tests, clip=clip)
        figures = build_figures(results, truth, tests, gt, groups)
        update("", 1, 1)
    z = tests.column(f"{tests.layout.ee_frame}.z")
    report = {
        "schema": "ferlctl.report",
        "schema_version": 1,
        "ground_truth": gt,
        "clip": clip,
        "testset": {"path": str(testset), "states": len(tests.x), "above_table": int((z > 0).sum())},
        "features": [feature_summary(r) for r in results],
        "groups": groups,
        "provenance": provenance("evaluate", [testset, *feature_dirs], {"gt": gt, "clip": clip}),
    }
    with atomic_directory(output) as tmp:
        (tmp / "report.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
        (tmp / "report.html").write_text(render(report, figures))
    summary = Table(
        title=f"{gt}: {len(results)} feature(s) on {len(tests.x)} test states (clip {'on' if clip else 'off'})"
    )
    for column in ("traces", "features", "MSE", "MSE_norm", "MSE const 0", "MSE_norm above table"):
        summary.add_column(column, justify="right")
    for n, g in groups.items():
        a, b = g["all"], g["above_table"]
        summary.add_row(
            n,
            str(a["mse"]["n"]),
            f"{a['mse']['mean']:.4f} +- {a['mse']['sem']:.4f}",
            f"{a['mse_norm']['mean']:.4f} +- {a['mse_norm']['sem']:.4f}",
            f"{a['mse_zero']['mean']:.4f}",
            f"{b['mse_norm']['mean']:.4f}",
        )
    out.print(summary)
    out.print(f"report: {output / 'report.html'}")


def simulate_command(
    output: Path,
    *,
    gt: str,
    scene: Path | None,
    count: int,
    fmt: str,
    seed: int,
    robot: str | None,
    urdf: Path | None,
    order: str,
) -> None:
    """Simulate feature traces and write them as a recording with annotations."""
    import shutil
    import tempfile
    from pathlib import Path

    from ferlctl.kinematics.model import RobotModel
    from ferlctl.recordings.writers import Session, write_mcap, write_ros1, write_rosbag2
    from ferlctl.runtime import set_threads
    from ferlctl.scene import load_scene
    from ferlctl.simulate.traces import simulate_traces

    set_threads(1)
    model = RobotModel.load(robot, urdf)
    objects = load_scene(scene).objects if scene else {}
    traces = simulate_traces(model, objects, gt, count, seed=seed)
    if order == "increasing":
        traces = [t[::-1] for t in traces]
    from ferlctl import __version__
    from ferlctl.artefacts import sha256_path

    record = {
        "stage": "simulate traces",
        "ferlctl_version": __version__,
        "ground_truth": gt,
        "seed": str(seed),
        "traces": str(count),
        "order": order,
        "robot": model.source,
        "urdf_sha256": model.urdf_sha256,
        "scene": str(scene) if scene else "",
        "scene_sha256": sha256_path(scene) if scene else "",
    }
    session = Session(
        traces,
        model.joint_names,
        hold=5,
        order=order,
        provenance=record,
        objects=[{k: list(v) for k, v in objects.items()}] * len(traces),
    )
    output.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{output.name}.", dir=output.parent))
    try:
        target = staging / output.name
        if fmt == "ros1":
            write_ros1(target, session)
        elif fmt == "ros2":
            write_rosbag2(target, session)
        else:
            write_mcap(target, session)
        if output.is_dir():
            shutil.rmtree(output)
        elif output.exists():
            output.unlink()
        target.replace(output)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    lengths = [len(t) for t in traces]
    out.print(
        f"{output}: {len(traces)} simulated {gt} traces ({order}), {min(lengths)}-{max(lengths)} states each, "
        f"{fmt} with /ferl/annotations"
    )
