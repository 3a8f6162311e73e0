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

import torch

from ferlctl.features.network import Architecture, init_member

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

    def compiled_state(self) -> tuple[list[list[torch.Tensor]], list[list[torch.Tensor]]]:
        """What a step (:func:`ferlctl.features.steps._run`) updates: [each group's first-layer gradient rows,
        their padding, [the common gradient slab, its padding, the step counts]], and fused Adam's lists
        (params, grads, avgs, sqs, step counts), every member's two rows (common, first layer) one after another."""
        grads = [part.grad for part in self.first]
        lists = [[row[i] for member in self._rows for row in member[:2]] for i in range(4)]
        steps = [member[2] for member in self._rows for _ in range(2)]
        return [grads, self._first_pads, [self.common.grad, self._pad, self.count]], [*lists, steps]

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
