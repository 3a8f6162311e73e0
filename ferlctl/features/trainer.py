"""FERL training of an ensemble of feature networks in one process, with hand-written backward passes.

For a 64-unit MLP and 32-tuple batches, eager autograd and ``torch.optim.Adam`` cost ~0.4-0.6 ms
per step on these CPUs, almost all of it per-op overhead. Here each step is a fixed, short list of
batched kernels over all members at once: gather the batch's states, ``baddbmm`` per layer, the
fused ATen backward kernels of leaky ReLU and softplus, and Adam on one flat parameter buffer.
The steps of a block run as one TorchScript call (:mod:`ferlctl.features.steps`): the same kernels
without Python between them, 1.4-1.6x faster a step for one member, the same numbers.
The maths is that of the paper's loss (Eq. 2-3, Bradley-Terry) and of ``torch.optim.Adam`` with
L2 weight decay; the tests compare the gradients with autograd.

Members may train on different tuple sets (e.g. different random trace subsets): each member
shuffles its own tuples with its own seed; a member whose epoch has fewer batches sits out the
remaining steps (no Adam update), so every member equals a training of its own.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl import runtime
from ferlctl.errors import FeatureError
from ferlctl.features import steps as compiled_steps
from ferlctl.features.members import MemberData, TrainedMember, pack, partition, unpack
from ferlctl.features.network import NEGATIVE_SLOPE, Architecture, forward_raw
from ferlctl.features.slabs import Slabs
from ferlctl.progress import SILENT
from ferlctl.seeding import rng

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from ferlctl.features.options import TrainConfig
    from ferlctl.features.tuples import TupleSet
    from ferlctl.progress import Progress

__all__ = ["MemberData", "TrainedMember", "epoch_batches", "ferl_loss", "stacked_gradients", "train_ensemble"]

_F = torch.nn.functional
#: Steps whose batches are gathered at once: the whole epoch's inputs in one kernel, in bounded memory.
_BLOCK = 256


def _output_range(params: list[torch.Tensor], states: torch.Tensor, rows: np.ndarray) -> tuple[float, float]:
    """Min and max raw output of one member over its training rows (the normaliser)."""
    with torch.no_grad():
        values = forward_raw(params, states[torch.as_tensor(rows)])
    return float(values.min()), float(values.max())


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
    (first,), rest = grouped_gradients([x], [params[0]], params[1:], y, w, bonus)
    return [first, *rest]


def grouped_gradients(
    xs: list[torch.Tensor],
    weights: list[torch.Tensor],
    rest: list[torch.Tensor],
    y: torch.Tensor,
    w: torch.Tensor,
    bonus: torch.Tensor | None = None,
    first_out: list[torch.Tensor] | None = None,
) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """:func:`stacked_gradients` of members in groups of one input width, the groups in order along E.

    ``xs``/``weights``: each group's batch (k, 2B, d) and first-layer weights (k, d, units); ``rest``:
    every member's [b1, W2, b2, ...]. Only the first layer runs per group. Returns the first-layer
    weight gradients per group (k, d * units), or writes them into ``first_out`` (k, d, units) and returns
    none, and the others (E, rows * cols). Runs compiled (:mod:`ferlctl.features.steps`).
    """
    first, others = compiled_steps.compiled().gradients(xs, weights, rest, y, w, bonus, first_out, NEGATIVE_SLOPE)
    return first, others


def _member_bytes(inputs: int, config: TrainConfig) -> int:
    """Float32 bytes one member holds while it trains: weights, gradients and Adam's two moments, and a
    batch's activations (both states of every tuple, kept for the backward pass)."""
    shapes = Architecture(inputs, config.layers, config.units).shapes()
    parameters = sum((fan_in + 1) * fan_out for fan_in, fan_out in shapes)
    activations = 2 * config.batch * (inputs + 2 * config.units * config.layers)
    return 4 * (4 * parameters + activations)


def train_ensemble(
    x: np.ndarray | Sequence[np.ndarray],
    members: list[MemberData],
    config: TrainConfig,
    progress: Progress = SILENT,
) -> list[TrainedMember]:
    """Train one network per member on its raw states (float32); deterministic per seed.

    ``x`` is one state matrix (N, d) or several (a member's ``source`` picks one; e.g. the candidate
    subspaces of selection, which then train as one stacked run). With several worker processes set
    (:func:`ferlctl.runtime.set_workers`), the members are split over forked workers of one torch
    thread each; every member is the same, bit for bit, as when trained in this process or alone.
    Denormal floats are flushed to zero while training: late in training, tiny gradients and Adam
    moments otherwise make every kernel several times slower (measured 2x over 100 epochs).
    """
    if not members:
        msg = "nothing to train"
        raise FeatureError(msg)
    inputs = [x] if isinstance(x, np.ndarray) else list(x)
    widest = max(inputs[m.source].shape[1] for m in members)
    what = f"networks of {config.layers} x {config.units} units"
    runtime.ensure_fits(len(members), _member_bytes(widest, config), what, parameter="units", value=config.units)
    parts = partition(members, config, min(runtime.workers(), len(members)))
    if len(parts) == 1:
        return _train_flushed(inputs, members, config, progress)
    planned = [max(members[e].epochs or config.epochs for e in part) for part in parts]
    longest = max(planned)
    done = [0]

    def on_tick(part: int) -> None:
        before = done[0] * longest // sum(planned)
        done[0] += 1
        progress.advance(done[0] * longest // sum(planned) - before)

    def task(part: list[int]) -> Callable[[Callable[[], None]], bytes]:
        def work(tick: Callable[[], None]) -> bytes:
            torch.set_num_threads(1)
            return pack(_train_flushed(inputs, [members[e] for e in part], config, _Ticks(tick)))

        return work

    def describe(part: int) -> str:
        seeds = ", ".join(str(members[e].seed) for e in parts[part])
        return f"training worker {part + 1} of {len(parts)} (seeds {seeds})"

    payloads = runtime.run_forked([task(part) for part in parts], on_tick, describe)
    trained: dict[int, TrainedMember] = {}
    for part, payload in zip(parts, payloads, strict=True):
        trained.update(zip(part, unpack(payload, config), strict=True))
    return [trained[e] for e in range(len(members))]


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


def _train_flushed(
    inputs: list[np.ndarray], members: list[MemberData], config: TrainConfig, progress: Progress
) -> list[TrainedMember]:
    """:func:`_train` with denormals flushed to zero."""
    torch.set_flush_denormal(True)
    try:
        return _train(inputs, members, config, progress)
    finally:
        torch.set_flush_denormal(False)


class _Inputs:
    """The members' state matrices, those of one width stacked into one tensor (one first-layer kernel per width).

    ``offsets[e]``: where member e's source starts in its width's tensor; members are ranked by width.
    """

    def __init__(self, inputs: list[np.ndarray], members: list[MemberData]) -> None:
        self.states = [torch.as_tensor(x, dtype=torch.float32) for x in inputs]
        used = sorted({m.source for m in members})
        self.widths = sorted({inputs[s].shape[1] for s in used})
        starts: dict[int, int] = {}
        self.stacked = []
        for width in self.widths:
            sources = [s for s in used if inputs[s].shape[1] == width]
            lengths = np.cumsum([0, *(len(inputs[s]) for s in sources)])
            starts.update(zip(sources, (int(v) for v in lengths[:-1]), strict=True))
            self.stacked.append(torch.cat([self.states[s] for s in sources]))
        self.rank = sorted(
            range(len(members)),
            key=lambda e: (self.widths.index(inputs[members[e].source].shape[1]), -len(members[e].tuples)),
        )
        self.offsets = [starts[members[e].source] for e in self.rank]


def _train(
    inputs: list[np.ndarray], members: list[MemberData], config: TrainConfig, progress: Progress
) -> list[TrainedMember]:
    """Members ranked by input width, then tuple count; a member whose epochs are done leaves the run after its last."""
    data = _Inputs(inputs, members)
    ranked = [members[e] for e in data.rank]
    slabs = Slabs(config.layers, config.units, [inputs[m.source].shape[1] for m in ranked], [m.seed for m in ranked])
    own = [data.states[m.source] for m in ranked]
    rngs = [rng(m.seed) for m in ranked]
    offsets = torch.tensor(data.offsets).view(1, -1, 1)
    alive = list(range(len(ranked)))  # positions in ranked of the members still training
    curves: list[list[float]] = [[] for _ in ranked]
    finished: dict[int, TrainedMember] = {}
    hyper = [config.lr, config.beta1, config.beta2, config.weight_decay, config.eps, NEGATIVE_SLOPE]
    for epoch in range(max(m.epochs or config.epochs for m in ranked)):
        now = [ranked[e] for e in alive]
        batches = epoch_batches(now, [rngs[e] for e in alive], config.batch)
        bonus = None
        if any(m.tuples.labelled for m in now):
            bonus = batches["bonus"] * _ranges(slabs, [own[e] for e in alive], now).unsqueeze(0)
        idx = batches["idx"] + offsets[:, alive]
        ys, ws, active = batches["y"], batches["w"], batches["active"]
        counts = active.sum(1)
        for lo in range(0, len(idx), _BLOCK):
            with compiled_steps.running():
                block = [
                    _F.embedding(idx[lo : lo + _BLOCK, start:stop], data.stacked[data.widths.index(width)])
                    for start, stop, width in slabs.groups
                ]
                weights, rest = slabs.params()
                compiled_steps.compiled().run(
                    block,
                    ys[lo : lo + _BLOCK],
                    ws[lo : lo + _BLOCK],
                    None if bonus is None else bonus[lo : lo + _BLOCK],
                    active[lo : lo + _BLOCK],
                    counts[lo : lo + _BLOCK].tolist(),
                    weights,
                    rest,
                    slabs.first_grads(),
                    *slabs.compiled_state(),
                    hyper,
                )
        for e, position in enumerate(alive):
            member = ranked[position]
            if member.curve:
                curves[position].append(ferl_loss(own[position], slabs.member(e), member.tuples, member.rows))
        progress.advance(1)
        done = [e for e, position in enumerate(alive) if (ranked[position].epochs or config.epochs) == epoch + 1]
        for e in done:
            finished[alive[e]] = _finish(slabs.member(e), ranked[alive[e]], own[alive[e]], curves[alive[e]])
        if done:
            alive = [position for e, position in enumerate(alive) if e not in done]
            if alive:
                slabs.keep([e for e in range(len(now)) if e not in done])
    return [finished[data.rank.index(e)] for e in range(len(members))]


def _finish(params: list[torch.Tensor], member: MemberData, states: torch.Tensor, curve: list[float]) -> TrainedMember:
    """A trained member with its normaliser; a collapsed network (constant over its training states) gets width 1."""
    lo, hi = _output_range(params, states, member.rows)
    degenerate = not hi > lo
    return TrainedMember(member.seed, params, lo, hi if not degenerate else lo + 1.0, curve, degenerate)


def _ranges(slabs: Slabs, states: list[torch.Tensor], members: list[MemberData]) -> torch.Tensor:
    """Per member, max - min of the raw output over its training rows: (E, 1, 1), for the label bonus."""
    spans = []
    for e, member in enumerate(members):
        lo, hi = _output_range(slabs.member(e), states[e], member.rows)
        spans.append(hi - lo)
    return torch.tensor(spans).reshape(-1, 1, 1)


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
