"""Raw states for 1,000,000 JACO2 configurations (float32, all 97 columns) on the CPU.

Beside ferlctl's batched kernel (16k-state chunks, the fastest size measured; 4k and 64k within
15%, 256k 30% slower): pytorch-kinematics' tensor API, chunked the same way, and its naive use
(``forward_kinematics`` dict plus ``get_matrix()`` per frame, one big batch), in the same run. One
thread, best of two, except the naive use (once) and the two-thread figures (once each).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import torch

from benchmarks.table import Row
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel

if TYPE_CHECKING:
    from collections.abc import Callable

N = 1_000_000
CHUNK = 16_384


def _timed(fn: Callable[[], object], repeats: int = 1, clock: Callable[[], float] = time.process_time) -> float:
    """Best seconds of ``repeats`` calls: CPU by default, wall for the two-thread runs."""
    best = float("inf")
    for _ in range(repeats):
        start = clock()
        fn()
        best = min(best, clock() - start)
    return best


def run() -> list[Row]:
    """States/s of ferlctl beside pytorch-kinematics, one and two threads, and the backward pass."""
    model = RobotModel.load()
    builder = RawStateBuilder(model, ["human", "laptop"])
    objects = torch.tensor([[-0.2, -0.5, 0.6], [-0.8, 0.0, 0.0]])
    q = torch.rand(N, 7, generator=torch.Generator().manual_seed(0)) * 6.283
    chunks = list(torch.split(q, CHUNK))
    frames = model.frame_names
    chain = model.chain

    def ours() -> None:
        with torch.no_grad():
            for part in chunks:
                builder(part, objects)

    def backward() -> None:
        for part in chunks:
            x = part.clone().requires_grad_(True)
            builder(x, objects).sum().backward()

    def naive() -> None:
        with torch.no_grad():
            fk = chain.forward_kinematics(q)
            parts = [q]
            parts += [fk[f].get_matrix()[:, :3, :3].reshape(N, 9) for f in frames]
            parts += [fk[f].get_matrix()[:, :3, 3] for f in frames]
            torch.cat([*parts, objects.reshape(1, 6).expand(N, 6)], 1)

    def pk_tensor() -> None:
        with torch.no_grad():
            index = [chain.frame_to_idx[f] for f in frames]
            for part in chunks:
                t = chain.forward_kinematics_tensor(part)[index]
                b = part.shape[0]
                torch.cat(
                    [
                        part,
                        t[..., :3, :3].transpose(0, 1).reshape(b, 63),
                        t[..., :3, 3].transpose(0, 1).reshape(b, 21),
                        objects.reshape(1, 6).expand(b, 6),
                    ],
                    1,
                )

    rows = []
    torch.set_num_threads(1)
    figure = "raw states, 1M configurations, 1 thread"
    mine = N / _timed(ours, 2)
    rows.append(
        Row("kinematics", figure, mine, "states/s", "pytorch-kinematics tensor API, chunked", N / _timed(pk_tensor, 2))
    )
    rows.append(
        Row("kinematics", figure, mine, "states/s", "pytorch-kinematics dict + get_matrix()", N / _timed(naive))
    )
    rows.append(Row("kinematics", "raw states forward + backward, 1 thread", N / _timed(backward), "states/s"))
    torch.set_num_threads(2)
    two = "raw states, 1M configurations, 2 threads"
    rows.append(
        Row(
            "kinematics",
            two,
            N / _timed(ours),
            "states/s",
            "pytorch-kinematics tensor API, chunked",
            N / _timed(pk_tensor),
        )
    )
    torch.set_num_threads(1)
    return rows
