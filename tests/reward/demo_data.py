"""Demonstration Parquets for the IRL tests: recordings written and ingested as a lab's would be."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ferlctl.artefacts import provenance, write_table
from ferlctl.recordings.ingest_stage import ingest
from ferlctl.recordings.options import IngestOptions
from ferlctl.recordings.writers import Session, write_mcap
from ferlctl.vocabulary import Kind

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.scene import Objects


def ingest_demos(recording: Path, output: Path) -> Path:
    """``ingest --kind demos`` of one recording into a demos traces Parquet."""
    result = ingest([recording], IngestOptions(kind=Kind.demos))
    write_table(
        output,
        result.table,
        {"dataset": result.dataset, "traces": result.traces, "provenance": provenance("ingest", [], {})},
    )
    return output


def write_demos(directory: Path, trajectories: list[np.ndarray], names: list[str], objects: Objects) -> Path:
    """Trajectories (n_i, J) recorded as MCAP demonstrations in a scene and ingested."""
    directory.mkdir(parents=True, exist_ok=True)
    scene = {k: list(v) for k, v in objects.items()}
    session = Session(list(trajectories), names, hold=3, objects=[scene] * len(trajectories))
    write_mcap(directory / "demos.mcap", session)
    return ingest_demos(directory / "demos.mcap", directory / "demos.parquet")
