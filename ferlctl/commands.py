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
    out.print(f"joints: {', '.join(result.dataset['joints'])}; order: {opts.order}; time: {opts.time}")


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
