"""A teaching session on disk: what was saved, per task, so a closed tab or a crash loses nothing.

``session.json`` holds the saved traces (joint angles as JSON floats, which round-trip exactly), their
ratings and the session's facts; each task's traces are also written as a real recording,
``<task>.mcap`` (JointState on /joint_states, trace_start/trace_end annotations with the order, the
labels and the scene's objects), so ``ferlctl ingest`` reads it as any lab's recording. Both are
rewritten atomically on every save or discard.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl import __version__
from ferlctl.artefacts import read_json, staged_path, write_json
from ferlctl.errors import UsageError
from ferlctl.recordings import Session, write_mcap
from ferlctl.vocabulary import Order

if TYPE_CHECKING:
    from ferlctl.kinematics import RobotModel
    from ferlctl.scene import Objects

SESSION_SCHEMA = "ferlctl.teach-session"
SESSION_FILE = "session.json"
RATE_HZ = 10.0  # samples per second while recording, and the recording's timeline


@dataclass
class TaskTraces:
    """The saved traces of one task, with optional (start, end) ratings on the 0-10 scale."""

    traces: list[np.ndarray] = field(default_factory=list)
    ratings: list[tuple[float, float] | None] = field(default_factory=list)


@dataclass
class TeachSession:
    """A session folder: its facts (robot, objects, order) and every task's saved traces."""

    folder: Path
    model: RobotModel
    objects: Objects
    order: Order
    scene_source: str | None
    tasks: dict[str, TaskTraces]
    rate_hz: float = RATE_HZ

    @classmethod
    def open(
        cls, folder: Path, model: RobotModel, objects: Objects, order: Order, scene_source: str | None, tasks: list[str]
    ) -> TeachSession:
        """The session in ``folder``: continued when it holds one taught on this robot and scene, else new."""
        path = folder / SESSION_FILE
        saved: dict[str, TaskTraces] = {name: TaskTraces() for name in tasks}
        if folder.is_file() or (folder.is_dir() and any(folder.iterdir()) and not path.exists()):
            msg = f"{folder}: not a teaching session folder; give a new or empty folder, or a session's"
            raise UsageError(msg)
        if path.exists():
            document = read_json(path, "teaching session", "session")
            if document.get("urdf_sha256") != model.urdf_sha256:
                msg = f"{path}: the session was taught on another robot ({document.get('robot')})"
                raise UsageError(msg)
            if {k: tuple(v) for k, v in document["objects"].items()} != dict(objects):
                msg = f"{path}: the session's objects are not the scene's; continue it with its scene"
                raise UsageError(msg)
            if document["order"] != str(order):
                msg = f"{path}: the session was taught {document['order']}; continue it with that order"
                raise UsageError(msg, parameter="order", value=str(order))
            for name, entry in document["tasks"].items():
                saved[name] = TaskTraces(
                    [np.asarray(t, dtype=np.float64) for t in entry["traces"]],
                    [None if r is None else (float(r[0]), float(r[1])) for r in entry["ratings"]],
                )
        session = cls(folder, model, objects, order, scene_source, saved)
        session.write()
        return session

    def document(self) -> dict[str, Any]:
        """session.json's content."""
        return {
            "schema": SESSION_SCHEMA,
            "schema_version": 1,
            "ferlctl_version": __version__,
            "robot": self.model.source,
            "urdf_sha256": self.model.urdf_sha256,
            "joints": self.model.joint_names,
            "scene": self.scene_source,
            "objects": {k: list(v) for k, v in self.objects.items()},
            "order": str(self.order),
            "rate_hz": self.rate_hz,
            "tasks": {
                name: {
                    "traces": [t.tolist() for t in entry.traces],
                    "ratings": [list(r) if r else None for r in entry.ratings],
                }
                for name, entry in self.tasks.items()
            },
        }

    def recording(self, task: str) -> Path:
        """Where a task's traces are recorded."""
        return self.folder / f"{task}.mcap"

    def write(self) -> None:
        """session.json, atomically (recordings are written by ``save`` and ``discard``)."""
        write_json(self.folder / SESSION_FILE, self.document())

    def save(self, task: str, trace: np.ndarray, rating: tuple[float, float] | None) -> int:
        """Add a trace (n, J) with an optional (start, end) rating; returns how many the task holds."""
        if rating is not None and not all(0.0 <= r <= 10.0 for r in rating):
            raise UsageError("ratings are on the 0-10 scale", parameter="rating", value=list(rating))
        entry = self.tasks[task]
        entry.traces.append(np.asarray(trace, dtype=np.float64))
        entry.ratings.append(rating)
        self._publish(task)
        return len(entry.traces)

    def discard(self, task: str, index: int) -> None:
        """Remove a saved trace (the last with -1) and rewrite the task's recording."""
        entry = self.tasks[task]
        del entry.traces[index], entry.ratings[index]
        self._publish(task)

    def _publish(self, task: str) -> None:
        entry = self.tasks[task]
        target = self.recording(task)
        if entry.traces:
            labels = [(None, None) if r is None else (r[0] / 10, r[1] / 10) for r in entry.ratings]
            session = Session(
                entry.traces,
                self.model.joint_names,
                rate_hz=self.rate_hz,
                start_labels=[s for s, _ in labels],
                end_labels=[e for _, e in labels],
                objects=[{k: list(v) for k, v in self.objects.items()}] * len(entry.traces),
                order=str(self.order),
                provenance={
                    "stage": "teach",
                    "ferlctl_version": __version__,
                    "task": task,
                    "traces": str(len(entry.traces)),
                    "order": str(self.order),
                    "robot": self.model.source,
                    "urdf_sha256": self.model.urdf_sha256,
                    "scene": self.scene_source or "",
                },
            )
            with staged_path(target) as staged:
                write_mcap(staged, session)
        else:
            target.unlink(missing_ok=True)
        self.write()
