"""Raw states for 1,000,000 JACO2 configurations (float32, all 97 columns) on the CPU.

Beside ferlctl's batched kernel: the naive use of pytorch-kinematics (``forward_kinematics`` dict
plus ``get_matrix()`` per frame, one big batch) and its tensor API, in the same run.
"""

from __future__ import annotations

import time

import torch

from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel

N = 1_000_000
CHUNK = 16_384


def _timed(fn: object, repeats: int = 1) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()  # type: ignore[operator]
        best = min(best, time.perf_counter() - start)
    return best


def _chunks(q: torch.Tensor, size: int) -> list[torch.Tensor]:
    return list(torch.split(q, size))


def run() -> None:
    """Print states/s for each approach, the backward figure, and the split FK vs assembly."""
    model = RobotModel.load()
    builder = RawStateBuilder(model, ["human", "laptop"])
    objects = torch.tensor([[-0.2, -0.5, 0.6], [-0.8, 0.0, 0.0]])
    q = torch.rand(N, 7, generator=torch.Generator().manual_seed(0)) * 6.283
    frames = model.frame_names
    chain = model.chain
    for threads in (1, 2):
        torch.set_num_threads(threads)
        print(f"-- {threads} thread(s)")

        def ours() -> None:
            with torch.no_grad():
                for part in _chunks(q, CHUNK):
                    builder(part, objects)

        def fk_only() -> None:
            with torch.no_grad():
                for part in _chunks(q, CHUNK):
                    model.frames(part)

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
                for part in _chunks(q, CHUNK):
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

        def backward() -> None:
            for part in _chunks(q, CHUNK):
                x = part.clone().requires_grad_(True)
                builder(x, objects).sum().backward()

        total = _timed(ours, 2)
        fk = _timed(fk_only, 2)
        print(
            f"ferlctl raw states      {N / total:>12,.0f} states/s  ({total:.2f} s for 1M; FK {fk:.2f} s, "
            f"state assembly {total - fk:.2f} s)"
        )
        print(f"  forward + backward    {N / _timed(backward):>12,.0f} states/s")
        print(f"pk tensor API, chunked  {N / _timed(pk_tensor):>12,.0f} states/s")
        if threads == 1:
            print(f"pk naive dict, 1 batch  {N / _timed(naive):>12,.0f} states/s")
    torch.set_num_threads(1)
    for size in (4_096, 16_384, 65_536, 262_144):

        def sized(size: int = size) -> None:
            with torch.no_grad():
                for part in _chunks(q, size):
                    builder(part, objects)

        print(f"chunk {size:>7,}: {N / _timed(sized):>12,.0f} states/s")
