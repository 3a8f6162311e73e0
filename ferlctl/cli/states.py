"""``ferlctl states`` (traces -> raw states) and ``ferlctl kinematics check`` (a URDF against recorded frames)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ferlctl.cli.options import (
    BaseOption,
    EeOption,
    ForceOption,
    OutputFile,
    RobotOption,
    UrdfOption,
    claim,
    parameters,
)
from ferlctl.vocabulary import Precision


def states(
    traces: Annotated[Path, typer.Argument(metavar="TRACES", help="Traces Parquet from `ferlctl ingest`.")],
    output: OutputFile,
    robot: RobotOption = None,
    urdf: UrdfOption = None,
    base: BaseOption = None,
    ee: EeOption = None,
    scene: Annotated[
        Path | None, typer.Option(metavar="FILE", help="Scene YAML; per-trace objects of the traces win.")
    ] = None,
    dtype: Annotated[
        Precision, typer.Option(help="Precision of the kinematics and the stored states.")
    ] = Precision.float64,
    threads: Annotated[int, typer.Option(metavar="N", help="torch threads (1 is fastest for these tensors).")] = 1,
    force: ForceOption = False,
) -> None:
    """Forward kinematics from a URDF: joint angles -> the paper's raw state (angles, frames, objects)."""
    recorded = parameters(locals(), exclude=("traces", "force"))
    from ferlctl.artefacts import provenance, read_table, write_table
    from ferlctl.cli import display
    from ferlctl.runtime import set_threads
    from ferlctl.scene import load_scene

    claim(output, "ferlctl.states", [traces, urdf, scene], force=force)
    from ferlctl.kinematics.layout import StateLayout
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.kinematics.states import build_states

    set_threads(threads)
    table, meta = read_table(traces, "traces", "traces")
    model = RobotModel.load(robot, urdf, base=base, ee=ee)
    for note in model.notes:
        display.note(note)
    with display.progress_bar("") as bar:
        result = build_states(
            table, meta, model, load_scene(scene) if scene else None, where=str(traces), dtype=dtype, progress=bar
        )
    inputs = [traces] + ([urdf] if urdf else []) + ([scene] if scene else [])
    write_table(output, result.table, {**result.metadata, "provenance": provenance("states", inputs, recorded)})
    layout = result.metadata["states"]["layout"]
    display.table(
        f"{output}: {result.table.num_rows} raw states of {len(layout['columns'])} columns",
        ("group", "columns", "first .. last"),
        (
            (name, str(len(cols)), f"{cols[0]} .. {cols[-1]}" if cols else "-")
            for name, cols in layout["groups"].items()
        ),
        right=("columns",),
    )
    display.out.print(
        f"robot: {model.name} ({model.source}), end effector {model.ee_frame}, objects: "
        f"{', '.join(layout['objects']) or 'none'}"
    )
    derived = StateLayout.from_json(layout).derived_groups
    if derived:
        sizes = ", ".join(f"{name} ({len(columns)})" for name, columns in derived.items())
        display.out.print(f"derived groups (computed when selected): {sizes}")


def kinematics_check(
    against: Annotated[
        list[Path],
        typer.Option("--against", metavar="FILE", help="Recorded frames: FERL .npz arrays or a states Parquet."),
    ],
    robot: RobotOption = None,
    urdf: UrdfOption = None,
    base: BaseOption = None,
    ee: EeOption = None,
    dtype: Annotated[Precision, typer.Option(help="Precision of the model's kinematics.")] = Precision.float64,
    tolerance: Annotated[float | None, typer.Option(metavar="ERR", help="Exit 1 when any error exceeds this.")] = None,
) -> None:
    """Per-frame error of a URDF against recorded frames: calibrate a robot model."""
    import numpy as np
    import torch

    from ferlctl.cli import display
    from ferlctl.errors import KinematicsError
    from ferlctl.kinematics.check import check_against, check_tolerance, load_recorded_frames
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.runtime import set_threads

    check_tolerance(tolerance)
    set_threads(1)
    model = RobotModel.load(robot, urdf, base=base, ee=ee)
    for note in model.notes:
        display.note(note)
    recorded = np.concatenate([load_recorded_frames(p, model) for p in against])
    errors = check_against(model, recorded, getattr(torch, dtype))
    display.table(
        f"{model.source} vs {len(recorded)} recorded states ({dtype})",
        ("frame", "max |rotation error|", "max |position error| (m)"),
        ((e.frame, f"{e.rotation:.2e}", f"{e.position:.2e}") for e in errors),
        right=("max |rotation error|", "max |position error| (m)"),
    )
    worst = max(max(e.rotation, e.position) for e in errors)
    display.out.print(f"worst error: {worst:.2e}")
    if tolerance is not None and worst > tolerance:
        raise KinematicsError(f"worst frame error {worst:.2e} exceeds it", parameter="tolerance", value=tolerance)
