"""Evaluation test sets: joint angles uniform in [0, 2pi)^J through the kinematics stage."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.errors import UsageError
from ferlctl.kinematics.layout import RawStateBuilder, StateLayout

if TYPE_CHECKING:
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.scene import Objects


def make_testset(
    model: RobotModel, objects: Objects, count: int, *, seed: int, above_table: bool = False
) -> tuple[np.ndarray, StateLayout]:
    """``count`` raw states (float64) with angles uniform in [0, 2pi); optionally EE above the table.

    Above-table sets are drawn by rejection in batches from the same seeded stream, so the result
    depends only on (robot, objects, count, seed).
    """
    if count < 1:
        msg = f"-n {count}: a test set needs at least one state"
        raise UsageError(msg)
    builder = RawStateBuilder(model, list(objects))
    positions = np.array([objects[n] for n in objects], dtype=np.float64).reshape(len(objects), 3)
    rng = np.random.default_rng(seed)
    z_column = builder.layout.columns.index(f"{model.ee_frame}.z")
    kept: list[np.ndarray] = []
    have = 0
    while have < count:
        q = rng.uniform(0.0, 2.0 * np.pi, size=(count if not above_table else 2 * count, len(model.joint_names)))
        states = builder.build(q, positions if len(objects) else None, dtype=torch.float64)
        if above_table:
            states = states[states[:, z_column] > 0.0]
        kept.append(states)
        have += len(states)
    return np.concatenate(kept)[:count], builder.layout
