"""A simulated demonstrator: near-optimal task demonstrations under a paper task's ground-truth reward.

For start-goal pairs drawn like the authors' (``generate_rand_start_goal``: EE moves > 0.7 m), the
demonstrator plans under the ground truth with restarts (near optimal, as an expert), perturbs the inner
knots a little (a person is not an optimiser), and is recorded at 10 Hz for a varying number of samples
(the paper's demonstrations hold 28-116 states) with small sensor noise. The demonstrations are written
as one recording with trace annotations and the scene's objects, so ``ingest`` with kind demos reads them
like a lab's. Deterministic for a seed (pairs from the seed, noise from ``Stream.demos``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ferlctl.errors import UsageError
from ferlctl.planning.pairs import generate_pairs
from ferlctl.planning.problem import Solver
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.demos import resample
from ferlctl.reward.tasks import true_reward
from ferlctl.seeding import Stream, rng
from ferlctl.tasks import paper_task
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.kinematics.model import RobotModel
    from ferlctl.scene import Scene


@dataclass(frozen=True)
class DemoStyle:
    """How the demonstrator plans (iterations, restarts) and deviates: knot noise (rad), recorded states per
    demonstration (inclusive range), sensor noise (rad), still samples before and after each demonstration."""

    iterations: int = 100
    restarts: int = 4
    knot_noise: float = 0.02
    states: tuple[int, int] = (40, 90)
    sensor_noise: float = 0.001
    hold: int = 10


@dataclass
class SimulatedDemos:
    """Simulated demonstrations: the recorded trajectories (n_i, J), their pairs, and the recording once written."""

    demos: list[np.ndarray]
    starts: np.ndarray
    goals: np.ndarray
    path: Path | None = None


def demonstrate(
    model: RobotModel, scene: Scene, task: int, count: int, *, seed: int, style: DemoStyle | None = None
) -> SimulatedDemos:
    """``count`` near-optimal demonstrations of paper task ``task`` (not yet written)."""
    style = style or DemoStyle()
    chosen = paper_task(task)
    if count < 1:
        raise UsageError("simulate at least one demonstration", parameter="count", value=count)
    low, high = style.states
    if not 2 <= low <= high:
        raise UsageError("need 2 <= low <= high states per demonstration", parameter="states", value=style.states)
    pairs = generate_pairs(model, count, seed=seed)
    planner = reward_planner(true_reward(chosen), scene.objects, model=model)
    solver = Solver(iterations=style.iterations, restarts=style.restarts, seed=seed)
    knots = planner.plan(pairs.starts, pairs.goals, solver).knots
    generator = rng(seed, Stream.demos)
    knots[:, 1:-1] += generator.normal(0.0, style.knot_noise, knots[:, 1:-1].shape)
    waypoints = np.einsum("nk,pkj->pnj", planner.problem.upsample_matrix(), knots)
    lengths = generator.integers(low, high + 1, count)
    demos = []
    for path, length in zip(waypoints, lengths, strict=True):
        recorded = resample(path, int(length))
        recorded[1:-1] += generator.normal(0.0, style.sensor_noise, recorded[1:-1].shape)
        demos.append(recorded)
    return SimulatedDemos(demos, pairs.starts, pairs.goals)


def simulate_demos(
    output: Path,
    model: RobotModel,
    scene: Scene,
    task: int,
    count: int,
    *,
    seed: int,
    style: DemoStyle | None = None,
    fmt: Format = Format.mcap,
) -> SimulatedDemos:
    """Simulate demonstrations of a paper task and write them as one recording with annotations."""
    from ferlctl import __version__
    from ferlctl.artefacts import staged_path
    from ferlctl.recordings.writers import Session, write_recording

    simulated = demonstrate(model, scene, task, count, seed=seed, style=style)
    record = {
        "stage": "simulate demos",
        "ferlctl_version": __version__,
        "task": str(task),
        "seed": str(seed),
        "demos": str(count),
        "robot": model.source,
        "scene": scene.source or "",
    }
    objects = {k: list(v) for k, v in scene.objects.items()}
    session = Session(
        simulated.demos,
        list(model.joint_names),
        hold=(style or DemoStyle()).hold,
        provenance=record,
        objects=[objects] * count,
    )
    with staged_path(output) as target:
        write_recording(target, session, fmt)
    simulated.path = output
    return simulated
