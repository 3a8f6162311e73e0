"""Parameters, gradients and Adam moments of a stacked ensemble whose members may differ in input width.

Members are kept in groups of one input (one state matrix, one width), each group contiguous. The
first layer's weights of a group are one (k, rows) slab, every other parameter (the first layer's
bias and all later layers, the same shapes for every member) one (E, rows) slab over all members,
so a step runs the first layer once per group and everything else once for the whole ensemble.

Every row is zero-padded to whole chunks of ATen's fused CPU Adam, which runs a vector loop and
then a scalar tail: padded, each element takes the same (vector) code path whether its member
trains alone or beside others (unpadded, the 1-element output biases of an ensemble of 8 or more
took the vector path, a solo run's the scalar one, and the two round differently). Padding stays
zero: its gradient, moments and weight decay are all zero.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.features.network import Architecture, init_member

if TYPE_CHECKING:
    from ferlctl.features.options import TrainConfig

#: Elements per work unit of ATen's fused CPU Adam.
_CHUNK = 16


def _padded(used: int) -> int:
    return -(-used // _CHUNK) * _CHUNK


@dataclass
class _Part:
    """One slab: parameters, gradients and both Adam moments, one padded row per member."""

    param: torch.Tensor
    grad: torch.Tensor
    avg: torch.Tensor
    sq: torch.Tensor

    @classmethod
    def zeros(cls, rows: int, used: int) -> _Part:
        return cls(*(torch.zeros(rows, _padded(used)) for _ in range(4)))

    def take(self, rows: torch.Tensor) -> _Part:
        return _Part(*(t.index_select(0, rows) for t in (self.param, self.grad, self.avg, self.sq)))

    def lists(self) -> list[list[torch.Tensor]]:
        return [list(t.unbind(0)) for t in (self.param, self.grad, self.avg, self.sq)]


class Slabs:
    """The trainable state of E members (as given, equal widths adjacent); ``groups``: (start, stop, width)."""

    def __init__(self, layers: int, units: int, widths: list[int], seeds: list[int]) -> None:
        self.units = units
        self.widths = widths
        self.groups = [
            (rows[0], rows[-1] + 1, width)
            for width, rows in (
                (w, [e for e, _ in run]) for w, run in itertools.groupby(enumerate(widths), key=lambda p: p[1])
            )
        ]
        shapes = [
            s for fan_in, fan_out in Architecture(1, layers, units).shapes() for s in ((fan_in, fan_out), (1, fan_out))
        ]
        self.shapes = shapes[1:]  # all but the first layer's weight
        self.bounds = list(itertools.accumulate((r * c for r, c in self.shapes), initial=0))
        self.common = _Part.zeros(len(widths), self.bounds[-1])
        self.first = [_Part.zeros(stop - start, width * units) for start, stop, width in self.groups]
        for e, seed in enumerate(seeds):
            params = init_member(Architecture(widths[e], layers, units), seed)
            group = self._group(e)
            self.first[group].param[e - self.groups[group][0], : params[0].numel()] = params[0].reshape(-1)
            self.common.param[e, : self.bounds[-1]] = torch.cat([p.reshape(-1) for p in params[1:]])
        self.count = torch.zeros(len(widths))  # Adam steps taken, one 0-d view per member for the fused kernel
        self._index()

    def _group(self, e: int) -> int:
        return next(g for g, (start, stop, _) in enumerate(self.groups) if start <= e < stop)

    def _index(self) -> None:
        """Views made once: every member's rows for Adam, and the stacked parameter views of a step."""
        count = len(self.widths)
        spans = itertools.pairwise(self.bounds)
        self.rest = [
            self.common.param[:, lo:hi].view(count, r, c) for (lo, hi), (r, c) in zip(spans, self.shapes, strict=True)
        ]
        self.weights = [
            part.param[:, : width * self.units].view(stop - start, width, self.units)
            for part, (start, stop, width) in zip(self.first, self.groups, strict=True)
        ]
        common = self.common.lists()
        firsts = [part.lists() for part in self.first]
        counts = list(self.count.unbind(0))
        # per member: (param, grad, avg, sq) of its common row and of its first-layer row, and its step count
        self._rows = [
            ([common[i][e] for i in range(4)], [firsts[g][i][e - start] for i in range(4)], counts[e])
            for g, (start, stop, _) in enumerate(self.groups)
            for e in range(start, stop)
        ]
        self._lists: dict[bytes, tuple[list[list[torch.Tensor]], torch.Tensor | None]] = {}
        self._pad = torch.zeros(count, self.common.param.shape[1] - self.bounds[-1])
        self._first_pads = [
            torch.zeros(stop - start, part.param.shape[1] - width * self.units)
            for part, (start, stop, width) in zip(self.first, self.groups, strict=True)
        ]

    def params(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """The first layer's weights per group, (k, width, units), and the stacked rest: [b1, W2, b2, ...]."""
        return self.weights, self.rest

    def first_grads(self) -> list[torch.Tensor] | None:
        """Each group's first-layer gradient rows as (k, width, units), for the gradient to be written into;
        None when a row has padding (then :meth:`step` copies the gradients in)."""
        if any(pad.shape[1] for pad in self._first_pads):
            return None
        return [
            part.grad.view(stop - start, width, self.units)
            for part, (start, stop, width) in zip(self.first, self.groups, strict=True)
        ]

    def step(
        self, active: np.ndarray, first: list[torch.Tensor], rest: list[torch.Tensor], config: TrainConfig
    ) -> None:
        """One Adam step (torch.optim.Adam's fused CPU kernel, L2 weight decay) of the ``active`` members.

        ``first`` holds each group's first-layer weight gradients (k, width * units), or nothing when they
        were written into :meth:`first_grads`; ``rest`` the others (E, rows * cols), or of the first k members
        when only they are ``active`` (a bool per member). Members without a batch are left as they are.
        """
        k = len(rest[0])  # the gradients of the first k members only, when only they have a batch
        torch.cat([*rest, self._pad[:k]], 1, out=self.common.grad[:k])
        for weight_grad, pad, part in zip(first, self._first_pads, self.first, strict=bool(first)):
            torch.cat([weight_grad, pad[: len(weight_grad)]], 1, out=part.grad[: len(weight_grad)])
        key = active.tobytes()
        if key not in self._lists:
            on = [e for e in range(len(self.widths)) if active[e]]
            self._lists[key] = self._adam_lists(on), None if len(on) == len(self.widths) else torch.tensor(on)
        (param, grad, avg, sq, steps), on_rows = self._lists[key]
        if on_rows is None:
            self.count.add_(1.0)
        else:
            self.count.index_add_(0, on_rows, torch.ones(len(on_rows)))
        torch._fused_adam_(
            param,
            grad,
            avg,
            sq,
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

    def _adam_lists(self, on: list[int]) -> list[list[torch.Tensor]]:
        """Fused Adam's lists (params, grads, avgs, sqs, step counts) of members ``on``: each its two rows."""
        lists = [[row[i] for e in on for row in self._rows[e][:2]] for i in range(4)]
        return [*lists, [self._rows[e][2] for e in on for _ in range(2)]]

    def compiled_state(self) -> tuple[torch.Tensor, torch.Tensor, list[list[torch.Tensor]], torch.Tensor]:
        """What the compiled steps (:func:`ferlctl.features.steps._run`) update: the common gradient slab, its
        padding, every member's Adam lists and the step counts."""
        return self.common.grad, self._pad, self._adam_lists(list(range(len(self.widths)))), self.count

    def member(self, e: int) -> list[torch.Tensor]:
        """Member e's parameters as separate contiguous tensors: [W1, b1, W2, b2, ...]."""
        group = self._group(e)
        start = self.groups[group][0]
        return [self.weights[group][e - start].clone(), *(p[e].clone() for p in self.rest)]

    def keep(self, rows: list[int]) -> None:
        """Drop every member but ``rows`` (ascending), keeping their parameters, moments and step counts."""
        before, self.groups = self.groups, []
        parts = []
        for part, (start, stop, width) in zip(self.first, before, strict=True):
            kept = [e - start for e in rows if start <= e < stop]
            if kept:
                parts.append(part.take(torch.tensor(kept)))
                offset = self.groups[-1][1] if self.groups else 0
                self.groups.append((offset, offset + len(kept), width))
        index = torch.tensor(rows)
        self.first, self.common = parts, self.common.take(index)
        self.count = self.count.index_select(0, index)
        self.widths = [self.widths[e] for e in rows]
        self._index()
