"""Valid artefacts of every kind, made with the real commands from the embedded bag, once per test session.

Each artefact is built on first use (with what it needs before it) into one folder shared by the session's
xdist workers: a file lock makes the first worker build it and the others wait for it.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

from filelock import FileLock

from tests.conftest import ROOT
from tests.properties.runner import invoke

SCENE = ROOT / "examples" / "scenes" / "laptop.yaml"
BAG = ROOT / "examples" / "teaching_session.bag"
LEARN = ("--subspace", "positions", "--epochs", "1")

#: Artefact name -> (file or folder name, what it needs first, how to make it from a folder of the needed ones).
Recipe = tuple[str, tuple[str, ...], Callable[[Path, Path], tuple[object, ...]]]
RECIPES: dict[str, Recipe] = {
    "traces": ("traces.parquet", (), lambda d, o: ("ingest", d / "session.bag", "--scene", SCENE, "-o", o)),
    "states": ("states.parquet", ("traces",), lambda d, o: ("states", d / "traces.parquet", "-o", o)),
    "feature": ("feature", ("states",), lambda d, o: ("learn-feature", d / "states.parquet", *LEARN, "-o", o)),
    "ensemble": (
        "ensemble",
        ("states",),
        lambda d, o: ("learn-feature", d / "states.parquet", *LEARN, "--seeds", "0-1", "-o", o),
    ),
    "subspace": (
        "subspace.json",
        ("states",),
        lambda d, o: (
            "select-subspace",
            d / "states.parquet",
            "--selection-epochs",
            "1",
            "--candidates",
            "positions,ee_xy",
            "-o",
            o,
        ),
    ),
    "testset": ("testset.parquet", (), lambda d, o: ("testset", "--scene", SCENE, "-n", "64", "--seed", "0", "-o", o)),
    "pairs": ("pairs.parquet", (), lambda d, o: ("pairs", "-n", "2", "--seed", "0", "-o", o)),
    "reward": (
        "reward.json",
        ("feature",),
        lambda d, o: ("reward", "init", "--term", "table=1", "--term", f"{d / 'feature'}=1", "-o", o),
    ),
    "plans": (
        "plans.parquet",
        ("reward", "pairs"),
        lambda d, o: (
            "plan",
            d / "reward.json",
            "--scene",
            SCENE,
            "--pairs",
            d / "pairs.parquet",
            "--iterations",
            "1",
            "-o",
            o,
        ),
    ),
    "starts": (
        "starts.parquet",
        ("ensemble", "testset"),
        lambda d, o: ("suggest-starts", d / "ensemble", "--candidates", d / "testset.parquet", "-k", "2", "-o", o),
    ),
    "demos-recording": (
        "demos.mcap",
        (),
        lambda d, o: ("simulate", "demos", "--task", "1", "--scene", SCENE, "-n", "2", "-o", o),
    ),
    "demos": (
        "demos.parquet",
        ("demos-recording",),
        lambda d, o: ("ingest", d / "demos.mcap", "--kind", "demos", "-o", o),
    ),
    "pushes": (
        "pushes",
        (),
        lambda d, o: ("simulate", "corrections", "--task", "1", "--scene", SCENE, "-n", "1", "-o", o),
    ),
    "corrections": (
        "corrections.parquet",
        ("pushes",),
        lambda d, o: ("ingest", d / "pushes" / "correction-0.mcap", "--kind", "corrections", "-o", o),
    ),
    "irl": (
        "irl",
        ("demos",),
        lambda d, o: ("irl", d / "demos.parquet", "--known", "table", "--scene", SCENE, "--iterations", "1", "-o", o),
    ),
    "report": (
        "report",
        ("feature", "testset"),
        lambda d, o: ("evaluate", d / "feature", "--gt", "laptop", "--testset", d / "testset.parquet", "-o", o),
    ),
}


class Chain:
    """The session's artefacts: ``chain.path("states")`` builds what it needs, once, and returns the path."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)

    def path(self, name: str) -> Path:
        """The artefact ``name``, made with its recipe's command if no worker has made it yet."""
        filename, needs, command = RECIPES[name]
        target = self.folder / filename
        for need in needs:
            self.path(need)
        with FileLock(str(self.folder / f".{name}.lock")):
            if not (self.folder / f".{name}.done").exists():
                if name == "traces":
                    shutil.copy(BAG, self.folder / "session.bag")
                result = invoke(*command(self.folder, target))
                assert result.code == 0, (name, result.stderr)
                (self.folder / f".{name}.done").touch()
        return target
