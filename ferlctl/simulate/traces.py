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


def simulate_traces(
    model: RobotModel,
    objects: Objects,
    gt: str,
    count: int,
    *,
    seed: int,
    style: TeacherStyle | None = None,
) -> list[np.ndarray]:
    """``count`` joint-space traces from high to low ground-truth value (high first)."""
    style = style or TeacherStyle()
    if count < 1:
        raise UsageError("simulate at least one trace", parameter="count", value=count)
    feature = resolve(gt)
    builder = RawStateBuilder(model, list(objects))
    obj = torch.tensor([objects[n] for n in objects], dtype=torch.float64).reshape(len(objects), 3)
    ee_z = builder.layout.columns.index(f"{model.ee_frame}.z")
    rng = seeded_rng(seed)
    with torch.no_grad():
        candidates = torch.as_tensor(rng.uniform(0.0, 2 * np.pi, (style.candidates, len(model.joint_names))))
        states = builder(candidates, obj if len(objects) else None)
        values = feature(states, builder.layout)
    peak = float(values.max())
    if peak <= 0:
        msg = f"ground truth {gt} is 0 on every sampled state; check the scene's objects"
        raise UsageError(msg)
    usable = (values >= style.start_above * peak) & (states[:, ee_z] > 0.05)
    pool = torch.nonzero(usable).flatten().numpy()
    if len(pool) < count:
        pool = torch.argsort(values, descending=True)[: max(count, 1)].numpy()
    q = candidates[_diverse(states[pool][:, _ee_columns(builder)].numpy(), pool, count, rng)].clone()
    paths = [[q[i].numpy().copy()] for i in range(count)]
    active = np.ones(count, bool)
    for _ in range(style.max_steps):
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
            done = (value / peak < style.stop_below) | flat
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
) -> SimulatedRecording:
    """Simulate feature traces and write them, in the taught ``order``, as a recording with annotations."""
    from ferlctl import __version__
    from ferlctl.artefacts import sha256_path, staged_path
    from ferlctl.recordings.writers import Session, write_recording

    objects = scene.objects if scene else {}
    traces = simulate_traces(model, objects, gt, count, seed=seed)  # high -> low
    if order is Order.increasing:
        traces = [t[::-1] for t in traces]
    record = {
        "stage": "simulate traces",
        "ferlctl_version": __version__,
        "ground_truth": gt,
        "seed": str(seed),
        "traces": str(count),
        "order": str(order),
        "robot": model.source,
        "urdf_sha256": model.urdf_sha256,
        "scene": scene.source or "" if scene else "",
        "scene_sha256": sha256_path(Path(scene.source)) if scene and scene.source else "",
    }
    session = Session(
        traces,
        model.joint_names,
        hold=5,
        order=str(order),
        provenance=record,
        objects=[{k: list(v) for k, v in objects.items()}] * len(traces),
    )
    with staged_path(output) as target:
        write_recording(target, session, fmt)
    return SimulatedRecording(output, traces, order, fmt)
