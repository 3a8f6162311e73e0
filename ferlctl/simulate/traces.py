"""A simulated teacher: feature traces as the paper's protocol asks a person to give them.

Appendix "Protocols for Feature Trace Collection": start in diverse states where the feature is
high and move the arm until it is near 0. Here the arm follows the ground truth's steepest descent
through the differentiable kinematics, with human-like noise and occasional small steps the wrong
way, all traces at once. Steepest in joint angles (``Moves.joint``, the default) swings the base
joint, so every laptop trace leaves the laptop sideways and a feature learned from them is a ridge,
not a bump; ``Moves.task`` steps steepest in the end effector's pose (position and orientation), as
a hand guiding the arm moves it, and leaves in many directions. Deterministic for a seed. The traces are written as real
recordings (ROS1 bag, rosbag2 or MCAP of JointState with annotations) so they take the same path
through ``ferlctl ingest`` as a lab's recordings.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl import runtime
from ferlctl.errors import UsageError
from ferlctl.groundtruth import resolve
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.seeding import rng as seeded_rng
from ferlctl.vocabulary import Format, Moves, Order

if TYPE_CHECKING:
    from collections.abc import Callable

    from ferlctl.features.suggest import Starts
    from ferlctl.kinematics.layout import StateLayout
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.scene import Objects, Scene


@dataclass(frozen=True)
class TeacherStyle:
    """How the simulated person moves (joint-space sizes in rad, task-space in m, probabilities per step)."""

    step: float = 0.05
    noise: float = 0.008
    violation: float = 0.05
    stop_below: float = 0.03
    max_steps: int = 100
    candidates: int = 8192
    start_above: float = 0.92
    moves: Moves = Moves.joint
    task_step: float = 0.035  # metres of end-effector pose per sample (task moves); about step's reach
    rotation_scale: float = 0.1  # metres that one unit of rotation-matrix change counts as in the pose

    min_steps: int = 0  # steps taken even where the feature is already low (a start the person was asked for)


def _descent(model: RobotModel, q: torch.Tensor, grad: torch.Tensor, style: TeacherStyle) -> torch.Tensor:
    """The descent direction per unit of ``style.step`` (so step * direction is one sample's move)."""
    if style.moves is Moves.joint:
        steepest: torch.Tensor = -grad / grad.norm(dim=1, keepdim=True).clamp(min=1e-9)
        return steepest

    def pose(angles: torch.Tensor) -> torch.Tensor:
        rotation, position = model.frames(angles, [model.ee_frame])
        return torch.cat([position[:, 0], style.rotation_scale * rotation[:, 0].reshape(len(angles), 9)], 1)

    joints, h = q.shape[1], 1e-6
    eye = torch.eye(joints, dtype=q.dtype)
    shifted = torch.cat([q[:, None, :] + h * eye, q[:, None, :] - h * eye], 1).reshape(-1, joints)
    ahead, behind = pose(shifted).reshape(len(q), 2, joints, -1).unbind(1)
    jacobian = ((ahead - behind) / (2 * h)).transpose(1, 2)  # (B, 12, J): d pose / d q by central differences
    metric = jacobian.transpose(1, 2) @ jacobian + 1e-4 * eye
    direction = -torch.linalg.solve(metric, grad.unsqueeze(2)).squeeze(2)
    reach = (jacobian @ direction.unsqueeze(2)).squeeze(2).norm(dim=1, keepdim=True)
    direction = direction * (style.task_step / style.step) / reach.clamp(min=1e-9)
    # near a singularity a small pose step needs large joint steps: at most 4 joint-space steps' worth
    capped: torch.Tensor = direction / (direction.norm(dim=1, keepdim=True) / 4.0).clamp(min=1.0)
    return capped


def _ee_columns(builder: RawStateBuilder) -> list[int]:
    return [builder.layout.columns.index(f"{builder.layout.ee_frame}.{a}") for a in "xyz"]


def _diverse(points: np.ndarray, pool: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """Farthest-point choice of ``count`` starts: spread over the space, as the protocol asks."""
    if len(pool) <= count:
        picked: np.ndarray = pool[rng.permutation(np.resize(np.arange(len(pool)), count))]
        return picked
    chosen = [int(rng.integers(len(pool)))]
    distance = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(count - 1):
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.linalg.norm(points - points[chosen[-1]], axis=1))
    result: np.ndarray = pool[chosen]
    return result


def _climb(
    feature: Callable[[torch.Tensor, StateLayout], torch.Tensor],
    builder: RawStateBuilder,
    q: torch.Tensor,
    objects: torch.Tensor | None,
    target: torch.Tensor,
    style: TeacherStyle,
) -> torch.Tensor:
    """Starts raised to ``target`` by noise-free ascent of the ground truth (not recorded): where a person
    puts the arm before teaching, e.g. right above the laptop wherever it stands."""
    for _ in range(style.max_steps):
        q.requires_grad_(True)
        value = feature(builder(q, objects), builder.layout)
        (grad,) = torch.autograd.grad(value.sum(), q)
        low = (value < target).detach()
        if not bool(low.any()):
            break
        with torch.no_grad():
            step = 0.2 * style.step * grad / grad.norm(dim=1, keepdim=True).clamp(min=1e-9)
            q = (q + step * low.unsqueeze(1)).detach()
    return q.detach()


def _survey(
    builder: RawStateBuilder, obj: torch.Tensor, gt: str, style: TeacherStyle, rng: np.random.Generator
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The teacher's look around: uniform configurations, their raw states and ground-truth values."""
    with torch.no_grad():
        candidates = torch.as_tensor(rng.uniform(0.0, 2 * np.pi, (style.candidates, len(builder.layout.joints))))
        states = builder(candidates, obj if len(obj) else None)
        values = resolve(gt)(states, builder.layout)
    if float(values.max()) <= 0:
        msg = f"ground truth {gt} is 0 on every sampled state; check the scene's objects"
        raise UsageError(msg)
    return candidates, states, values


def _check_starts(starts: np.ndarray, joints: int) -> None:
    if starts.ndim != 2 or starts.shape[1] != joints or not np.isfinite(starts).all():
        msg = f"starts: need finite configurations of {joints} joint angles, got an array of shape {starts.shape}"
        raise UsageError(msg)


def rate_traces(
    model: RobotModel, objects: Objects, gt: str, traces: list[np.ndarray], *, seed: int, style: TeacherStyle
) -> list[tuple[float, float]]:
    """The teacher's (start, end) ratings of its traces on the paper's 0-10 scale, as labels in [0, 1]: the
    ground truth relative to the highest value it saw in its look around (the same draw as its traces')."""
    builder = RawStateBuilder(model, list(objects))
    obj = torch.tensor([objects[n] for n in objects], dtype=torch.float64).reshape(len(objects), 3)
    _, _, values = _survey(builder, obj, gt, style, seeded_rng(seed))
    ends = torch.as_tensor(np.array([[t[0], t[-1]] for t in traces]).reshape(-1, len(model.joint_names)))
    with torch.no_grad():
        rated = resolve(gt)(builder(ends, obj if len(objects) else None), builder.layout) / values.max()
    tenths = np.round(10 * rated.clamp(0.0, 1.0).numpy()).reshape(-1, 2) / 10
    return [(float(a), float(b)) for a, b in tenths]


def simulate_traces(
    model: RobotModel,
    objects: Objects | list[Objects],
    gt: str,
    count: int,
    *,
    seed: int,
    style: TeacherStyle | None = None,
    starts: np.ndarray | None = None,
) -> list[np.ndarray]:
    """``count`` joint-space traces from high to low ground-truth value (high first), from the teacher's own
    diverse starts or, given ``starts`` (count, J), from those configurations.

    ``objects`` is one scene for every trace, or one per trace (objects moved between traces): the
    starts are then chosen per placement, among the same sampled configurations.
    """
    style = style or TeacherStyle()
    if starts is not None:
        count = len(starts)
        _check_starts(starts, len(model.joint_names))
    if count < 1:
        raise UsageError("simulate at least one trace", parameter="count", value=count)
    per_trace = objects if isinstance(objects, list) else [objects] * count
    if len(per_trace) != count:
        msg = f"give one placement of the objects per trace ({len(per_trace)} for {count} traces)"
        raise UsageError(msg, parameter="objects", value=len(per_trace))
    feature = resolve(gt)
    names = list(per_trace[0])
    builder = RawStateBuilder(model, names)
    placed = np.array([[o[n] for n in names] for o in per_trace], dtype=np.float64).reshape(count, len(names), 3)
    obj = torch.as_tensor(placed) if names else None
    ee_z = builder.layout.columns.index(f"{model.ee_frame}.z")
    rng = seeded_rng(seed)
    with torch.no_grad():
        candidates = torch.as_tensor(rng.uniform(0.0, 2 * np.pi, (style.candidates, len(model.joint_names))))
    q = torch.empty(count, len(model.joint_names), dtype=torch.float64)
    peak = torch.empty(count, dtype=torch.float64)
    configs, which = np.unique(placed.reshape(count, -1), axis=0, return_inverse=True)
    for c, config in enumerate(configs):  # one scene: one placement of the objects, all traces together
        members = np.flatnonzero(which.reshape(-1) == c)
        with torch.no_grad():
            states = builder(candidates, torch.as_tensor(config).reshape(-1, 3) if names else None)
            values = feature(states, builder.layout)
        top = float(values.max())
        if top <= 0:
            msg = f"ground truth {gt} is 0 on every sampled state; check the scene's objects"
            raise UsageError(msg)
        peak[members] = top
        usable = (values >= style.start_above * top) & (states[:, ee_z] > 0.05)
        pool = torch.nonzero(usable).flatten().numpy()
        if len(pool) < len(members):
            pool = torch.argsort(values, descending=True)[: len(members)].numpy()
        if starts is None:
            chosen = _diverse(states[pool][:, _ee_columns(builder)].numpy(), pool, len(members), rng)
            q[members] = candidates[chosen]
    if starts is not None:
        q = torch.as_tensor(starts, dtype=torch.float64).clone()
    elif len(configs) > 1:  # moved objects: few sampled configurations may be near a placement's peak
        peak[:] = peak.max()
        q = _climb(feature, builder, q, obj, style.start_above * peak, style)
    paths = [[q[i].numpy().copy()] for i in range(count)]
    active = np.ones(count, bool)
    for walked in range(style.max_steps):
        q.requires_grad_(True)
        value = feature(builder(q, obj), builder.layout)
        (grad,) = torch.autograd.grad(value.sum(), q)
        with torch.no_grad():
            flat = grad.norm(dim=1) < 1e-9
            direction = _descent(model, q.detach(), grad, style)
            wrong_way = torch.as_tensor(rng.random(count) < style.violation).unsqueeze(1)
            size = torch.where(wrong_way, -0.3 * style.step, style.step)
            step = size * direction + torch.as_tensor(rng.normal(0.0, style.noise, q.shape))
            q = (q + step).detach()
            done = ((value / peak < style.stop_below) | flat) & (walked >= style.min_steps)
        for i in np.flatnonzero(active):
            if done[i]:
                active[i] = False
            else:
                paths[i].append(q[i].numpy().copy())
        if not active.any():
            break
    return [np.asarray(p) if len(p) > 1 else np.repeat(np.asarray(p), 2, axis=0) for p in paths]


@dataclass(frozen=True)
class SimulatedRecording:
    """What a simulated teaching session wrote."""

    path: Path
    traces: list[np.ndarray]
    order: Order
    fmt: Format
    objects: list[Objects]  # where the scene's objects were in each trace (as the annotations say)


#: Memory a simulated state may take until its recording is written (its angles, kinematics and message,
#: with a margin): a run that cannot fit is refused before it starts.
BYTES_PER_STEP = 2048


def simulate_recording(
    output: Path,
    model: RobotModel,
    scene: Scene | None,
    gt: str,
    count: int,
    *,
    seed: int,
    fmt: Format = Format.mcap,
    order: Order = Order.decreasing,
    style: TeacherStyle | None = None,
    starts: Starts | None = None,
) -> SimulatedRecording:
    """Simulate feature traces and write them, in the taught ``order``, as a recording with annotations.

    From given ``starts`` the person cannot begin where the feature is highest, so, as the paper allows for
    such traces, it rates every trace's start and end (0-10, written as labels in [0, 1]).
    """
    from ferlctl import __version__
    from ferlctl.artefacts import sha256_path, staged_path
    from ferlctl.recordings.writers import Session, write_recording

    style = style or TeacherStyle()
    if starts is not None:  # an asked-for start: a few steps even where the feature is already low
        count = len(starts.q)
        style = replace(style, min_steps=max(style.min_steps, 2))
    runtime.ensure_fits(count, style.max_steps * BYTES_PER_STEP, "simulated traces", parameter="count")
    placed = scene.trace_objects(count, seed) if scene else [{}] * count  # the scene's per_trace moves objects
    q = starts.q if starts is not None else None
    traces = simulate_traces(model, placed, gt, count, seed=seed, style=style, starts=q)  # high -> low
    labels = rate_traces(model, placed[0], gt, traces, seed=seed, style=style) if starts is not None else []
    if order is Order.increasing:
        traces = [t[::-1] for t in traces]
        labels = [(end, start) for start, end in labels]
    record = {
        "stage": "simulate traces",
        "ferlctl_version": __version__,
        "ground_truth": gt,
        "seed": str(seed),
        "traces": str(len(traces)),
        "order": str(order),
        "moves": str(style.moves),
        "robot": model.source,
        "urdf_sha256": model.urdf_sha256,
        "scene": scene.source or "" if scene else "",
        "scene_sha256": sha256_path(Path(scene.source)) if scene and scene.source else "",
        **({"starts": str(starts.path), "starts_sha256": sha256_path(starts.path)} if starts else {}),
    }
    session = Session(
        traces,
        model.joint_names,
        hold=5,
        order=str(order),
        provenance=record,
        objects=[{k: list(v) for k, v in objects.items()} for objects in placed],
        start_labels=[start for start, _ in labels],
        end_labels=[end for _, end in labels],
    )
    with staged_path(output) as target:
        write_recording(target, session, fmt)
    return SimulatedRecording(output, traces, order, fmt, placed)
