"""A simulated teacher: feature traces as the paper's protocol asks a person to give them.

Appendix "Protocols for Feature Trace Collection": start in diverse states where the feature is
high and move the arm until it is near 0. Here the arm follows the ground truth's gradient through
the differentiable kinematics in joint space, with human-like noise and occasional small steps
the wrong way, all traces at once. Deterministic for a seed. The traces are written as real
recordings (ROS1 bag, rosbag2 or MCAP of JointState with annotations) so they take the same path
through ``ferlctl ingest`` as a lab's recordings.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.errors import UsageError
from ferlctl.groundtruth import resolve
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.seeding import rng as seeded_rng
from ferlctl.vocabulary import Format, Order

if TYPE_CHECKING:

    from ferlctl.features.suggest import Starts
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.scene import Objects, Scene


@dataclass(frozen=True)
class TeacherStyle:
    """How the simulated person moves (joint-space step sizes in rad, probabilities per step)."""

    step: float = 0.05
    noise: float = 0.008
    violation: float = 0.05
    stop_below: float = 0.03
    max_steps: int = 100
    candidates: int = 8192
    start_above: float = 0.92
    min_steps: int = 0  # steps taken even where the feature is already low (a start the person was asked for)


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
    objects: Objects,
    gt: str,
    count: int,
    *,
    seed: int,
    style: TeacherStyle | None = None,
    starts: np.ndarray | None = None,
) -> list[np.ndarray]:
    """``count`` joint-space traces from high to low ground-truth value (high first), from the teacher's own
    diverse starts or, given ``starts`` (count, J), from those configurations."""
    style = style or TeacherStyle()
    if starts is not None:
        count = len(starts)
        _check_starts(starts, len(model.joint_names))
    if count < 1:
        raise UsageError("simulate at least one trace", parameter="count", value=count)
    feature = resolve(gt)
    builder = RawStateBuilder(model, list(objects))
    obj = torch.tensor([objects[n] for n in objects], dtype=torch.float64).reshape(len(objects), 3)
    ee_z = builder.layout.columns.index(f"{model.ee_frame}.z")
    rng = seeded_rng(seed)
    candidates, states, values = _survey(builder, obj, gt, style, rng)
    peak = float(values.max())
    usable = (values >= style.start_above * peak) & (states[:, ee_z] > 0.05)
    pool = torch.nonzero(usable).flatten().numpy()
    if len(pool) < count:
        pool = torch.argsort(values, descending=True)[: max(count, 1)].numpy()
    if starts is None:
        q = candidates[_diverse(states[pool][:, _ee_columns(builder)].numpy(), pool, count, rng)].clone()
    else:
        q = torch.as_tensor(starts, dtype=torch.float64).clone()
    paths = [[q[i].numpy().copy()] for i in range(count)]
    active = np.ones(count, bool)
    for walked in range(style.max_steps):
        q.requires_grad_(True)
        value = feature(builder(q, obj if len(objects) else None), builder.layout)
        (grad,) = torch.autograd.grad(value.sum(), q)
        with torch.no_grad():
            norm = grad.norm(dim=1, keepdim=True)
            flat = norm[:, 0] < 1e-9
            direction = -grad / norm.clamp(min=1e-9)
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
    starts: Starts | None = None,
) -> SimulatedRecording:
    """Simulate feature traces and write them, in the taught ``order``, as a recording with annotations.

    From given ``starts`` the person cannot begin where the feature is highest, so, as the paper allows for
    such traces, it rates every trace's start and end (0-10, written as labels in [0, 1]).
    """
    from ferlctl import __version__
    from ferlctl.artefacts import sha256_path, staged_path
    from ferlctl.recordings.writers import Session, write_recording

    objects = scene.objects if scene else {}
    style = TeacherStyle(min_steps=2) if starts is not None else TeacherStyle()
    q = starts.q if starts is not None else None
    traces = simulate_traces(model, objects, gt, count, seed=seed, style=style, starts=q)  # high -> low
    labels = rate_traces(model, objects, gt, traces, seed=seed, style=style) if starts is not None else []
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
        objects=[{k: list(v) for k, v in objects.items()}] * len(traces),
        start_labels=[start for start, _ in labels],
        end_labels=[end for _, end in labels],
    )
    with staged_path(output) as target:
        write_recording(target, session, fmt)
    return SimulatedRecording(output, traces, order, fmt)
