"""Calibrating a robot model: per-frame error of its kinematics against recorded frames."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.errors import KinematicsError, UsageError
from ferlctl.kinematics.states import read_states

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.kinematics.model import RobotModel


@dataclass
class FrameError:
    """Largest error of one frame against recorded frames."""

    frame: str
    rotation: float
    position: float


def check_tolerance(tolerance: float | None) -> float | None:
    """A tolerance the worst error can exceed: finite and not negative (``nan`` would pass every check)."""
    if tolerance is not None and not (math.isfinite(tolerance) and tolerance >= 0):
        raise UsageError("give a finite error of 0 or more", parameter="tolerance", value=tolerance)
    return tolerance


def check_against(model: RobotModel, recorded: np.ndarray, dtype: torch.dtype) -> list[FrameError]:
    """Per-frame max abs error of the model against rows laid out as angles, rotations, positions."""
    joints, frames = len(model.joint_names), len(model.frame_names)
    needed = joints + 12 * frames
    if recorded.ndim != 2 or recorded.shape[1] < needed:
        msg = f"recorded rows need {needed} columns (angles, 9 rotation and 3 position entries per frame)"
        raise KinematicsError(msg)
    with torch.no_grad():
        rotations, positions = model.frames(torch.as_tensor(recorded[:, :joints], dtype=dtype))
    rot_err = np.abs(
        rotations.double().numpy().reshape(len(recorded), frames, 9)
        - recorded[:, joints : joints + 9 * frames].reshape(-1, frames, 9)
    ).max(axis=(0, 2))
    pos_err = np.abs(positions.double().numpy() - recorded[:, joints + 9 * frames : needed].reshape(-1, frames, 3))
    return [
        FrameError(f, float(r), float(p))
        for f, r, p in zip(model.frame_names, rot_err, pos_err.max(axis=(0, 2)), strict=True)
    ]


def load_recorded_frames(path: Path, model: RobotModel) -> np.ndarray:
    """Recorded frames from a FERL ``.npz`` (rows: angles, rotations, positions[, objects]) or a states Parquet."""
    needed = len(model.joint_names) + 12 * len(model.frame_names)
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as archive:
                rows = np.concatenate([np.atleast_2d(archive[k]) for k in sorted(archive.files)])
        except (OSError, ValueError) as err:
            msg = f"{path}: not a readable .npz of recorded frames ({err})"
            raise KinematicsError(msg) from None
        if rows.shape[1] < needed:
            need = f"{model.source} needs {needed} (angles, rotations, positions)"
            msg = f"{path}: rows have {rows.shape[1]} columns; {need}"
            raise KinematicsError(msg)
        return rows[:, :needed]
    states = read_states(path)
    layout = states.layout
    if list(layout.joints) != model.joint_names or list(layout.frames) != model.frame_names:
        msg = f"{path}: its joints/frames differ from {model.source}"
        raise KinematicsError(msg)
    return states.x[:, :needed]
