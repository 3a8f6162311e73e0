"""``ferlctl simulate``: the simulated teachers (traces, pushes, demonstrations), each written as a real recording."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ferlctl.cli.evaluate import GtOption
from ferlctl.cli.options import ForceOption, RobotOption, SceneOption, UrdfOption, claim, seed_option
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
    seed: Annotated[int, seed_option("Seed of starts, noise and violations.")] = 0,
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


def simulate_corrections(
    output: Annotated[Path, typer.Option("-o", "--output", metavar="DIR", help="Folder of correction recordings.")],
    task: Annotated[
        int, typer.Option(metavar="1|2|3", help="The paper's task: 1 laptop, 2 table, 3 proxemics unknown.")
    ],
    scene: SceneOption = None,
    count: Annotated[int, typer.Option("-n", metavar="N", help="Number of pushes (one recording each).")] = 3,
    seed: Annotated[int, seed_option("Seed of the pairs and the pushes.")] = 0,
    fmt: Annotated[Format, typer.Option("--format", help="Container to write.")] = Format.mcap,
    force: ForceOption = False,
) -> None:
    """A simulated person pushes the robot toward the true reward; writes recordings and both rewards."""
    from ferlctl.artefacts import provenance, staged_path, write_json
    from ferlctl.cli import display
    from ferlctl.runtime import set_threads
    from ferlctl.scene import Scene, load_scene

    claim(output, "ferlctl.corrections", [scene], force=force)
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.reward.tasks import initial_reward, true_reward
    from ferlctl.reward.terms import write_reward
    from ferlctl.simulate.corrections import simulate_corrections as run
    from ferlctl.tasks import TASKS

    set_threads(1)
    loaded = load_scene(scene) if scene else Scene({})
    with staged_path(output) as target:
        pushes = run(target, RobotModel.load(None, None), loaded, task, count, seed=seed, fmt=fmt)
        write_reward(target / "initial.json", initial_reward(TASKS[task]))
        write_reward(target / "truth.json", true_reward(TASKS[task]))
        manifest = {
            "schema": "ferlctl.corrections",
            "recordings": sorted(p.name for p in target.iterdir() if p.name.startswith("correction-")),
            "provenance": provenance(
                "simulate corrections", [p for p in (scene,) if p], {"task": task, "n": count, "seed": seed}
            ),
        }
        write_json(target / "corrections.json", manifest)
    display.out.print(
        f"{output}: {len(pushes)} correction recording(s) of task {task}; the robot's reward initial.json, "
        "the person's truth.json"
    )


def simulate_demos(
    output: Annotated[Path, typer.Option("-o", "--output", metavar="PATH", help="Recording to write.")],
    task: Annotated[int, typer.Option(metavar="1|2|3", help="The paper's task whose true reward is demonstrated.")],
    scene: SceneOption = None,
    count: Annotated[int, typer.Option("-n", metavar="N", help="Number of demonstrations.")] = 10,
    seed: Annotated[int, seed_option("Seed of pairs and noise.")] = 0,
    fmt: Annotated[Format, typer.Option("--format", help="Container to write.")] = Format.mcap,
    force: ForceOption = False,
) -> None:
    """Near-optimal demonstrations under a task's true reward (the planner with restarts and noise)."""
    from ferlctl.artefacts import staged_path
    from ferlctl.cli import display
    from ferlctl.runtime import set_threads
    from ferlctl.scene import Scene, load_scene

    claim(output, "ferlctl.recording", [scene], force=force)
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.simulate.demos import simulate_demos as run

    set_threads(1)
    with staged_path(output) as target:
        made = run(
            target,
            RobotModel.load(None, None),
            load_scene(scene) if scene else Scene({}),
            task,
            count,
            seed=seed,
            fmt=fmt,
        )
    display.out.print(f"{output}: {len(made.demos)} demonstrations of task {task}; ingest with --kind demos")
