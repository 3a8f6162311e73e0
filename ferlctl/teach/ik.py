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
    reaches: damped least squares from ``q``, clamped to the joint limits after every step."""
    goal = torch.as_tensor(target, dtype=torch.float64)
    lower, upper = (torch.as_tensor(side) for side in model.limits.T)

    joints = len(model.joint_names)
    eye = torch.eye(joints, dtype=torch.float64)
    angles = torch.as_tensor(clamp(model, np.asarray(q, dtype=np.float64)))
    for _ in range(ITERATIONS):
        # the position and its Jacobian by central differences, in one batched forward pass
        probes = torch.cat([angles.reshape(1, -1), angles + STEP * eye, angles - STEP * eye])
        with torch.no_grad():
            positions: torch.Tensor = model.frames(probes, [model.ee_frame])[1][:, 0]
        error = goal - positions[0]
        if float(error.norm()) < TOLERANCE:
            break
        jacobian = ((positions[1 : joints + 1] - positions[joints + 1 :]) / (2 * STEP)).T  # (3, J)
        metric = jacobian @ jacobian.T + DAMPING**2 * torch.eye(3, dtype=torch.float64)
        step = jacobian.T @ torch.linalg.solve(metric, error)
        step = step / max(1.0, float(step.abs().max()) / MAX_STEP)
        angles = torch.clamp(angles + step, lower, upper)
    result: np.ndarray = angles.numpy().copy()
    return result
