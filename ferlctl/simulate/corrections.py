"""A simulated person correcting the robot physically, written as real correction recordings.

The robot executes a plan that is optimal under a reward missing one ground-truth feature (the paper's
tasks 1-3: true theta = (coffee 0, known 10, unknown 10), the robot knows coffee and the known one).
The person pushes where a push helps most: at the time whose deformation window has the steepest cost,
against that gradient, for ``duration`` seconds with noise on every torque sample (at least 1.25 times the
interaction threshold on some joint, so the robot feels it). Two choices make the push a person's:

- The cost pushed against is where the robot's reward disagrees with the person's, (theta_true -
  theta_robot) . Phi: an expert who knows what the robot gets wrong corrects that and stops when the
  robot's reward is theirs (the paper's expert). Without the robot's weights it is the whole true cost,
  whose gradient never vanishes (the table feature is the EE height: lower is always cheaper), so the
  learned weight then grows with every push instead of settling.
- One feature at a time (Bajcsy et al. 2018, which the paper follows for its ``max`` rule): the push is
  projected off the gradients of the features the robot already weights as the person does, so they do
  not change to first order. A plain joint-space gradient push lowering the arm also turns the cup:
  coffee's |dPhi| then outgrows the table's, so rule ``max`` spends the push on coffee, which the
  authors' real pushes never weighted.
- Never against their own taste: a push must lower the person's true cost (to first order). An expert
  seeing a plan a little off for a robot that weights a feature slightly above them would otherwise push
  the arm toward what they dislike, and one full-strength push takes the weight far below.

The arm yields by u / stiffness (the authors' PID gain) while pushed; the sensed torque is the authors'
bias + u + sensor noise. Deterministic for a seed (``Stream.pushes``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.errors import UsageError
from ferlctl.planning.optimizer import Planner
from ferlctl.planning.pairs import ee_positions, generate_pairs
from ferlctl.recordings.corrections import AUTHORS_BASELINE, AUTHORS_EPSILON, SESSION_EVENT, Plan
from ferlctl.recordings.writers import CorrectionSession, write_correction
from ferlctl.reward.corrections import Deformation, FeatureSums, deform
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.tasks import initial_reward, true_reward
from ferlctl.reward.terms import make_reward, make_term
from ferlctl.seeding import Stream, rng
from ferlctl.tasks import paper_task
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.planning.problem import Problem
    from ferlctl.reward.correct import CorrectOptions
    from ferlctl.reward.cost import RewardCost
    from ferlctl.reward.steps import Step
    from ferlctl.reward.terms import Reward
    from ferlctl.scene import Objects, Scene
    from ferlctl.tasks import Task


@dataclass(frozen=True)
class PusherStyle:
    """How the person pushes: torque norm (N m), duration (s), sample rate (Hz), relative noise per sample,
    sensor noise (N m), the arm's stiffness (N m / rad), how many pairs to pick the worst plans from, and
    whether they correct one feature at a time (the push leaves the features the robot weights right as
    they are, to first order)."""

    strength: float = 12.0
    duration: float = 0.8
    rate_hz: float = 10.0
    noise: float = 0.15
    sensor_noise: float = 0.2
    stiffness: float = 50.0
    candidates: int = 32
    single: bool = True


@dataclass
class SimulatedPush:
    """One simulated correction: the executed plan (N, J), the push times (s after the plan started), torques."""

    path: Path
    plan: np.ndarray
    times: np.ndarray
    torques: np.ndarray


def choose_push(
    ground_truth: Planner[RewardCost],
    waypoints: np.ndarray,
    style: PusherStyle,
    deformation: Deformation,
    rng_: np.random.Generator,
    robot: Mapping[str, float] | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Push times (S,) and torques (S, J) against the steepest gradient of the cost the robot gets wrong,
    (theta_true - ``robot``) . Phi (``robot`` None: the whole true cost), at a time where that push also lowers
    the true cost; None when no such push exists."""
    problem = ground_truth.problem
    samples = max(1, round(style.duration * style.rate_hz))
    span = (samples - 1) / style.rate_hz
    candidates = np.arange(len(waypoints)) * problem.timestep
    candidates = candidates[candidates + span < problem.horizon]
    rows = torch.as_tensor(deformation.rows(candidates + span, problem.timestep, len(waypoints)))
    sums = FeatureSums(ground_truth)
    own = robot or {}
    truth = torch.tensor([t.weight for t in ground_truth.cost.terms], dtype=torch.float64)
    weights = truth - torch.tensor([own.get(t.name, 0.0) for t in ground_truth.cost.terms], dtype=torch.float64)
    u = torch.zeros(len(candidates), len(waypoints[0]), dtype=torch.float64, requires_grad=True)
    phi = sums(deform(torch.as_tensor(waypoints), rows, u))
    each = torch.stack([torch.autograd.grad(phi[:, k].sum(), u, retain_graph=True)[0] for k in range(len(weights))], 1)
    gradient = (weights[:, None] * each).sum(1)  # (C, J): d cost / d u at each candidate time
    kept = weights == 0
    if style.single and bool(kept.any()):  # leave the features the robot already weights right unchanged
        fixed = each[:, kept].transpose(1, 2)  # (C, J, m)
        gradient = gradient - (fixed @ (torch.linalg.pinv(fixed) @ gradient.unsqueeze(-1))).squeeze(-1)
    # never toward what the person dislikes: the push (along -gradient) must lower their true cost
    lowers = ((truth[:, None] * each).sum(1) * gradient).sum(1) > 0
    norms = gradient.norm(dim=1).numpy() * (np.abs(rows.numpy()).sum(1) > 0) * lowers.numpy()
    best = int(norms.argmax())
    if norms[best] <= 1e-9 * max(1.0, float(weights.abs().max())):
        return None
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
    robot: Reward | None = None,
) -> SimulatedPush:
    """Push once against executed ``plan`` (N, J) where the ``robot``'s reward (None: no feature) disagrees with
    ``ground_truth``; write the recording."""
    pushed = _push(
        output,
        model,
        objects,
        plan,
        ground_truth,
        rng(seed, Stream.pushes),
        style or PusherStyle(),
        fmt,
        {"seed": str(seed), **(record or {})},
        robot.weights() if robot is not None else None,
    )
    if pushed is None:
        msg = "the robot's reward agrees with the person's along this plan: nothing to correct"
        raise UsageError(msg)
    return pushed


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
    robot: Mapping[str, float] | None,
) -> SimulatedPush | None:
    planner = reward_planner(ground_truth, objects, model=model, dtype=torch.float64)
    chosen = choose_push(planner, plan, style, Deformation(), generator, robot)
    if chosen is None:
        return None
    times, torques = chosen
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
    plans = reward_planner(initial_reward(task), objects, model=model).plan(pairs.starts, pairs.goals).waypoints
    unknown = reward_planner(make_reward([make_term(task.unknown, 1.0)]), objects, model=model, dtype=torch.float64)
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

    chosen = paper_task(task)
    style = style or PusherStyle()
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
    truth, robot = true_reward(chosen), initial_reward(chosen).weights()
    pushes = []
    for i, plan in enumerate(plans):
        path = output / f"correction-{i}{suffix}"
        pushed = _push(path, model, scene.objects, plan, truth, generator, style, fmt, record, robot)
        if pushed is None:  # never for the worst plans: the unknown feature is expressed on them
            msg = f"plan {i} does not express the unknown {chosen.unknown}: nothing to correct"
            raise UsageError(msg)
        pushes.append(pushed)
    return pushes


@dataclass
class Lesson:
    """A simulated teaching session: the reward reached, the steps of every push, the passes over the pairs,
    and the pairs the person was satisfied with in the last pass."""

    reward: Reward
    steps: list[Step]
    rounds: int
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
    rounds: int = 4,
) -> Lesson:
    """The person corrects the robot on the start-goal pairs of ``plans`` (B, N, J; the initial reward's plans),
    in order, pass after pass until a pass needs no push (at most ``rounds``). The robot plans under its current
    reward; the person pushes unless its hand stays within ``tolerance`` m (mean over the waypoints, the paper's
    behaviour distance) of where the robot's plan under the true reward has it, or the robot's weights already
    agree with theirs along the plan. Each push is recorded, read back and learned from, the first unexplained
    one adding ``feature`` (default: the task's unknown ground truth, a stand-in learned feature), which the
    person knows as theirs."""
    from ferlctl.recordings.corrections import read_correction
    from ferlctl.reward.correct import Corrector

    style = style or PusherStyle()
    truth = true_reward(task)
    scorer = reward_planner(truth, objects, model=model, dtype=torch.float64)
    wanted = ee_positions(model, scorer.plan(plans[:, 0], plans[:, -1]).waypoints.reshape(-1, plans.shape[2]))
    wanted = wanted.reshape(len(plans), -1, 3)
    generator = rng(seed, Stream.pushes)
    reward = initial_reward(task)
    corrector = Corrector(reward, objects, options, model=model, ground_truth=truth)
    robot = Planner(corrector.planner.cost, objects, model=model, dtype=torch.float64)  # its cost follows the reward
    pending: str | Path | None = feature or task.unknown
    learned: str | None = None
    steps: list[Step] = []
    record = {"task": str(task.number), "seed": str(seed)}
    directory.mkdir(parents=True, exist_ok=True)
    for done in range(1, rounds + 1):
        satisfied: list[int] = []
        for i, (start, goal) in enumerate(zip(plans[:, 0], plans[:, -1], strict=True)):
            plan = robot.plan(start[None], goal[None]).waypoints[0]
            own = reward.weights()
            if learned is not None:
                own[task.unknown] = own.pop(learned)
            path = directory / f"push-{done}-{i}.mcap"
            close = float(np.linalg.norm(ee_positions(model, plan) - wanted[i], axis=1).mean()) <= tolerance
            if close or _push(path, model, objects, plan, truth, generator, style, Format.mcap, record, own) is None:
                satisfied.append(i)
                continue
            (push,) = read_correction(path).pushes
            step = corrector(reward, push, feature=pending)
            steps.append(step)
            reward, learned = step.reward, step.expanded or learned
            pending = None if learned else pending
        if len(satisfied) == len(plans):
            break
    return Lesson(reward, steps, done, satisfied)
