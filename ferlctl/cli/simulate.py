"""``ferlctl simulate traces``: a simulated teacher's feature traces, written as a real recording."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ferlctl.cli.evaluate import GtOption
from ferlctl.cli.options import ForceOption, RobotOption, SceneOption, UrdfOption, claim
from ferlctl.vocabulary import Format, Moves, Order


def simulate_traces(
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="PATH", help="Recording to write (a directory for ros2).")
    ],
    gt: GtOption,
    scene: SceneOption = None,
    count: Annotated[
        int | None, typer.Option("-n", metavar="N", help="Number of traces (default 20; with --starts, all of them).")
    ] = None,
    fmt: Annotated[Format, typer.Option("--format", help="Container to write.")] = Format.mcap,
    seed: Annotated[int, typer.Option(metavar="SEED", help="Seed of starts, noise and violations.")] = 0,
    robot: RobotOption = None,
    urdf: UrdfOption = None,
    order: Annotated[
        Order, typer.Option(help="Write traces high->low (decreasing, the paper's protocol) or low->high.")
    ] = Order.decreasing,
    moves: Annotated[
        Moves,
        typer.Option(help="Steepest descent in joint angles, or in the end effector's pose (a hand guiding the arm)."),
    ] = Moves.joint,
    starts: Annotated[
        Path | None,
        typer.Option(
            metavar="FILE",
            help="Start the traces at these configurations (suggest-starts output by rank, or a states or pairs "
            "Parquet's joint columns); the teacher then rates each trace's start and end.",
        ),
    ] = None,
    force: ForceOption = False,
) -> None:
    """Simulate a person giving feature traces (gradient of the ground truth plus noise), as a real recording.

    A scene's ``per_trace`` section moves its objects between traces (ranges or lists, schemas/scene.md);
    each trace's positions are written into its trace_start annotation, where ingest reads them.
    """
    from ferlctl.cli import display
    from ferlctl.runtime import set_threads
    from ferlctl.scene import load_scene

    claim(output, "ferlctl.recording", [scene, urdf, starts], force=force)
    from ferlctl.features.suggest import read_starts
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.simulate.traces import TeacherStyle, simulate_recording

    set_threads(1)
    model = RobotModel.load(robot, urdf)
    loaded = load_scene(scene) if scene else None
    style = TeacherStyle(moves=moves)
    given = read_starts(starts, model.joint_names, count) if starts is not None else None
    result = simulate_recording(
        output,
        model,
        loaded,
        gt,
        20 if count is None else count,
        seed=seed,
        fmt=fmt,
        order=order,
        style=style,
        starts=given,
    )
    lengths = [len(t) for t in result.traces]
    display.out.print(
        f"{output}: {len(lengths)} simulated {gt} traces ({order}), {min(lengths)}-{max(lengths)} states each, "
        f"{fmt} with /ferl/annotations" + (f"; started at {starts}, start and end rated" if starts else "")
    )
    for name in loaded.per_trace if loaded else ():
        where = [o[name] for o in result.objects]
        spans = ", ".join(
            f"{axis} {min(p[i] for p in where):.2f}..{max(p[i] for p in where):.2f}" for i, axis in enumerate("xyz")
        )
        display.out.print(f"{name}: {len(set(where))} position(s) across the traces ({spans}), in the annotations")
