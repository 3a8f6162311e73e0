"""The teaching page's server: the state of one person's session and every action the page offers.

``TeachApp`` is the API the page uses (move the handle or a joint, record / stop / discard / save, discard
the last saved trace, learn, ask, move the slice, switch task); the viser panel (``panel``) only wires its
widgets to these methods, and a scripted teacher can call them directly. Recording samples the arm at the
session's fixed rate on a clock thread; a moved slice is computed on its own thread, the latest position
first, each position's states once.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ferlctl.errors import FerlError, UsageError
from ferlctl.recordings import IngestOptions
from ferlctl.recordings.segment import trim_stationary
from ferlctl.teach import learning
from ferlctl.teach.ik import clamp, ee_position, solve_ik
from ferlctl.teach.viewer import RobotDrawing, draw_feature, draw_scene, draw_slice, draw_traces

if TYPE_CHECKING:
    from collections.abc import Callable

    import viser

    from ferlctl.features import LoadedFeature
    from ferlctl.kinematics import States
    from ferlctl.scene import Scene
    from ferlctl.teach.meshes import LinkMesh
    from ferlctl.teach.session import TeachSession
    from ferlctl.teach.tasks import Task

#: Where the arm starts in a new session (the embedded JACO2 holds its hand above the table here).
HOME = np.array([0.0, 3.6, 0.0, 1.0, 0.0, 1.5, 0.0])
#: Where the feature is shown: over the workspace states, or on the slice the person moves.
VIEWS = ("workspace", "slice")
SLICE_START = ("z", 0.3)  # a table-parallel plane 0.3 m up, where the study's features change most
SLICES_KEPT = 32  # slice positions whose states are kept (about 1.5 MB each for the JACO2), the newest


@dataclass
class Status:
    """What the page shows besides the 3-D view: a line about the trace, about learning and its progress, and
    about the slice."""

    trace: str = "Press record, then drag the arm."
    learning: str = "Not learned yet."
    progress: float = 0.0
    slice: str = ""


class TeachApp:
    """One teaching session served to the browser."""

    def __init__(
        self,
        server: viser.ViserServer,
        session: TeachSession,
        scene: Scene | None,
        tasks: list[Task],
        meshes: list[LinkMesh] | None = None,
    ) -> None:
        self.server = server
        self.session = session
        self.scene = scene
        self.tasks = {t.name: t for t in tasks}
        self.task = tasks[0].name
        self.lock = threading.RLock()
        self.samples: list[np.ndarray] | None = None  # while recording
        self.pending: np.ndarray | None = None  # a stopped trace, not yet saved or discarded
        self.training: threading.Thread | None = None
        self.status = Status()
        self.on_change: list[Callable[[], None]] = []
        self.view = VIEWS[0]
        self.slice = SLICE_START
        self.slice_drawn: tuple[str, float] | None = None  # the slice position drawn last
        self._slice_wanted = threading.Condition(self.lock)
        self._slice_request: tuple[str, float] | None = None
        self._slice_computing: tuple[str, float] | None = None  # taken by the slice's thread, not drawn yet
        self._slices: dict[tuple[str, float], learning.SliceStates] = {}  # each position's states, computed once
        self._workspace: States | None = None
        self._features: dict[str, list[LoadedFeature] | None] = {}  # per task, read once per learning
        self._closed = False
        self.q = self._start()
        draw_scene(server.scene, session.objects)
        self.robot = RobotDrawing(server.scene, session.model, self.q, meshes or [])
        self.handle = server.scene.add_transform_controls(
            "/handle", scale=0.22, disable_rotations=True, position=ee_position(session.model, self.q)
        )
        self._clock = threading.Event()
        self._ticker = threading.Thread(target=self._tick, name="teach-recorder", daemon=True)
        self._slicer = threading.Thread(target=self._slice_loop, name="teach-slice", daemon=True)
        self._slicer.start()
        self.show_task()

    def _start(self) -> np.ndarray:
        """The last saved state of the session, else the home configuration (clamped to the limits)."""
        saved = [t.traces[-1][-1] for t in self.session.tasks.values() if t.traces]
        joints = len(self.session.model.joint_names)
        home = saved[-1] if saved else HOME[:joints] if len(HOME) >= joints else np.zeros(joints)
        return clamp(self.session.model, np.asarray(home, dtype=np.float64))

    # -- moving the arm ------------------------------------------------------------------------------------
    def move_handle(self, position: np.ndarray) -> np.ndarray:
        """The person dragged the end effector to ``position``: follow it by inverse kinematics."""
        with self.lock:
            return self._set(solve_ik(self.session.model, self.q, np.asarray(position, dtype=np.float64)), False)

    def move_joint(self, index: int, angle: float) -> np.ndarray:
        """The person turned one joint to ``angle`` (clamped to its limits)."""
        with self.lock:
            q = self.q.copy()
            q[index] = angle
            return self._set(clamp(self.session.model, q), True)

    def set_configuration(self, q: np.ndarray) -> np.ndarray:
        """Put the arm at joint angles ``q`` (clamped): a suggested start, or a scripted teacher's move."""
        with self.lock:
            return self._set(clamp(self.session.model, np.asarray(q, dtype=np.float64)), True)

    def _set(self, q: np.ndarray, move_handle: bool) -> np.ndarray:
        self.q = q
        with self.server.atomic():
            self.robot.pose(q)
            if move_handle:
                self.handle.position = ee_position(self.session.model, q)
        self._changed()
        return q

    # -- recording -----------------------------------------------------------------------------------------
    def start_clock(self) -> None:
        """Sample at the session's rate while recording (off for scripted teachers, who call ``sample``)."""
        self._ticker.start()

    def close(self) -> None:
        """Stop the clock and the slice's thread (the session is on disk after every save)."""
        self._clock.set()
        with self.lock:
            self._closed = True
            self._slice_wanted.notify_all()

    def _tick(self) -> None:
        while not self._clock.wait(1.0 / self.session.rate_hz):
            self.sample()

    def sample(self) -> None:
        """Take one sample of the arm if recording and it moved since the last (a pause adds no copies)."""
        with self.lock:
            if self.samples is not None and not np.array_equal(self.q, self.samples[-1]):
                self.samples.append(self.q.copy())

    def record(self) -> None:
        """Start a new trace here (a stopped, unsaved one is dropped)."""
        with self.lock:
            self.pending = None
            self.samples = [self.q.copy()]
            self._say(f"Recording {self.task}: move the arm, then press stop.")

    def stop(self) -> np.ndarray | None:
        """End the trace: its still ends are cut as ingest cuts them, so the recording reads back as drawn."""
        with self.lock:
            if self.samples is None:
                return None
            samples, self.samples = np.asarray(self.samples), None
            lead, trail = trim_stationary(samples, IngestOptions().trim)
            trace = samples[lead : len(samples) - trail]
            if len(trace) < 2:
                self._say("Nothing recorded: the arm did not move. Press record and move it.")
                return None
            self.pending = trace
            draw_traces(self.server.scene, [learning.ee_path(self.session.model, trace)], "/pending")
            self._say(f"Stopped: {len(trace)} states. Save it or discard it.")
            return trace

    def discard(self) -> None:
        """Drop the trace being recorded or the stopped one."""
        with self.lock:
            self.samples, self.pending = None, None
            self.server.scene.remove_by_name("/pending")
            self._say("Discarded. Press record for another trace.")

    def discard_saved(self) -> int:
        """Remove the task's last saved trace from the session and its recording; returns how many are left."""
        with self.lock:
            count = len(self.session.tasks[self.task].traces)
            if not count:
                raise UsageError("no saved trace to discard")
            self.session.discard(self.task, -1)
            self._draw_saved()
            stale = " The feature shown was learned with it: learn again." if self._loaded(self.task) else ""
            self._say(f"Discarded saved trace {count} of {self.task}; {count - 1} saved.{stale}")
            return count - 1

    def save(self, rating: tuple[float, float] | None = None) -> int:
        """Save the stopped trace (with an optional 0-10 start/end rating); returns the task's trace count."""
        with self.lock:
            if self.samples is not None:
                self.stop()
            if self.pending is None:
                raise UsageError("no stopped trace to save: record one first")
            count = self.session.save(self.task, self.pending, rating)
            self.pending = None
            self.server.scene.remove_by_name("/pending")
            self._draw_saved()
            self._say(f"Saved trace {count} of {self.task}.")
            return count

    # -- tasks, learning, asking ---------------------------------------------------------------------------
    def select_task(self, name: str) -> None:
        """Teach another task (the trace in hand is dropped)."""
        with self.lock:
            if name not in self.tasks:
                raise UsageError(f"unknown task; the session teaches {', '.join(self.tasks)}", parameter="task")
            self.task = name
            self.samples, self.pending = None, None
            self.show_task()

    def show_task(self) -> None:
        """Draw the task's saved traces and, if learned, its feature."""
        with self.lock:
            self.server.scene.remove_by_name("/feature")
            self.server.scene.remove_by_name("/pending")
            self.slice_drawn = None
            self.status.slice = ""
            self._draw_saved()
            self._show_feature()
            self._changed()

    def _draw_saved(self) -> None:
        traces = self.session.tasks[self.task].traces
        draw_traces(self.server.scene, [learning.ee_path(self.session.model, t) for t in traces])

    def _loaded(self, task: str) -> list[LoadedFeature] | None:
        if task not in self._features:
            self._features[task] = learning.features(self.session, task)
        return self._features[task]

    def workspace(self) -> States:
        """The session's workspace states (read once)."""
        if self._workspace is None:
            self._workspace = learning.workspace_states(self.session)
        return self._workspace

    def _show_feature(self) -> None:
        task = self.tasks[self.task]
        loaded = self._loaded(task.name)
        if loaded is None:
            self.status.learning = "Not learned yet."
            return
        shown = learning.view(loaded, self.workspace(), task.name if task.practice else None)
        what = f"an ensemble of {shown.members}" if shown.members > 1 else "one network"
        self.status.learning = f"Learned ({what}); shown over {len(shown.points)} workspace states."
        if shown.mse is not None:
            self.status.learning += f" True feature beside it (+y); MSE {shown.mse:.3g}."
        if self.view == "workspace":
            draw_feature(self.server.scene, shown)
        else:
            self.status.slice = "Computing the slice..."
            self._want_slice()

    # -- the slice -----------------------------------------------------------------------------------------
    def show(self, view: str) -> None:
        """Show the feature over the workspace or on the slice."""
        with self.lock:
            if view not in VIEWS:
                raise UsageError(f"unknown view; choose {' or '.join(VIEWS)}", parameter="view", value=view)
            self.view = view
            self.slice_drawn = None
            self.show_task()

    def move_slice(self, axis: str, offset: float) -> None:
        """Put the slice at the plane ``axis`` = ``offset`` (m); it is drawn when its states are ready."""
        with self.lock:
            if axis not in learning.AXES:
                raise UsageError("the slice's axis is x, y or z", parameter="axis", value=axis)
            self.slice = (axis, round(float(offset), 3))
            if self.view == "slice" and self.slice != self.slice_drawn:
                self.status.slice = "Computing the slice..."
                self._want_slice()
                self._changed()

    def wait_slice(self, timeout: float) -> bool:
        """Wait until the slice where it is now is drawn (for scripted use); whether it was in time."""
        with self._slice_wanted:
            return self._slice_wanted.wait_for(lambda: self.slice_drawn == self.slice, timeout)

    def _want_slice(self) -> None:
        """Ask the slice's thread for the slice where it is now, unless it is computing that one already (it
        draws it with the feature loaded when it is done; a second request would only redraw it)."""
        if self._loaded(self.task) is not None and self.slice != self._slice_computing:
            self._slice_request = self.slice
            self._slice_wanted.notify_all()

    def _slice_loop(self) -> None:
        """Compute the latest slice asked for (outside the lock, so the arm stays draggable) and draw it."""
        while True:
            with self._slice_wanted:
                self._slice_wanted.wait_for(lambda: self._closed or self._slice_request is not None)
                if self._closed:
                    return
                where, self._slice_request = self._slice_request, None
                self._slice_computing = where
            assert where is not None
            try:
                self._compute_and_draw(where)
            finally:  # also when the computation failed
                with self.lock:
                    self._slice_computing = None

    def _compute_and_draw(self, where: tuple[str, float]) -> None:
        """The slice's states at ``where`` (computed once, outside the lock), drawn if still wanted there."""
        try:
            cut = self._slices.get(where) or learning.slice_states(self.session, self.workspace(), *where)
        except FerlError as err:
            with self.lock:
                self._say(f"The slice could not be computed: {err.message}")
            return
        self._slices.pop(where, None)
        self._slices[where] = cut  # the newest last; the oldest is dropped past SLICES_KEPT
        if len(self._slices) > SLICES_KEPT:
            del self._slices[next(iter(self._slices))]
        with self.lock:
            self._slice_computing = None  # from here a request for ``where`` is a new one (a newer feature)
            task = self.tasks[self.task]
            loaded = self._loaded(task.name)
            if self.view != "slice" or self.slice != where or loaded is None:
                return
            draw_slice(self.server.scene, learning.on_slice(loaded, cut, task.name if task.practice else None), cut)
            self.slice_drawn = where
            self.status.slice = f"Slice {where[0]} = {where[1]:.3g} m: {len(cut.states.x)} cells the arm reaches."
            self._slice_wanted.notify_all()
            self._changed()

    def learn(self, members: int = 1) -> threading.Thread:
        """Train the task's feature in the background (``members`` > 1: an ensemble, for asking)."""
        with self.lock:
            if self.training is not None and self.training.is_alive():
                raise UsageError("a feature is being learned already; wait for it")
            if len(self.session.tasks[self.task].traces) < 2:
                raise UsageError("save at least two traces before learning")
            task = self.task
            self.training = threading.Thread(target=self._learn, args=(task, members), name="teach-learn", daemon=True)
            self.status.learning, self.status.progress = f"Learning {task}...", 0.0
            self._changed()
            self.training.start()
            return self.training

    def _learn(self, task: str, members: int) -> None:
        try:
            learning.learn(self.session, self.scene, task, members, _Progress(self))
        except FerlError as err:
            with self.lock:
                self.status.learning = f"Learning failed: {err.message}"
                self._changed()
            return
        with self.lock:
            self.status.progress = 100.0
            self._features.pop(task, None)
            if self.task == task:
                self.show_task()

    def ask(self) -> np.ndarray:
        """Move the arm to the start suggest-starts picks on the task's ensemble."""
        with self.lock:
            q = learning.ask(self.session, self.task)
            self._say("Suggested start: teach from here.")
            return self.set_configuration(q)

    # -- telling the page ----------------------------------------------------------------------------------
    def _say(self, text: str) -> None:
        self.status.trace = text
        self._changed()

    def _changed(self) -> None:
        for listener in self.on_change:
            listener()


class _Progress:
    """Learning's progress on the page: the phase's label and how far it is."""

    def __init__(self, app: TeachApp) -> None:
        self.app, self.total, self.done = app, 1, 0

    def start(self, label: str, total: int) -> None:
        """A new phase begins."""
        self.total, self.done = max(total, 1), 0
        with self.app.lock:
            self.app.status.learning = f"Learning: {label}..."
            self.app.status.progress = 0.0
            self.app._changed()

    def advance(self, count: int = 1) -> None:
        """More of the phase is done."""
        self.done += count
        with self.app.lock:
            self.app.status.progress = min(100.0, 100.0 * self.done / self.total)
            self.app._changed()
