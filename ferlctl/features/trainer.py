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

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.errors import FeatureError
from ferlctl.features.network import NEGATIVE_SLOPE, Architecture, forward_raw, init_member
from ferlctl.features.options import TrainConfig
from ferlctl.progress import SILENT
from ferlctl.seeding import rng

if TYPE_CHECKING:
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


class _Stack:
    """Stacked parameters of E members: one flat buffer of contiguous (E, rows, cols) blocks per layer."""

    def __init__(self, arch: Architecture, seeds: list[int]) -> None:
        self.shapes = [s for fan_in, fan_out in arch.shapes() for s in ((fan_in, fan_out), (1, fan_out))]
        members = [init_member(arch, seed) for seed in seeds]
        count = len(seeds)
        self.flat = torch.cat([torch.stack([m[i] for m in members]).reshape(-1) for i in range(len(self.shapes))])
        self.grad = torch.zeros_like(self.flat)
        self.m = torch.zeros_like(self.flat)
        self.v = torch.zeros_like(self.flat)
        self.params = self._views(self.flat, count)
        self.grads = self._views(self.grad, count)
        self.avgs = self._views(self.m, count)
        self.sqs = self._views(self.v, count)
        #: which member every element of the flat buffer belongs to (for per-member Adam steps)
        self.owner = torch.cat([torch.arange(count).repeat_interleave(r * c) for r, c in self.shapes])

    def _views(self, buffer: torch.Tensor, count: int) -> list[torch.Tensor]:
        views, offset = [], 0
        for rows, cols in self.shapes:
            views.append(buffer[offset : offset + count * rows * cols].view(count, rows, cols))
            offset += count * rows * cols
        return views

    def member(self, e: int) -> list[torch.Tensor]:
        return [p[e].clone() for p in self.params]


class _MemberAdam:
    """torch.optim.Adam (L2 weight decay) through PyTorch's fused CPU kernel, one step counter per member.

    Each member's parameters are separate tensors in the kernel's lists, so a member sitting out a
    step is simply left out of the call: every member's arithmetic is that of a solo training.
    """

    def __init__(self, stack: _Stack, count: int) -> None:
        self.lists = [
            (
                [p[e] for p in stack.params],
                [g[e] for g in stack.grads],
                [m[e] for m in stack.avgs],
                [v[e] for v in stack.sqs],
            )
            for e in range(count)
        ]
        self.steps = [torch.zeros((), dtype=torch.float32) for _ in range(count)]
        self.counts = [0] * count
        self.shared = torch.zeros((), dtype=torch.float32)
        self.layers = len(stack.params)
        #: whole stacked blocks, for steps in which every member moves with the same step count
        self.blocks = (stack.params, stack.grads, stack.avgs, stack.sqs)

    def step(self, active: torch.Tensor, config: TrainConfig) -> None:
        if bool(active.all()) and len(set(self.counts)) == 1:
            members = list(range(len(self.lists)))
            params, grads, avgs, sqs = self.blocks
            self.shared.fill_(self.counts[0] + 1)
            steps = [self.shared] * self.layers  # one counter serves all: they are equal
        else:
            members = active.nonzero()[:, 0].tolist()
            params, grads, avgs, sqs, steps = [], [], [], [], []
            for e in members:
                p, g, m, v = self.lists[e]
                params, grads, avgs, sqs = params + p, grads + g, avgs + m, sqs + v
                self.steps[e].fill_(self.counts[e] + 1)
                steps += [self.steps[e]] * self.layers
        for e in members:
            self.counts[e] += 1
        torch._fused_adam_(
            params,
            grads,
            avgs,
            sqs,
            [],
            steps,
            lr=config.lr,
            beta1=config.beta1,
            beta2=config.beta2,
            weight_decay=config.weight_decay,
            eps=config.eps,
            amsgrad=False,
            maximize=False,
        )


def _output_range(params: list[torch.Tensor], states: torch.Tensor, rows: np.ndarray) -> tuple[float, float]:
    """Min and max raw output of one member over its training rows (the normaliser)."""
    with torch.no_grad():
        values = forward_raw(params, states[torch.as_tensor(rows)])
    return float(values.min()), float(values.max())


def _ranges(stack: _Stack, states: torch.Tensor, members: list[MemberData]) -> torch.Tensor:
    """Per member, max - min of the raw output over its training rows: (E, 1), for the label bonus."""
    spans = []
    for e, member in enumerate(members):
        lo, hi = _output_range([p[e] for p in stack.params], states, member.rows)
        spans.append(hi - lo)
    return torch.tensor(spans).unsqueeze(1)


def epoch_batches(members: list[MemberData], rngs: list[np.random.Generator], batch: int) -> dict[str, torch.Tensor]:
    """Shuffled batches of every member, padded to a common (E, S, B) grid; padding has weight 0."""
    counts = [len(m.tuples) for m in members]
    steps = max(math.ceil(c / batch) for c in counts)
    shape = (len(members), steps * batch)
    a = np.zeros(shape, np.int64)
    b = np.zeros(shape, np.int64)
    y, w, ba, bb = (np.zeros(shape) for _ in range(4))
    active = np.zeros((len(members), steps), bool)
    for e, (member, member_rng) in enumerate(zip(members, rngs, strict=True)):
        t, n = member.tuples, counts[e]
        order = member_rng.permutation(n)
        a[e, :n], b[e, :n], y[e, :n], ba[e, :n], bb[e, :n] = (
            t.a[order],
            t.b[order],
            t.y[order],
            t.bonus_a[order],
            t.bonus_b[order],
        )
        sizes = np.minimum(batch, n - batch * np.arange(steps)).clip(min=0)  # tuples in each batch
        w[e, :n] = t.weight[order] / np.repeat(sizes, batch)[:n]  # batch mean, like BCE(reduction="mean")
        active[e] = sizes > 0
    grid = (len(members), steps, batch)
    return {
        "idx": torch.from_numpy(np.concatenate([a.reshape(grid), b.reshape(grid)], axis=2)),
        "y": torch.from_numpy(y.reshape(grid)).float(),
        "w": torch.from_numpy(w.reshape(grid)).float(),
        "ba": torch.from_numpy(ba.reshape(grid)).float(),
        "bb": torch.from_numpy(bb.reshape(grid)).float(),
        "active": torch.from_numpy(active),
    }


def stacked_gradients(
    params: list[torch.Tensor],
    grads: list[torch.Tensor],
    x: torch.Tensor,
    y: torch.Tensor,
    w: torch.Tensor,
    bonus_a: torch.Tensor | None = None,
    bonus_b: torch.Tensor | None = None,
) -> None:
    """Gradient of every member's loss written into ``grads``; x is (E, 2B, d): a-states then b-states.

    Loss = sum_b w_b * BCE(sigmoid(f'(a_b) - f'(b_b)), y_b), f' = softplus(MLP) - label bonus.
    """
    half = y.shape[1]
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
    out_weight = params[-2].transpose(1, 2)  # (E, 1, units)
    out = (hidden * out_weight).sum(2, keepdim=True) + params[-1]
    f = _F.softplus(out).squeeze(2)
    if bonus_a is None or bonus_b is None:
        delta = f[:, :half] - f[:, half:]
    else:
        delta = (f[:, :half] - bonus_a) - (f[:, half:] - bonus_b)
    g_delta = (torch.sigmoid(delta) - y) * w
    grad = _aten.softplus_backward(torch.cat([g_delta, -g_delta], 1).unsqueeze(2), out, 1.0, 20.0)
    grads[-2].copy_((hidden * grad).sum(1).unsqueeze(2))
    torch.sum(grad, 1, keepdim=True, out=grads[-1])
    grad = grad * out_weight
    for layer in range(layers - 2, -1, -1):
        grad = _aten.leaky_relu_backward(grad, pre[layer], NEGATIVE_SLOPE, False)
        torch.bmm(inputs[layer].transpose(1, 2), grad, out=grads[2 * layer])
        torch.sum(grad, 1, keepdim=True, out=grads[2 * layer + 1])
        if layer:
            grad = torch.bmm(grad, params[2 * layer].transpose(1, 2))


def train_ensemble(
    x: np.ndarray,
    members: list[MemberData],
    config: TrainConfig,
    progress: Progress = SILENT,
) -> list[TrainedMember]:
    """Train one network per member on the raw states ``x`` (N, d) (float32); deterministic per seed.

    Denormal floats are flushed to zero while training: late in training, tiny gradients and Adam
    moments otherwise make every kernel several times slower (measured 2x over 100 epochs).
    """
    if not members:
        msg = "nothing to train"
        raise FeatureError(msg)
    torch.set_flush_denormal(True)
    try:
        return _train(x, members, config, progress)
    finally:
        torch.set_flush_denormal(False)


def _train(x: np.ndarray, members: list[MemberData], config: TrainConfig, progress: Progress) -> list[TrainedMember]:
    states = torch.as_tensor(x, dtype=torch.float32)
    arch = Architecture(states.shape[1], config.layers, config.units)
    stack = _Stack(arch, [m.seed for m in members])
    rngs = [rng(m.seed) for m in members]
    labelled = any(m.tuples.labelled for m in members)
    adam = _MemberAdam(stack, len(members))
    curves: list[list[float]] = [[] for _ in members]
    for _epoch in range(config.epochs):
        batches = epoch_batches(members, rngs, config.batch)
        scale = _ranges(stack, states, members) if labelled else None
        if scale is not None:
            bonus_a = (batches["ba"] * scale.unsqueeze(2)).unbind(1)
            bonus_b = (batches["bb"] * scale.unsqueeze(2)).unbind(1)
        steps = zip(
            batches["idx"].unbind(1),
            batches["y"].unbind(1),
            batches["w"].unbind(1),
            batches["active"].unbind(1),
            strict=True,
        )
        for s, (idx, y, w, active) in enumerate(steps):
            stacked_gradients(
                stack.params,
                stack.grads,
                states[idx],
                y,
                w,
                bonus_a[s] if scale is not None else None,
                bonus_b[s] if scale is not None else None,
            )
            adam.step(active, config)
        for e, member in enumerate(members):
            params = [p[e] for p in stack.params]
            curves[e].append(ferl_loss(states, params, member.tuples, member.rows))
        progress.advance(1)
    trained = []
    for e, member in enumerate(members):
        params = stack.member(e)
        lo, hi = _output_range(params, states, member.rows)
        degenerate = not hi > lo  # a collapsed network: constant over its training states
        trained.append(
            TrainedMember(member.seed, params, lo, hi if not degenerate else lo + 1.0, curves[e], degenerate)
        )
    return trained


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
