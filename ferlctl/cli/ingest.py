"""``ferlctl ingest``: recordings -> a traces Parquet, or a correction recording -> a corrections Parquet."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ferlctl.cli.options import (
    ForceOption,
    OutputFile,
    SceneOption,
    claim,
    csv_list,
    parameters,
    parse_fields,
    parse_floats,
)
from ferlctl.errors import UsageError
from ferlctl.recordings.options import CorrectionOptions, IngestOptions
from ferlctl.vocabulary import Format, Kind, Order, TimeBasis, Units

if TYPE_CHECKING:
    import pyarrow as pa

_DEFAULTS = IngestOptions()
_CORRECTIONS = CorrectionOptions()
#: Options that shape traces and demos only, and those that shape corrections only.
_TRACES_ONLY = ("joints", "fields", "units", "time", "segments", "trim", "order", "scene", "salvage")
_CORRECTIONS_ONLY = ("plan_topic", "baseline", "epsilon")


def _check_kind(kind: Kind, given: dict[str, object]) -> None:
    """Refuse options that do not apply to the kind of recording being ingested."""
    defaults = {
        **vars(_DEFAULTS),
        "joints": None,
        "fields": None,
        "plan_topic": None,
        "baseline": None,
        "epsilon": None,
    }
    foreign = _TRACES_ONLY if kind is Kind.corrections else _CORRECTIONS_ONLY
    for name in foreign:
        if given[name] != defaults[name]:
            where = "traces and demos" if kind is Kind.corrections else "corrections"
            raise UsageError(f"applies to {where}, not {kind}", parameter=name, value=given[name])


def ingest(
    inputs: Annotated[
        list[Path],
        typer.Argument(
            metavar="INPUT",
            help="ROS1 .bag files, rosbag2 directories, .mcap files, or folders of them (one trace per file).",
            show_default=False,
        ),
    ],
    output: OutputFile,
    fmt: Annotated[
        Format | None, typer.Option("--format", help="Force the container format (default: detected from content).")
    ] = _DEFAULTS.fmt,
    topic: Annotated[
        str | None, typer.Option(metavar="TOPIC", help="Joint topic (default: the only joint-like topic).")
    ] = _DEFAULTS.topic,
    joints: Annotated[
        str | None, typer.Option(metavar="NAMES", help="Comma-separated joint names to keep, in this order.")
    ] = None,
    fields: Annotated[
        str | None,
        typer.Option(metavar="SPEC", help="Numeric fields read as joints: joint1=j2s7s300_joint_1,joint2=...."),
    ] = None,
    units: Annotated[Units, typer.Option(help="Angle units; auto trusts only types that say so.")] = _DEFAULTS.units,
    time: Annotated[
        TimeBasis, typer.Option(help="Timestamp that segmentation uses: log (record time) or header stamp.")
    ] = _DEFAULTS.time,
    annotations: Annotated[
        str | None,
        typer.Option(
            metavar="TOPIC", help="String topic of trace_start/trace_end JSON events (default: a */annotations topic)."
        ),
    ] = _DEFAULTS.annotations,
    segments: Annotated[
        Path | None,
        typer.Option(
            metavar="CSV",
            help="Segments file: trace,start_ns,end_ns[,start_label,end_label][,<object>_x,_y,_z]; bounds inclusive.",
        ),
    ] = _DEFAULTS.segments,
    trim: Annotated[
        float,
        typer.Option(metavar="RAD", help="Drop end samples whose joint-space step is below this; 0 keeps all."),
    ] = _DEFAULTS.trim,
    kind: Annotated[
        Kind,
        typer.Option(
            help="traces: feature traces for learn-feature; demos: task demonstrations for rewards; corrections: "
            "pushes while a plan executes, for correct (schemas/corrections.md)."
        ),
    ] = _DEFAULTS.kind,
    order: Annotated[
        Order | None,
        typer.Option(
            help="Feature value along each trace: increasing (low->high, the public FERL data) or decreasing "
            "(high->low, the paper's prose). Default: as the annotations state, else increasing."
        ),
    ] = _DEFAULTS.order,
    scene: SceneOption = None,
    plan_topic: Annotated[
        str | None,
        typer.Option(
            metavar="TOPIC",
            help=f"Corrections: JointTrajectory topic of the executed plans (default {_CORRECTIONS.plan_topic}).",
        ),
    ] = None,
    baseline: Annotated[
        str | None,
        typer.Option(
            metavar="N,...",
            help="Corrections: sensed-torque bias per joint, N m (default: the session annotation's, else 0).",
        ),
    ] = None,
    epsilon: Annotated[
        str | None,
        typer.Option(
            metavar="N,...",
            help="Corrections: push threshold on |effort - baseline| per joint, N m (default: the authors' "
            + ",".join(f"{e:g}" for e in _CORRECTIONS.epsilon)
            + ").",
        ),
    ] = None,
    salvage: Annotated[
        bool, typer.Option("--salvage", help="Read a damaged or truncated recording as far as it is intact.")
    ] = _DEFAULTS.salvage,
    force: ForceOption = False,
) -> None:
    """Turn ROS1/ROS2 bags and MCAP files into a Parquet traces dataset (or a correction into pushes)."""
    recorded = parameters(locals(), exclude=("inputs", "force"))
    from ferlctl.artefacts import provenance, write_table
    from ferlctl.cli import display
    from ferlctl.recordings.ingest_stage import ingest as run_ingest
    from ferlctl.scene import load_scene

    _check_kind(kind, recorded)
    claim(output, "ferlctl.ingest", [*inputs, segments, scene], force=force)
    if kind is Kind.corrections:
        corrections = CorrectionOptions(
            topic=topic,
            plan_topic=plan_topic or _CORRECTIONS.plan_topic,
            annotations=annotations or _CORRECTIONS.annotations,
            baseline=parse_floats(baseline, "baseline"),
            epsilon=parse_floats(epsilon, "epsilon") or _CORRECTIONS.epsilon,
            fmt=fmt,
        )
        _ingest_corrections(inputs, output, corrections, recorded)
        return
    options = IngestOptions(
        fmt=fmt,
        topic=topic,
        joints=csv_list(joints),
        fields=parse_fields(fields),
        units=units,
        time=time,
        annotations=annotations,
        segments=segments,
        trim=trim,
        kind=kind,
        order=order,
        scene=load_scene(scene) if scene else None,
        salvage=salvage,
    )
    with display.progress_bar("reading") as bar:
        result = run_ingest(inputs, options, bar)
    meta = {
        "dataset": result.dataset,
        "traces": result.traces,
        "provenance": provenance("ingest", result.inputs, recorded),
    }
    write_table(output, result.table, meta)
    for text in result.notes:
        display.note(text)
    display.table(
        f"{output}: {len(result.traces)} {kind}, {result.table.num_rows} states",
        ("trace", "source", "states", "duration (s)", "trimmed"),
        (
            (
                str(t["trace"]),
                f"{Path(t['source']).name}#{t['source_trace']}",
                str(t["states"]),
                f"{t['duration_s']:.1f}",
                f"{t['trimmed_start']}+{t['trimmed_end']}",
            )
            for t in result.traces
        ),
        right=("trace", "states", "duration (s)", "trimmed"),
    )
    dataset = result.dataset
    order_text = f"; order: {dataset['order']} (from {dataset['order_source']})" if kind is Kind.traces else ""
    display.out.print(f"joints: {', '.join(dataset['joints'])}{order_text}; time: {time}")


def _ingest_corrections(
    inputs: list[Path], output: Path, options: CorrectionOptions, recorded: dict[str, object]
) -> None:
    """``ingest --kind corrections``: one correction recording -> the corrections Parquet."""
    from ferlctl.artefacts import provenance, write_table
    from ferlctl.cli import display
    from ferlctl.recordings.corrections_parquet import corrections_artefact

    if len(inputs) != 1 or (inputs[0].is_dir() and not (inputs[0] / "metadata.yaml").is_file()):
        msg = f"{', '.join(map(str, inputs))}: ingest one correction recording at a time, not a folder or a list"
        raise UsageError(msg)
    artefact = corrections_artefact(inputs[0], options)
    meta = {
        "corrections": artefact.facts,
        "plans": artefact.plans,
        "provenance": provenance("ingest", artefact.inputs, recorded),
    }
    write_table(output, artefact.table, meta)
    joints = artefact.facts["joints"]
    display.table(
        f"{output}: {artefact.facts['push_count']} push(es), {artefact.facts['sample_count']} torque samples",
        ("push", "plan", "from (s)", "to (s)", "samples", "max |u_H| (N m)"),
        _push_rows(artefact.table, joints),
        right=("push", "plan", "from (s)", "to (s)", "samples", "max |u_H| (N m)"),
    )
    baseline = ", ".join(f"{b:.3g}" for b in artefact.facts["baseline"])
    display.out.print(f"joints: {', '.join(joints)}; u_H = effort - baseline ({baseline} N m)")


def _push_rows(table: pa.Table, joints: list[str]) -> list[tuple[str, ...]]:
    """One summary row per push of a corrections table: its plan, time span, samples and largest torque."""
    import numpy as np

    push, plan, times = (table[c].to_numpy() for c in ("push", "plan", "time_s"))
    torques = np.abs(np.stack([table[j].to_numpy() for j in joints], 1))
    rows: list[tuple[str, ...]] = []
    for label in np.unique(push).tolist():
        run = push == label
        owner = int(plan[run][0])
        rows.append(
            (
                str(label),
                "-" if owner < 0 else str(owner),
                f"{times[run].min():.2f}",
                f"{times[run].max():.2f}",
                str(int(run.sum())),
                f"{torques[run].max():.3g}",
            )
        )
    return rows
