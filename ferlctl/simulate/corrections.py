"""A simulated person correcting the robot physically, written as real correction recordings.

The robot executes a plan that is optimal under a reward missing one ground-truth feature (the paper's
tasks 1-3: true theta = (coffee 0, known 10, unknown 10), the robot knows coffee and the known one).
The person pushes where a push helps most: at the time whose deformation window has the steepest
ground-truth cost, against that gradient (u = -strength g / ||g||, at least 1.25 times the interaction
threshold on some joint, so the robot feels it), for ``duration`` seconds with noise on every torque
sample. The arm yields by u / stiffness (the authors' PID gain) while pushed; the sensed torque is the
authors' bias + u + sensor noise. Deterministic for a seed (``Stream.pushes``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.errors import UsageError
from ferlctl.planning.optimizer import Planner, Problem
from ferlctl.planning.pairs import generate_pairs
from ferlctl.recordings.corrections import (
    AUTHORS_BASELINE,
    AUTHORS_EPSILON,
    SESSION_EVENT,
    CorrectionSession,
    Plan,
    write_correction,
)
from ferlctl.reward.corrections import Deformation, FeatureSums, deform
from ferlctl.reward.terms import Reward, make_reward, make_term
from ferlctl.seeding import Stream, rng
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.reward.correct import CorrectOptions, Step
    from ferlctl.scene import Objects, Scene


@dataclass(frozen=True)
class Task:
    """A paper task: the known and the unknown feature besides coffee; true theta (0, 10, 10)."""

    number: int
    known: str
    unknown: str

    def initial(self) -> Reward:
        """The robot's reward before corrections: coffee 0 and the known feature at its true 10."""
        return make_reward([make_term("coffee", 0.0), make_term(self.known, 10.0)], {"task": self.number})

    def ground_truth(self) -> Reward:
        """The person's reward: coffee 0, known 10, unknown 10."""
        terms = [make_term("coffee", 0.0), make_term(self.known, 10.0), make_term(self.unknown, 10.0)]
        return make_reward(terms, {"task": self.number})


TASKS = {1: Task(1, "table", "laptop"), 2: Task(2, "laptop", "table"), 3: Task(3, "table", "proxemics")}


@dataclass(frozen=True)
class PusherStyle:
    """How the person pushes: torque norm (N m), duration (s), sample rate (Hz), relative noise per sample,
    sensor noise (N m), the arm's stiffness (N m / rad) and how many pairs to pick the worst plans from."""

    strength: float = 12.0
    duration: float = 0.8
    rate_hz: float = 10.0
    noise: float = 0.15
    sensor_noise: float = 0.2
    stiffness: float = 50.0
    candidates: int = 32


@dataclass
class SimulatedPush:
    """One simulated correction: the executed plan (N, J), the push times (s after the plan started), torques."""

    path: Path
    plan: np.ndarray
    times: np.ndarray
    torques: np.ndarray


def choose_push(
    ground_truth: Planner,
    waypoints: np.ndarray,
    style: PusherStyle,
    deformation: Deformation,
    rng_: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Push times (S,) and torques (S, J) against the steepest ground-truth cost gradient of a deformation."""
    problem = ground_truth.problem
    samples = max(1, round(style.duration * style.rate_hz))
    span = (samples - 1) / style.rate_hz
    candidates = np.arange(len(waypoints)) * problem.timestep
    candidates = candidates[candidates + span < problem.horizon]
    rows = torch.as_tensor(deformation.rows(candidates + span, problem.timestep, len(waypoints)))
    sums = FeatureSums(ground_truth)
    weights = torch.tensor([t.weight for t in ground_truth.reward.terms], dtype=torch.float64)
    u = torch.zeros(len(candidates), len(waypoints[0]), dtype=torch.float64, requires_grad=True)
    cost = sums(deform(torch.as_tensor(waypoints), rows, u)) @ weights
    (gradient,) = torch.autograd.grad(cost.sum(), u)
    norms = gradient.norm(dim=1).numpy() * (np.abs(rows.numpy()).sum(1) > 0)
    best = int(norms.argmax())
    if norms[best] == 0:
        msg = "the ground-truth cost does not change under any push: nothing to correct"
        raise UsageError(msg)
    direction = -gradient[best].numpy() / norms[best]
    push = style.strength * direction
    push *= max(1.0, 1.25 / float((np.abs(push) / np.asarray(AUTHORS_EPSILON)).max()))
    gain = 1.0 + style.noise * rng_.normal(size=(samples, 1))
    jitter = rng_.normal(0.0, style.noise * style.strength / np.sqrt(len(push)), (samples, len(push)))
    times = candidates[best] + np.arange(samples) / style.rate_hz
    return times, push * gain + jitter


def _session(
    plan: np.ndarray,
    problem: Problem,
    times: np.ndarray,
    torques: np.ndarray,
    style: PusherStyle,
    joints: list[str],
    rng_: np.random.Generator,
    annotation: dict[str, object],
) -> CorrectionSession:
    """The recorded timeline: 1 s still at the start, the plan (yielding while pushed), 1 s still at the goal."""
    start_ns = 1_600_000_000_000_000_000
    plan_ns = start_ns + 1_000_000_000
    clock = np.arange(-1.0, problem.horizon + 1.0 + 1e-9, 1.0 / style.rate_hz)
    plan_times = problem.times()
    positions = np.stack([np.interp(clock, plan_times, plan[:, j]) for j in range(plan.shape[1])], 1)
    pushed = np.zeros_like(positions)
    at = np.searchsorted(clock, times - 1e-9)
    pushed[at] = torques
    efforts = np.asarray(AUTHORS_BASELINE) + rng_.normal(0.0, style.sensor_noise, positions.shape) + pushed
    return CorrectionSession(
        joints,
        plan_ns + np.round(clock * 1e9).astype(np.int64),
        positions + pushed / style.stiffness,
        efforts,
        [Plan(plan, plan_times, plan_ns)],
        [(start_ns, {"event": SESSION_EVENT, "torque_baseline": list(AUTHORS_BASELINE), **annotation})],
    )


def simulate_push(
    output: Path,
    model: RobotModel,
    objects: Objects,
    plan: np.ndarray,
    ground_truth: Reward,
    *,
    seed: int,
    style: PusherStyle | None = None,
    fmt: Format = Format.mcap,
    record: dict[str, str] | None = None,
) -> SimulatedPush:
    """Push once against executed ``plan`` (N, J) toward lower ground-truth cost; write the recording."""
    return _push(
        output,
        model,
        objects,
        plan,
        ground_truth,
        rng(seed, Stream.pushes),
        style or PusherStyle(),
        fmt,
        {"seed": str(seed), **(record or {})},
    )


def _push(
    output: Path,
    model: RobotModel,
    objects: Objects,
    plan: np.ndarray,
    ground_truth: Reward,
    generator: np.random.Generator,
    style: PusherStyle,
    fmt: Format,
    record: dict[str, str],
) -> SimulatedPush:
    planner = Planner(ground_truth, objects, model=model, dtype=torch.float64)
    times, torques = choose_push(planner, plan, style, Deformation(), generator)
    annotation: dict[str, object] = {"objects": {k: list(v) for k, v in objects.items()}}
    session = _session(plan, planner.problem, times, torques, style, list(model.joint_names), generator, annotation)
    session.provenance = record
    write_correction(output, session, fmt)
    return SimulatedPush(output, plan, times, torques)


def worst_plans(
    model: RobotModel, objects: Objects, task: Task, count: int, *, seed: int, candidates: int
) -> np.ndarray:
    """(count, N, J) plans under the task's initial reward that the unknown feature dislikes most."""
    if not 1 <= count <= candidates:
        raise UsageError(f"between 1 and {candidates} corrections", parameter="count", value=count)
    pairs = generate_pairs(model, candidates, seed=seed)
    plans = Planner(task.initial(), objects, model=model).plan(pairs.starts, pairs.goals).waypoints
    unknown = Planner(make_reward([make_term(task.unknown, 1.0)]), objects, model=model, dtype=torch.float64)
    badness = unknown.score(plans).total
    chosen: np.ndarray = plans[np.argsort(-badness, kind="stable")[:count]]
    return chosen


def simulate_corrections(
    output: Path,
    model: RobotModel,
    scene: Scene,
    task: int,
    count: int,
    *,
    seed: int,
    style: PusherStyle | None = None,
    fmt: Format = Format.mcap,
) -> list[SimulatedPush]:
    """``count`` correction recordings (``output``/correction-<i>) of paper task ``task``: one push each,
    on the plans of the initial reward that the unknown feature dislikes most."""
    from ferlctl import __version__

    if task not in TASKS:
        raise UsageError(f"the paper's tasks are {', '.join(map(str, TASKS))}", parameter="task", value=task)
    style = style or PusherStyle()
    chosen = TASKS[task]
    plans = worst_plans(model, scene.objects, chosen, count, seed=seed, candidates=max(style.candidates, count))
    output.mkdir(parents=True, exist_ok=True)
    suffix = {Format.mcap: ".mcap", Format.ros1: ".bag", Format.ros2: ""}[fmt]
    record = {
        "stage": "simulate corrections",
        "ferlctl_version": __version__,
        "task": str(task),
        "seed": str(seed),
        "robot": model.source,
        "scene": scene.source or "",
    }
    generator = rng(seed, Stream.pushes)
    truth = chosen.ground_truth()
    return [
        _push(output / f"correction-{i}{suffix}", model, scene.objects, plan, truth, generator, style, fmt, record)
        for i, plan in enumerate(plans)
    ]


@dataclass
class Lesson:
    """A simulated teaching session: the reward reached, the steps of every push, and the pairs skipped."""

    reward: Reward
    steps: list[Step]
    satisfied: list[int]


def teach(
    directory: Path,
    model: RobotModel,
    objects: Objects,
    task: Task,
    plans: np.ndarray,
    *,
    seed: int,
    feature: str | Path | None = None,
    options: CorrectOptions | None = None,
    style: PusherStyle | None = None,
    tolerance: float = 0.05,
) -> Lesson:
    """The person corrects the robot once per start-goal pair of ``plans`` (B, N, J), in order: the robot plans
    under its current reward; the person pushes unless that plan's ground-truth cost is within ``tolerance``
    (relative) of the ground-truth optimum; each push is recorded, read back and learned from, the first
    unexplained one adding ``feature`` (default: the task's unknown ground truth, a stand-in learned feature)."""
    from ferlctl.recordings.corrections import read_correction
    from ferlctl.reward.correct import correct

    style = style or PusherStyle()
    truth = task.ground_truth()
    scorer = Planner(truth, objects, model=model, dtype=torch.float64)
    optimum = np.minimum(
        scorer.score(scorer.plan(plans[:, 0], plans[:, -1]).waypoints).total, scorer.score(plans).total
    )
    generator = rng(seed, Stream.pushes)
    reward = task.initial()
    pending: str | Path | None = feature or task.unknown
    steps: list[Step] = []
    satisfied: list[int] = []
    directory.mkdir(parents=True, exist_ok=True)
    for i, (start, goal) in enumerate(zip(plans[:, 0], plans[:, -1], strict=True)):
        plan = Planner(reward, objects, model=model, dtype=torch.float64).plan(start[None], goal[None]).waypoints[0]
        if float(scorer.score(plan[None]).total[0]) - optimum[i] <= tolerance * abs(optimum[i]):
            satisfied.append(i)
            continue
        path = directory / f"push-{i}.mcap"
        _push(path, model, objects, plan, truth, generator, style, Format.mcap, {"task": str(task.number)})
        (push,) = read_correction(path).pushes
        step = correct(reward, objects, push, options, model=model, feature=pending, ground_truth=truth)
        steps.append(step)
        reward, pending = step.reward, None if step.expanded else pending
    return Lesson(reward, steps, satisfied)
