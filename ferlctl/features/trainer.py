"""FERL training of an ensemble of feature networks in one process, with hand-written backward passes.

For a 64-unit MLP and 32-tuple batches, eager autograd and ``torch.optim.Adam`` cost ~0.4-0.6 ms
per step on these CPUs, almost all of it per-op overhead. Here each step is a fixed, short list of
batched kernels over all members at once: gather the batch's states, ``baddbmm`` per layer, the
fused ATen backward kernels of leaky ReLU and softplus, and Adam on one flat parameter buffer.
The maths is that of the paper's loss (Eq. 2-3, Bradley-Terry) and of ``torch.optim.Adam`` with
L2 weight decay; the tests compare the gradients with autograd.

Members may train on different tuple sets (e.g. different random trace subsets): each member
shuffles its own tuples with its own seed; a member whose epoch has fewer batches sits out the
remaining steps (no Adam update), so every member equals a training of its own.
"""

from __future__ import annotations

import io
import itertools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl import runtime
from ferlctl.errors import FeatureError
from ferlctl.features.network import NEGATIVE_SLOPE, Architecture, forward_raw, init_member
from ferlctl.features.options import TrainConfig
from ferlctl.progress import SILENT
from ferlctl.seeding import rng

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from ferlctl.features.tuples import TupleSet
    from ferlctl.progress import Progress

_aten = torch.ops.aten
_F = torch.nn.functional


@dataclass(frozen=True)
class MemberData:
    """What one member learns from: its seed, tuples, and the training rows (for normaliser and bonus)."""

    seed: int
    tuples: TupleSet
    rows: np.ndarray


@dataclass
class TrainedMember:
    """A trained network with its normaliser (min/max raw output over its training states)."""

    seed: int
    params: list[torch.Tensor]
    minimum: float
    maximum: float
    losses: list[float] = field(default_factory=list)
    degenerate: bool = False


#: Elements per work unit of ATen's fused CPU Adam, which runs a vector loop and then a scalar tail.
_CHUNK = 16


class _Slabs:
    """Parameters, gradients and Adam moments of E members: one zero-padded row of floats per member.

    Padding every member's row to whole chunks of the fused Adam keeps each element on the same
    (vector) code path whether its member trains alone or beside others: unpadded, the 1-element
    output biases of an ensemble of 8 or more took the vector path, a solo run's the scalar one, and
    the two round differently (members drifted apart within the first epoch).
    """

    def __init__(self, arch: Architecture, seeds: list[int]) -> None:
        self.shapes = [s for fan_in, fan_out in arch.shapes() for s in ((fan_in, fan_out), (1, fan_out))]
        self.bounds = list(itertools.accumulate((r * c for r, c in self.shapes), initial=0))
        used = self.bounds[-1]
        count = len(seeds)
        self.param = torch.zeros(count, -(-used // _CHUNK) * _CHUNK)
        for e, seed in enumerate(seeds):
            self.param[e, :used] = torch.cat([p.reshape(-1) for p in init_member(arch, seed)])
        self.grad, self.avg, self.sq = (torch.zeros_like(self.param) for _ in range(3))
        self.padding = torch.zeros(count, self.param.shape[1] - used)
        self.count = torch.zeros(count)  # Adam steps taken, one 0-d view per member for the fused kernel
        self.rows = [list(t.unbind(0)) for t in (self.param, self.grad, self.avg, self.sq, self.count)]
        self._views: dict[int, tuple[list[torch.Tensor], list[torch.Tensor]]] = {}

    def _prefix(self, k: int) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Views of the first k members, made once: parameters (k, rows, cols), then padding, grad, count."""
        if k not in self._views:
            spans = itertools.pairwise(self.bounds)
            params = [self.param[:k, lo:hi].view(k, r, c) for (lo, hi), (r, c) in zip(spans, self.shapes, strict=True)]
            self._views[k] = params, [self.padding[:k], self.grad[:k], self.count[:k]]
        return self._views[k]

    def params(self, k: int) -> list[torch.Tensor]:
        """The first k members' parameters as stacked (k, rows, cols) views: [W1, b1, W2, b2, ...]."""
        return self._prefix(k)[0]

    def step(self, k: int, grads: list[torch.Tensor], config: TrainConfig) -> None:
        """One Adam step (torch.optim.Adam's fused CPU kernel, L2 weight decay) of the first k members."""
        padding, flat_grad, steps = self._prefix(k)[1]
        torch.cat([*grads, padding], 1, out=flat_grad)
        steps.add_(1.0)
        param, grad, avg, sq, count = (rows[:k] for rows in self.rows)
        torch._fused_adam_(
            param,
            grad,
            avg,
            sq,
            [],
            count,
            lr=config.lr,
            beta1=config.beta1,
            beta2=config.beta2,
            weight_decay=config.weight_decay,
            eps=config.eps,
            amsgrad=False,
            maximize=False,
        )

    def member(self, e: int) -> list[torch.Tensor]:
        """Member e's parameters as separate contiguous tensors."""
        return [p[e].clone() for p in self.params(len(self.rows[0]))]


def _output_range(params: list[torch.Tensor], states: torch.Tensor, rows: np.ndarray) -> tuple[float, float]:
    """Min and max raw output of one member over its training rows (the normaliser)."""
    with torch.no_grad():
        values = forward_raw(params, states[torch.as_tensor(rows)])
    return float(values.min()), float(values.max())


def _ranges(slabs: _Slabs, states: torch.Tensor, members: list[MemberData]) -> torch.Tensor:
    """Per member, max - min of the raw output over its training rows: (E, 1, 1), for the label bonus."""
    spans = []
    for e, member in enumerate(members):
        lo, hi = _output_range([p[e] for p in slabs.params(len(members))], states, member.rows)
        spans.append(hi - lo)
    return torch.tensor(spans).reshape(-1, 1, 1)


def epoch_batches(members: list[MemberData], rngs: list[np.random.Generator], batch: int) -> dict[str, torch.Tensor]:
    """One epoch of shuffled batches of every member on a common grid of steps; padding has weight 0.

    Per step and member the 2B rows are the batch's a-states then its b-states; ``y``, ``w`` and the
    label bonus ``bonus`` (steps, E, 2, B) hold each row's target seen from that row: (y, 1 - y),
    the weight twice, and (bonus_a, bonus_b). ``active`` (steps, E) says which members have a batch:
    a member with fewer tuples sits out the epoch's last steps.
    """
    counts = [len(m.tuples) for m in members]
    steps = max(math.ceil(c / batch) for c in counts)
    shape = (len(members), 2, steps * batch)
    idx = np.zeros(shape, np.int64)
    y, w, bonus = (np.zeros(shape) for _ in range(3))
    active = np.zeros((len(members), steps), bool)
    for e, (member, member_rng) in enumerate(zip(members, rngs, strict=True)):
        t, n = member.tuples, counts[e]
        order = member_rng.permutation(n)
        idx[e, :, :n] = t.a[order], t.b[order]
        y[e, 0, :n] = t.y[order]
        y[e, 1, :n] = 1.0 - y[e, 0, :n]
        bonus[e, :, :n] = t.bonus_a[order], t.bonus_b[order]
        sizes = np.minimum(batch, n - batch * np.arange(steps)).clip(min=0)  # tuples in each batch
        w[e, :, :n] = t.weight[order] / np.repeat(sizes, batch)[:n]  # batch mean, like BCE(reduction="mean")
        active[e] = sizes > 0

    def grid(values: np.ndarray) -> torch.Tensor:
        by_step = values.reshape(len(members), 2, steps, batch).transpose(2, 0, 1, 3)
        return torch.from_numpy(np.ascontiguousarray(by_step))

    return {
        "idx": grid(idx).reshape(steps, len(members), 2 * batch),
        "y": grid(y).float(),
        "w": grid(w).float(),
        "bonus": grid(bonus).float(),
        "active": torch.from_numpy(np.ascontiguousarray(active.T)),
    }


def stacked_gradients(
    params: list[torch.Tensor],
    x: torch.Tensor,
    y: torch.Tensor,
    w: torch.Tensor,
    bonus: torch.Tensor | None = None,
) -> list[torch.Tensor]:
    """Gradients of every member's loss, one (E, rows * cols) block per parameter.

    x is (E, 2B, d): a batch's a-states, then its b-states; y, w and bonus are (E, 2, B) as in
    :func:`epoch_batches`. Loss = sum_b w_b * BCE(sigmoid(f'(a_b) - f'(b_b)), y_b) with
    f' = softplus(MLP) - label bonus; seen from either state of a tuple, the gradient of its
    output is w * (sigmoid(f'(self) - f'(partner)) - target), so both halves come out of one pass.
    """
    count = x.shape[0]
    inputs, pre = [x], []
    hidden = x
    layers = len(params) // 2
    for layer in range(layers - 1):
        z = torch.baddbmm(params[2 * layer + 1], hidden, params[2 * layer])
        pre.append(z)
        hidden = _F.leaky_relu(z, NEGATIVE_SLOPE)
        inputs.append(hidden)
    # The one-unit output layer as multiply-and-reduce: bmm picks a GEMV kernel whose rounding depends
    # on the member count, which would make an ensemble member differ from the same seed trained alone.
    out_weight = params[-2].view(count, 1, -1)  # (E, 1, units)
    out = ((hidden * out_weight).sum(2) + params[-1].view(count, 1)).view(count, 2, -1)
    f = _F.softplus(out) if bonus is None else _F.softplus(out) - bonus
    g_f = (torch.sigmoid(f - f.flip(1)) - y) * w
    grad = _aten.softplus_backward(g_f, out, 1.0, 20.0).view(count, -1, 1)
    grads: list[torch.Tensor] = [grad] * len(params)  # every entry is replaced below
    grads[-2] = (hidden * grad).sum(1)
    grads[-1] = grad.sum(1)
    grad = grad * out_weight
    for layer in range(layers - 2, -1, -1):
        grad = _aten.leaky_relu_backward(grad, pre[layer], NEGATIVE_SLOPE, False)
        grads[2 * layer] = torch.bmm(inputs[layer].transpose(1, 2), grad).view(count, -1)
        grads[2 * layer + 1] = grad.sum(1)
        if layer:
            grad = torch.bmm(grad, params[2 * layer].transpose(1, 2))
    return grads


def train_ensemble(
    x: np.ndarray,
    members: list[MemberData],
    config: TrainConfig,
    progress: Progress = SILENT,
) -> list[TrainedMember]:
    """Train one network per member on the raw states ``x`` (N, d) (float32); deterministic per seed.

    With several worker processes set (:func:`ferlctl.runtime.set_workers`), the members are split
    over forked workers of one torch thread each; every member is the same, bit for bit, as when
    trained in this process or alone. Denormal floats are flushed to zero while training: late in
    training, tiny gradients and Adam moments otherwise make every kernel several times slower
    (measured 2x over 100 epochs).
    """
    if not members:
        msg = "nothing to train"
        raise FeatureError(msg)
    parts = _partition(members, config.batch, min(runtime.workers(), len(members)))
    if len(parts) == 1:
        return _train_flushed(x, members, config, progress)
    epochs = [0] * len(parts)

    def on_tick(part: int) -> None:
        slowest = min(epochs)
        epochs[part] += 1
        if min(epochs) > slowest:
            progress.advance(1)

    def task(part: list[int]) -> Callable[[Callable[[], None]], bytes]:
        def work(tick: Callable[[], None]) -> bytes:
            torch.set_num_threads(1)
            return _pack(_train_flushed(x, [members[e] for e in part], config, _Ticks(tick)))

        return work

    def describe(part: int) -> str:
        seeds = ", ".join(str(members[e].seed) for e in parts[part])
        return f"training worker {part + 1} of {len(parts)} (seeds {seeds})"

    payloads = runtime.run_forked([task(part) for part in parts], on_tick, describe)
    trained: dict[int, TrainedMember] = {}
    for part, payload in zip(parts, payloads, strict=True):
        trained.update(zip(part, _unpack(payload, config, x.shape[1]), strict=True))
    return [trained[e] for e in range(len(members))]


#: Fixed cost of a training step in units of one member's arithmetic in it (measured: 1 member 0.46 ms
#: per step, 10 members 1.4 ms)
_STEP_OVERHEAD = 3.0


def _partition(members: list[MemberData], batch: int, parts: int) -> list[list[int]]:
    """Member indices split over ``parts`` workers, largest first, each to the worker it delays least.

    A worker's time is its steps (its largest member's batches) times the fixed step cost plus its
    members' batches.
    """
    steps = [math.ceil(len(m.tuples) / batch) for m in members]
    groups: list[list[int]] = [[] for _ in range(parts)]

    def cost(group: list[int]) -> float:
        return max(steps[e] for e in group) * _STEP_OVERHEAD + sum(steps[e] for e in group)

    for e in sorted(range(len(members)), key=lambda e: -steps[e]):
        min(groups, key=lambda g: cost([*g, e])).append(e)
    return [sorted(g) for g in groups if g]


class _Ticks:
    """Progress inside a worker: every finished epoch becomes one tick to the parent."""

    def __init__(self, tick: Callable[[], None]) -> None:
        self.tick = tick

    def start(self, label: str, total: int) -> None:
        """Phases are the parent's business."""

    def advance(self, count: int = 1) -> None:
        """Tick once per unit."""
        for _ in range(count):
            self.tick()


def _pack(trained: list[TrainedMember]) -> bytes:
    """Trained members as a numpy archive (no pickles): what a worker sends back."""
    buffer = io.BytesIO()
    np.savez(
        buffer,
        seed=np.array([m.seed for m in trained], np.int64),
        params=np.stack([torch.cat([p.reshape(-1) for p in m.params]).numpy() for m in trained]),
        minimum=np.array([m.minimum for m in trained]),
        maximum=np.array([m.maximum for m in trained]),
        losses=np.array([m.losses for m in trained]),
        degenerate=np.array([m.degenerate for m in trained]),
    )
    return buffer.getvalue()


def _unpack(payload: bytes, config: TrainConfig, inputs: int) -> list[TrainedMember]:
    """The members of :func:`_pack`, read back with pickles refused."""
    shapes = [
        s
        for fan_in, fan_out in Architecture(inputs, config.layers, config.units).shapes()
        for s in ((fan_in, fan_out), (1, fan_out))
    ]
    bounds = list(itertools.accumulate((r * c for r, c in shapes), initial=0))
    with np.load(io.BytesIO(payload), allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    return [
        TrainedMember(
            int(arrays["seed"][e]),
            [
                torch.from_numpy(flat[lo:hi].reshape(r, c).copy())
                for (lo, hi), (r, c) in zip(itertools.pairwise(bounds), shapes, strict=True)
            ],
            float(arrays["minimum"][e]),
            float(arrays["maximum"][e]),
            [float(v) for v in arrays["losses"][e]],
            bool(arrays["degenerate"][e]),
        )
        for e, flat in enumerate(arrays["params"])
    ]


def _train_flushed(
    x: np.ndarray, members: list[MemberData], config: TrainConfig, progress: Progress
) -> list[TrainedMember]:
    """:func:`_train` with denormals flushed to zero."""
    torch.set_flush_denormal(True)
    try:
        return _train(x, members, config, progress)
    finally:
        torch.set_flush_denormal(False)


def _steps(
    batches: dict[str, torch.Tensor], bonus: torch.Tensor | None, members: int
) -> Iterator[tuple[int, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]]:
    """An epoch's steps: how many (leading) members have a batch, and their batch's rows of every grid."""
    counts = batches["active"].sum(1).tolist()
    grids = (batches["idx"].unbind(0), batches["y"].unbind(0), batches["w"].unbind(0))
    bonuses = bonus.unbind(0) if bonus is not None else [None] * len(counts)
    for k, idx, y, w, step_bonus in zip(counts, *grids, bonuses, strict=True):
        if k == members:
            yield k, idx, y, w, step_bonus
        else:
            yield k, idx[:k], y[:k], w[:k], None if step_bonus is None else step_bonus[:k]


def _train(x: np.ndarray, members: list[MemberData], config: TrainConfig, progress: Progress) -> list[TrainedMember]:
    """Members ranked by tuple count, so that those with a batch at a step are always the first k."""
    rank = sorted(range(len(members)), key=lambda e: -len(members[e].tuples))
    ranked = [members[e] for e in rank]
    states = torch.as_tensor(x, dtype=torch.float32)
    slabs = _Slabs(Architecture(states.shape[1], config.layers, config.units), [m.seed for m in ranked])
    rngs = [rng(m.seed) for m in ranked]
    labelled = any(m.tuples.labelled for m in ranked)
    curves: list[list[float]] = [[] for _ in ranked]
    for _epoch in range(config.epochs):
        batches = epoch_batches(ranked, rngs, config.batch)
        bonus = batches["bonus"] * _ranges(slabs, states, ranked).unsqueeze(0) if labelled else None
        for k, idx, y, w, step_bonus in _steps(batches, bonus, len(ranked)):
            slabs.step(k, stacked_gradients(slabs.params(k), _F.embedding(idx, states), y, w, step_bonus), config)
        everyone = slabs.params(len(ranked))
        for e, member in enumerate(ranked):
            curves[e].append(ferl_loss(states, [p[e] for p in everyone], member.tuples, member.rows))
        progress.advance(1)
    trained: list[TrainedMember] = []
    for e, member in enumerate(ranked):
        params = slabs.member(e)
        lo, hi = _output_range(params, states, member.rows)
        degenerate = not hi > lo  # a collapsed network: constant over its training states
        trained.append(
            TrainedMember(member.seed, params, lo, hi if not degenerate else lo + 1.0, curves[e], degenerate)
        )
    return [trained[rank.index(e)] for e in range(len(members))]


def ferl_loss(x: np.ndarray | torch.Tensor, params: list[torch.Tensor], tuples: TupleSet, rows: np.ndarray) -> float:
    """The FERL loss (weighted mean BCE over all tuples) of one network: the loss curve and the selection score."""
    states = torch.as_tensor(x, dtype=params[0].dtype)
    with torch.no_grad():
        out = forward_raw(params, states)
        scale = float(out[torch.as_tensor(rows)].max() - out[torch.as_tensor(rows)].min()) if tuples.labelled else 0.0
        fa = out[torch.as_tensor(tuples.a)] - torch.as_tensor(tuples.bonus_a, dtype=out.dtype) * scale
        fb = out[torch.as_tensor(tuples.b)] - torch.as_tensor(tuples.bonus_b, dtype=out.dtype) * scale
        delta = fa - fb
        y = torch.as_tensor(tuples.y, dtype=out.dtype)
        weight = torch.as_tensor(tuples.weight, dtype=out.dtype)
        return float(((_F.softplus(delta) - y * delta) * weight).sum() / len(tuples))
