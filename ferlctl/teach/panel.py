"""The page's side panel: viser widgets wired to ``TeachApp``'s actions, refreshed when its state changes.

Nothing is computed here: every button calls one app method, and ``refresh`` copies the app's state
into the widgets. An action the app refuses shows its one-line reason in the trace line.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from ferlctl.errors import FerlError
from ferlctl.teach.app import VIEWS
from ferlctl.teach.learning import AXES
from ferlctl.teach.tasks import convention

if TYPE_CHECKING:
    from collections.abc import Callable

    import viser

    from ferlctl.teach.app import TeachApp

JOINT_RANGE = 3 * math.pi  # slider span of continuous joints (the arm itself is never wrapped)
SLICE_RANGE = (-1.1, 1.1)  # metres along the slice's axis: the JACO2's reach and a little more
SLICE_STEP = 0.02
JOINT_STEP = 0.001  # rad per slider step; the sliders show the arm to this step, the readout exactly


def _guarded(app: TeachApp, action: Callable[[], object]) -> Callable[[Any], None]:
    """A widget callback: run the action for a person's event, show a refusal in the trace line."""

    def callback(event: Any) -> None:
        if event.client is None:  # our own refresh assigning a value
            return
        try:
            action()
        except FerlError as err:
            app.status.trace = err.message
            app._changed()

    return callback


class Panel:
    """The widgets of the teaching page."""

    def __init__(self, server: viser.ViserServer, app: TeachApp) -> None:
        gui, model = server.gui, app.session.model
        self.app = app
        gui.configure_theme(control_width="large", show_logo=False, show_share_button=False)
        self.title = gui.add_markdown("")
        # viser types assignable values through a generic property mypy reads as read-only: Any for those
        self.task: Any = gui.add_dropdown("Task", tuple(app.tasks), initial_value=app.task)
        self.sentence = gui.add_markdown("")
        gui.add_markdown(f"*{convention(app.session.order)}*")
        self.trace = gui.add_markdown("")
        self.record = gui.add_button("Record", color="red")
        self.stop = gui.add_button("Stop")
        self.discard = gui.add_button("Discard")
        self.save = gui.add_button("Save", color="green")
        self.unsave = gui.add_button("Discard last saved")
        with gui.add_folder("Ratings (optional, 0-10)"):
            self.rate = gui.add_checkbox("Rate this trace", False)
            self.start_rating = gui.add_slider("Start", 0.0, 10.0, 1.0, 10.0)
            self.end_rating = gui.add_slider("End", 0.0, 10.0, 1.0, 0.0)
        with gui.add_folder("Learn"):
            self.members = gui.add_number("Ensemble members", 1, min=1, max=10, step=1)
            self.learn = gui.add_button("Learn")
            self.progress: Any = gui.add_progress_bar(0.0, animated=False)
            self.learned = gui.add_markdown("")
            self.ask = gui.add_button("Ask for a start")
        with gui.add_folder("View"):
            self.view: Any = gui.add_dropdown("Show feature", VIEWS, initial_value=app.view)
            self.axis: Any = gui.add_dropdown("Slice across", tuple(AXES), initial_value=app.slice[0])
            self.offset: Any = gui.add_slider("Slice at (m)", *SLICE_RANGE, SLICE_STEP, app.slice[1])
            self.sliced = gui.add_markdown("")
        with gui.add_folder("Joints", expand_by_default=False):
            self.joints: list[Any] = [
                gui.add_slider(name, *_span(low, high), JOINT_STEP, _shown(q))
                for name, (low, high), q in zip(model.joint_names, model.limits, app.q, strict=True)
            ]
            self.readout = gui.add_markdown("")
        self.task.on_update(_guarded(app, lambda: app.select_task(self.task.value)))
        self.record.on_click(_guarded(app, app.record))
        self.stop.on_click(_guarded(app, app.stop))
        self.discard.on_click(_guarded(app, app.discard))
        self.save.on_click(_guarded(app, lambda: app.save(self._rating())))
        self.unsave.on_click(_guarded(app, app.discard_saved))
        self.view.on_update(_guarded(app, lambda: app.show(self.view.value)))
        self.axis.on_update(_guarded(app, lambda: app.move_slice(self.axis.value, self.offset.value)))
        self.offset.on_update(_guarded(app, lambda: app.move_slice(self.axis.value, self.offset.value)))
        self.learn.on_click(_guarded(app, lambda: app.learn(int(self.members.value))))
        self.ask.on_click(_guarded(app, app.ask))
        for index, slider in enumerate(self.joints):
            slider.on_update(_guarded(app, _turn(app, index, slider)))
        app.handle.on_update(_guarded(app, lambda: app.move_handle(app.handle.position)))
        app.on_change.append(self.refresh)
        self.refresh()

    def _rating(self) -> tuple[float, float] | None:
        return (float(self.start_rating.value), float(self.end_rating.value)) if self.rate.value else None

    def refresh(self) -> None:
        """Copy the app's state into the widgets."""
        app = self.app
        task = app.tasks[app.task]
        saved = len(app.session.tasks[app.task].traces)
        self.title.content = f"## Teach: {task.name}" + (" (practice)" if task.practice else "")
        self.task.value = app.task
        self.sentence.content = f"{task.sentence}\n\n**Traces saved: {saved}**"
        state = " **[recording]**" if app.samples is not None else ""
        self.trace.content = app.status.trace + state
        self.learned.content = app.status.learning
        self.progress.value = app.status.progress
        self.view.value = app.view
        self.axis.value, self.offset.value = app.slice
        self.sliced.content = app.status.slice
        for slider, value in zip(self.joints, app.q, strict=True):
            slider.value = min(max(_shown(value), slider.min), slider.max)
        self.readout.content = "q = " + ", ".join(f"{v:.9f}" for v in app.q)


def _turn(app: TeachApp, index: int, slider: Any) -> Callable[[], object]:
    """The action of one joint's slider: a turn by the person, not the echo of the arm's own state rounded to
    the slider's step (that would move the arm to the rounded angle)."""

    def turn() -> None:
        if abs(float(slider.value) - app.q[index]) > JOINT_STEP:
            app.move_joint(index, float(slider.value))

    return turn


def _shown(angle: float) -> float:
    """An angle as a slider shows it: on the slider's steps, so the page has nothing to round and echo."""
    return round(float(angle) / JOINT_STEP) * JOINT_STEP


def _span(low: float, high: float) -> tuple[float, float]:
    """A slider's range: the joint's limits, or a few turns for a continuous joint."""
    return (low if math.isfinite(low) else -JOINT_RANGE, high if math.isfinite(high) else JOINT_RANGE)
