"""Fixtures of the teaching page's tests: a free port and a served session."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from ferlctl.kinematics import RobotModel
from ferlctl.scene import Scene, load_scene
from ferlctl.teach import Served, TeachSession, make_tasks, serve
from ferlctl.teach.meshes import LinkMesh
from ferlctl.vocabulary import Order

ROOT = Path(__file__).resolve().parents[2]
LAPTOP = ROOT / "examples" / "scenes" / "laptop.yaml"


def free_port() -> int:
    """A port nothing listens on right now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
        return port


def start(
    folder: Path,
    tasks: list[str],
    *,
    practice: str | None = None,
    clock: bool = True,
    model: RobotModel | None = None,
    meshes: list[LinkMesh] | None = None,
) -> Served:
    """The laptop scene's teaching page for a session in ``folder`` (the embedded JACO2 unless ``model``)."""
    scene: Scene = load_scene(LAPTOP)
    chosen = make_tasks(tasks, practice)
    session = TeachSession.open(
        folder, model or RobotModel.load(), scene.objects, Order.decreasing, str(LAPTOP), [t.name for t in chosen]
    )
    return serve(session, scene, chosen, host="127.0.0.1", port=free_port(), clock=clock, meshes=meshes)


@pytest.fixture
def served(tmp_path: Path) -> Iterator[Served]:
    """A running page teaching laptop, with its recording clock."""
    page = start(tmp_path / "session", ["laptop"])
    yield page
    page.stop()
