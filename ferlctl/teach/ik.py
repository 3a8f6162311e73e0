"""Inverse kinematics for the teaching handle: damped least squares on the robot's own chain.

The person drags the end effector's position; the arm follows with the smallest joint change that
reaches it (orientation stays free). Position limits from the URDF are respected by clamping; continuous
joints have none and are never wrapped, so a trace stays continuous however far a joint turns.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:
    from ferlctl.kinematics import RobotModel

ITERATIONS = 60
DAMPING = 0.02  # metres: keeps the steps bounded near singularities
MAX_STEP = 0.2  # rad per iteration
TOLERANCE = 1e-6  # metres
STEP = 1e-6  # rad, of the central differences


def ee_position(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """The end effector's position (3,) at joint angles ``q`` (J,)."""
    with torch.no_grad():
        _, position = model.frames(torch.as_tensor(q, dtype=torch.float64).reshape(1, -1), [model.ee_frame])
    result: np.ndarray = position[0, 0].numpy()
    return result


def clamp(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Joint angles inside the URDF's position limits (continuous joints are unbounded)."""
    clamped: np.ndarray = np.clip(q, model.limits[:, 0], model.limits[:, 1])
    return clamped


def solve_ik(model: RobotModel, q: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Joint angles near ``q`` (J,) that put the end effector at ``target`` (3,), or as close as the chain
    reaches (``solve_ik_batch`` of one)."""
    solved: np.ndarray = solve_ik_batch(model, np.reshape(q, (1, -1)), np.reshape(target, (1, 3)))[0]
    return solved


def solve_ik_batch(model: RobotModel, q: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Joint angles (B, J) near each row of ``q`` (B, J) that put the end effector at the row's target (B, 3), or
    as close as the chain reaches: damped least squares from ``q``, clamped to the joint limits after every
    step; a row stops once within ``TOLERANCE``, and the others go on in one batched forward pass."""
    goal = torch.as_tensor(targets, dtype=torch.float64).reshape(-1, 3)
    lower, upper = (torch.as_tensor(side) for side in model.limits.T)
    joints = len(model.joint_names)
    eye = torch.eye(joints, dtype=torch.float64)
    angles = torch.as_tensor(clamp(model, np.asarray(q, dtype=np.float64).reshape(len(goal), joints)))
    active = torch.arange(len(goal))
    for _ in range(ITERATIONS):
        # each row's position and its Jacobian by central differences
        rows = angles[active].unsqueeze(1)
        probes = torch.cat([rows, rows + STEP * eye, rows - STEP * eye], dim=1)  # (A, 2J + 1, J)
        with torch.no_grad():
            positions = model.frames(probes.reshape(-1, joints), [model.ee_frame])[1].reshape(len(active), -1, 3)
        error = goal[active] - positions[:, 0]
        moving = error.norm(dim=1) >= TOLERANCE
        if not bool(moving.any()):
            break
        active, positions, error = active[moving], positions[moving], error[moving]
        jacobian = ((positions[:, 1 : joints + 1] - positions[:, joints + 1 :]) / (2 * STEP)).transpose(1, 2)
        metric = jacobian @ jacobian.transpose(1, 2) + DAMPING**2 * torch.eye(3, dtype=torch.float64)
        step = (jacobian.transpose(1, 2) @ torch.linalg.solve(metric, error.unsqueeze(2))).squeeze(2)  # (A, J)
        step = step / torch.clamp(step.abs().amax(dim=1, keepdim=True) / MAX_STEP, min=1.0)
        angles[active] = torch.clamp(angles[active] + step, lower, upper)
    result: np.ndarray = angles.numpy().copy()
    return result
