"""``ferlctl teach``: the user study's interface in the browser (drag the arm, record traces, learn, ask)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ferlctl.cli.options import RobotOption, SceneOption, UrdfOption, typed_ground_truth
from ferlctl.vocabulary import Order


def teach(
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="DIR", help="Session folder (an existing one is continued).")
    ],
    scene: SceneOption = None,
    robot: RobotOption = None,
    urdf: UrdfOption = None,
    task: Annotated[
        list[str] | None,
        typer.Option("--task", metavar="NAME", help="Feature to teach (repeat; default table, laptop, proxemics)."),
    ] = None,
    practice: Annotated[
        str | None,
        typer.Option(
            metavar="GT",
            help="Familiarisation task first: a ground truth (e.g. human) shown beside the learned one.",
            callback=typed_ground_truth,
        ),
    ] = None,
    order: Annotated[
        Order,
        typer.Option(help="Direction of every trace: decreasing (high->low, the paper's protocol) or increasing."),
    ] = Order.decreasing,
    host: Annotated[
        str, typer.Option(metavar="ADDRESS", help="Address to serve on (0.0.0.0 opens it to the network).")
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option(metavar="PORT", help="Port to serve on.")] = 8080,
) -> None:
    """Serve a page where a person drags the robot to give feature traces, learns features and is asked for
    starts; every saved trace is on disk at once, as <task>.mcap in the session folder."""
    import threading

    from ferlctl.cli import display
    from ferlctl.groundtruth import resolve
    from ferlctl.kinematics import RobotModel
    from ferlctl.runtime import set_threads
    from ferlctl.scene import load_scene
    from ferlctl.teach import DEFAULT_TASKS, TeachSession, check_port, load_meshes, make_tasks, serve

    loaded = load_scene(scene) if scene else None
    model = RobotModel.load(robot, urdf)
    meshes = load_meshes(model)
    if practice is not None:
        resolve(practice)
    check_port(host, port)
    tasks = make_tasks(list(task or DEFAULT_TASKS), practice)
    session = TeachSession.open(
        output, model, loaded.objects if loaded else {}, order, str(scene) if scene else None, [t.name for t in tasks]
    )
    set_threads(1)
    served = serve(session, loaded, tasks, host=host, port=port, meshes=meshes)
    try:  # from here on Ctrl-C (or SIGTERM) stops the page and keeps the session
        display.out.print(f"teaching page: {served.url} (session {output}; Ctrl-C to stop)")
        threading.Event().wait()
    except KeyboardInterrupt:
        served.stop()
        saved = sum(len(t.traces) for t in session.tasks.values())
        display.out.print(f"stopped; {saved} saved trace(s) in {output}")
