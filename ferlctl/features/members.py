"""What an ensemble member trains on and what comes out, how members are split over worker processes,
and how a worker sends its trained members back (a numpy archive, no pickles)."""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.features.network import Architecture

if TYPE_CHECKING:
    from ferlctl.features.options import TrainConfig
    from ferlctl.features.tuples import TupleSet


@dataclass(frozen=True)
class MemberData:
    """What one member learns from: its seed, tuples, and the training rows (for normaliser and bonus).

    ``source`` picks the state matrix (of the ensemble's inputs) the rows index; ``epochs``, when set,
    replaces the configuration's (e.g. the trace check's networks beside a feature's, in one run).
    ``curve``: record the loss after every epoch (a feature's loss curve); off for networks whose curve
    nobody reads (selection's candidates, the trace check's folds), which then train without scoring it.
    """

    seed: int
    tuples: TupleSet
    rows: np.ndarray
    source: int = 0
    epochs: int | None = None
    curve: bool = True


@dataclass
class TrainedMember:
    """A trained network with its normaliser (min/max raw output over its training states)."""

    seed: int
    params: list[torch.Tensor]
    minimum: float
    maximum: float
    losses: list[float] = field(default_factory=list)
    degenerate: bool = False


#: Fixed cost of a training step in units of one member's arithmetic in it (measured: 1 member 0.46 ms
#: per step, 10 members 1.4 ms)
_STEP_OVERHEAD = 3.0


def partition(members: list[MemberData], config: TrainConfig, parts: int) -> list[list[int]]:
    """Member indices split over ``parts`` workers, largest first, each to the worker it delays least.

    A worker's time is its steps (its largest member's batches times epochs) times the fixed step cost
    plus its members' batches.
    """
    steps = [math.ceil(len(m.tuples) / config.batch) * (m.epochs or config.epochs) for m in members]
    groups: list[list[int]] = [[] for _ in range(parts)]

    def cost(group: list[int]) -> float:
        return max(steps[e] for e in group) * _STEP_OVERHEAD + sum(steps[e] for e in group)

    for e in sorted(range(len(members)), key=lambda e: -steps[e]):
        min(groups, key=lambda g: cost([*g, e])).append(e)
    return [sorted(g) for g in groups if g]


def pack(trained: list[TrainedMember]) -> bytes:
    """Trained members as a numpy archive (no pickles): what a worker sends back."""
    flats = [torch.cat([p.reshape(-1) for p in m.params]).numpy() for m in trained]
    params = np.zeros((len(flats), max(len(f) for f in flats)), np.float32)
    for e, flat in enumerate(flats):
        params[e, : len(flat)] = flat
    epochs = max(len(m.losses) for m in trained)
    buffer = io.BytesIO()
    np.savez(
        buffer,
        seed=np.array([m.seed for m in trained], np.int64),
        inputs=np.array([m.params[0].shape[0] for m in trained], np.int64),
        params=params,
        minimum=np.array([m.minimum for m in trained]),
        maximum=np.array([m.maximum for m in trained]),
        losses=np.array([m.losses + [0.0] * (epochs - len(m.losses)) for m in trained]),
        epochs=np.array([len(m.losses) for m in trained], np.int64),
        degenerate=np.array([m.degenerate for m in trained]),
    )
    return buffer.getvalue()


def unpack(payload: bytes, config: TrainConfig) -> list[TrainedMember]:
    """The members of :func:`pack`, read back with pickles refused."""
    with np.load(io.BytesIO(payload), allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    members = []
    for e, flat in enumerate(arrays["params"]):
        shapes = [
            s
            for fan_in, fan_out in Architecture(int(arrays["inputs"][e]), config.layers, config.units).shapes()
            for s in ((fan_in, fan_out), (1, fan_out))
        ]
        params, offset = [], 0
        for rows, cols in shapes:
            params.append(torch.from_numpy(flat[offset : offset + rows * cols].reshape(rows, cols).copy()))
            offset += rows * cols
        losses = [float(v) for v in arrays["losses"][e][: int(arrays["epochs"][e])]]
        members.append(
            TrainedMember(
                int(arrays["seed"][e]),
                params,
                float(arrays["minimum"][e]),
                float(arrays["maximum"][e]),
                losses,
                bool(arrays["degenerate"][e]),
            )
        )
    return members
