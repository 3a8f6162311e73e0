"""What the person is asked to teach: the study's features, each named and described in one sentence.

The sentences follow the paper's manual (Sec. 5 and the appendix's protocols). A task of another name
is taught with a generic sentence; the familiarisation task is a ground truth the page can show.
"""

from __future__ import annotations

from dataclasses import dataclass

from ferlctl.vocabulary import Order

SENTENCES = {
    "human": "Keep the hand away from the person: high within 0.3 m of them on the table's plane, at any height.",
    "table": "Stay close to the table: high far above it, low down at the table, anywhere on its plane.",
    "laptop": "Keep the hand off the laptop: high right above it, low once 0.3 m away on the table's plane.",
    "proxemics": "Keep away from the person, more so in front of their face than at their side.",
    "coffee": "Keep the cup upright: high with the cup upside down, low with it upright.",
    "between_objects": "Keep clear of the two objects and of the space between them.",
}
DEFAULT_TASKS = ("table", "laptop", "proxemics")  # the study's teaching phase


@dataclass(frozen=True)
class Task:
    """One feature to teach: its name, the sentence that explains it, and whether it is the practice task."""

    name: str
    sentence: str
    practice: bool = False


def make_tasks(names: list[str], practice: str | None) -> list[Task]:
    """The session's tasks in teaching order: the practice task first, then ``names`` (duplicates dropped)."""
    ordered = ([practice] if practice else []) + [n for n in names if n != practice]
    unique = list(dict.fromkeys(ordered))
    return [
        Task(n, SENTENCES.get(n, f"Teach the feature {n!r} as you were asked to."), practice=n == practice)
        for n in unique
    ]


def convention(order: Order) -> str:
    """The direction convention as the page states it once."""
    if order is Order.decreasing:
        return "Start each trace where the feature is high and move to where it is low."
    return "Start each trace where the feature is low and move to where it is high."
