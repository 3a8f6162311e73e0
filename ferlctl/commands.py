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
