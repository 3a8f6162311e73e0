"""The paper's three correction tasks as data: the feature the robot knows, the one it lacks, true theta.

Each task's person weights coffee 0, the known feature 10 and the unknown one 10; the robot starts with
coffee 0 and the known feature at its true 10 (FERL Sec. 5). The rewards they make are
:mod:`ferlctl.reward.tasks`'; the features are ground truths by name (:mod:`ferlctl.groundtruth`).
"""

from __future__ import annotations

from dataclasses import dataclass

from ferlctl.errors import UsageError

#: coffee's weight (the person does not care), and the known and the unknown feature's true weight.
COFFEE_WEIGHT = 0.0
TRUE_WEIGHT = 10.0


@dataclass(frozen=True)
class Task:
    """A paper task: the known and the unknown feature besides coffee; true theta (0, 10, 10)."""

    number: int
    known: str
    unknown: str

    def initial_weights(self) -> dict[str, float]:
        """The robot's weights before corrections: coffee 0 and the known feature at its true 10."""
        return {"coffee": COFFEE_WEIGHT, self.known: TRUE_WEIGHT}

    def true_weights(self) -> dict[str, float]:
        """The person's weights: coffee 0, known 10, unknown 10."""
        return {**self.initial_weights(), self.unknown: TRUE_WEIGHT}


TASKS = {1: Task(1, "table", "laptop"), 2: Task(2, "laptop", "table"), 3: Task(3, "table", "proxemics")}


def paper_task(number: int) -> Task:
    """The paper's task of that number; a user error naming ``task`` otherwise."""
    if number not in TASKS:
        raise UsageError(f"the paper's tasks are {', '.join(map(str, TASKS))}", parameter="task", value=number)
    return TASKS[number]
