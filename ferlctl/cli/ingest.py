"""``ferlctl ingest``: recordings -> a traces Parquet."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ferlctl.cli.options import ForceOption, OutputFile, SceneOption, claim, csv_list, parameters, parse_fields
from ferlctl.recordings.options import IngestOptions
from ferlctl.vocabulary import Format, Kind, Order, TimeBasis, Units

_DEFAULTS = IngestOptions()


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
        typer.Option(help="traces: feature traces for learn-feature; demos: task demonstrations for rewards."),
    ] = _DEFAULTS.kind,
    order: Annotated[
        Order | None,
        typer.Option(
            help="Feature value along each trace: increasing (low->high, the public FERL data) or decreasing "
            "(high->low, the paper's prose). Default: as the annotations state, else increasing."
        ),
    ] = _DEFAULTS.order,
    scene: SceneOption = None,
    salvage: Annotated[
        bool, typer.Option("--salvage", help="Read a damaged or truncated recording as far as it is intact.")
    ] = _DEFAULTS.salvage,
    force: ForceOption = False,
) -> None:
    """Turn ROS1/ROS2 bags and MCAP files into a Parquet traces dataset."""
    recorded = parameters(locals(), exclude=("inputs", "force"))
    from ferlctl.artefacts import provenance, write_table
    from ferlctl.cli import display
    from ferlctl.recordings.dataset import ingest as run_ingest
    from ferlctl.scene import load_scene

    claim(output, "ferlctl.ingest", [*inputs, segments, scene], force=force)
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
