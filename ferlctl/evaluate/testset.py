"""Evaluation test sets: joint angles uniform in [0, 2pi)^J through the kinematics stage."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl import runtime
from ferlctl.errors import UsageError
from ferlctl.kinematics.layout import RawStateBuilder, StateLayout
from ferlctl.kinematics.states import StatesResult, states_document, states_table
from ferlctl.seeding import rng
from ferlctl.vocabulary import Precision

if TYPE_CHECKING:
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.scene import Objects


#: Peak memory per state and raw-state column while a test set is drawn and tabled (measured 17 bytes: the
#: float64 states, the kinematics' temporaries and the table; taken with a margin).
BYTES_PER_COLUMN = 32


def make_testset(
    model: RobotModel, objects: Objects, count: int, *, seed: int, above_table: bool = False
) -> tuple[np.ndarray, StateLayout]:
    """``count`` raw states (float64) with angles uniform in [0, 2pi); optionally EE above the table.

    Above-table sets are drawn by rejection in batches from the same seeded stream, so the result
    depends only on (robot, objects, count, seed).
    """
    if count < 1:
        raise UsageError("a test set needs at least one state", parameter="count", value=count)
    builder = RawStateBuilder(model, list(objects))
    per_state = BYTES_PER_COLUMN * len(builder.layout.columns) * (2 if above_table else 1)  # draws twice as many
    runtime.ensure_fits(count, per_state, "test states", parameter="count")
    positions = np.array([objects[n] for n in objects], dtype=np.float64).reshape(len(objects), 3)
    draw = rng(seed)
    z_column = builder.layout.columns.index(f"{model.ee_frame}.z")
    kept: list[np.ndarray] = []
    have = 0
    while have < count:
        q = draw.uniform(0.0, 2.0 * np.pi, size=(count if not above_table else 2 * count, len(model.joint_names)))
        states = builder.build(q, positions if len(objects) else None, dtype=torch.float64)
        if above_table:
            states = states[states[:, z_column] > 0.0]
        kept.append(states)
        have += len(states)
    return np.concatenate(kept)[:count], builder.layout


def testset_states(
    model: RobotModel, objects: Objects, count: int, *, seed: int, above_table: bool = False
) -> StatesResult:
    """A test set as a states artefact (one pseudo-trace 0, steps 0..n-1) with its test-set facts."""
    x, layout = make_testset(model, objects, count, seed=seed, above_table=above_table)
    table = states_table(layout, x, np.zeros(len(x), np.int32), np.arange(len(x), dtype=np.int32))
    metadata = {
        "states": states_document(layout, model, Precision.float64, objects),
        "testset": {"n": count, "seed": seed, "above_table": above_table, "angles": "uniform [0, 2pi)"},
    }
    return StatesResult(table, metadata)
