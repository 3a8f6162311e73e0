"""The trainer's step as TorchScript: hand-written gradients and fused Adam, a block of steps per call.

A step of a small ensemble is launch-bound (for one member ~30 tiny kernels, 5x its arithmetic), and
most of each launch was Python: argument parsing, list building, the ``torch.ops`` dispatch. Compiled
with ``torch.jit.script`` the same ATen kernels run with the same arguments in the same order, so every
number is the same bit for bit; only the interpreter between them is C++. Compiled on first use
(~0.2 s), so commands that do not train do not pay it.

No ``from __future__ import annotations`` here: TorchScript reads the annotations.
"""

import functools
from types import SimpleNamespace
from typing import List, Optional, Tuple  # noqa: UP035 -- TorchScript's own spelling of the types

import torch


def _gradients(
    xs: List[torch.Tensor],  # noqa: UP006
    weights: List[torch.Tensor],  # noqa: UP006
    rest: List[torch.Tensor],  # noqa: UP006
    y: torch.Tensor,
    w: torch.Tensor,
    bonus: Optional[torch.Tensor],  # noqa: UP045
    first_out: Optional[List[torch.Tensor]],  # noqa: UP006, UP045
    slope: float,
) -> Tuple[List[torch.Tensor], List[torch.Tensor]]:  # noqa: UP006
    """:func:`ferlctl.features.trainer.grouped_gradients` (documented there); ``slope``: the leaky ReLUs'."""
    count = y.shape[0]
    layers = len(rest) // 2 + 1
    if len(xs) == 1:
        z = torch.baddbmm(rest[0], xs[0], weights[0])
    else:
        firsts: List[torch.Tensor] = []  # noqa: UP006
        lo = 0
        for g in range(len(xs)):
            hi = lo + xs[g].shape[0]
            firsts.append(torch.baddbmm(rest[0][lo:hi], xs[g], weights[g]))
            lo = hi
        z = torch.cat(firsts)
    pre = [z]
    hidden = torch.nn.functional.leaky_relu(z, slope)
    inputs = [hidden]
    for layer in range(1, layers - 1):
        z = torch.baddbmm(rest[2 * layer], hidden, rest[2 * layer - 1])
        pre.append(z)
        hidden = torch.nn.functional.leaky_relu(z, slope)
        inputs.append(hidden)
    # The one-unit output layer as multiply-and-reduce: bmm picks a GEMV kernel whose rounding depends
    # on the member count, which would make an ensemble member differ from the same seed trained alone.
    out_weight = rest[-2].view(count, 1, -1)  # (E, 1, units)
    out = ((hidden * out_weight).sum(2) + rest[-1].view(count, 1)).view(count, 2, -1)
    f = torch.nn.functional.softplus(out)
    if bonus is not None:
        f = f - bonus
    g_f = (torch.sigmoid(f - f.flip([1])) - y) * w
    grad = torch.ops.aten.softplus_backward(g_f, out, 1.0, 20.0).view(count, -1, 1)
    grads: List[torch.Tensor] = [grad for _ in rest]  # noqa: UP006 -- every entry is replaced below
    grads[-2] = (hidden * grad).sum(1)
    grads[-1] = grad.sum(1)
    grad = grad * out_weight
    for layer in range(layers - 2, 0, -1):
        grad = torch.ops.aten.leaky_relu_backward(grad, pre[layer], slope, False)
        grads[2 * layer - 1] = torch.bmm(inputs[layer - 1].transpose(1, 2), grad).view(count, -1)
        grads[2 * layer] = grad.sum(1)
        grad = torch.bmm(grad, rest[2 * layer - 1].transpose(1, 2))
    grad = torch.ops.aten.leaky_relu_backward(grad, pre[0], slope, False)
    grads[0] = grad.sum(1)
    sizes = [x.shape[0] for x in xs]
    parts = [grad] if len(xs) == 1 else grad.split_with_sizes(sizes)
    if first_out is None:
        return [torch.bmm(xs[g].transpose(1, 2), parts[g]).view(sizes[g], -1) for g in range(len(xs))], grads
    for g in range(len(xs)):
        torch.bmm(xs[g].transpose(1, 2), parts[g], out=first_out[g])
    empty: List[torch.Tensor] = []  # noqa: UP006
    return empty, grads


def _run(
    xs: List[torch.Tensor],  # noqa: UP006
    ys: torch.Tensor,
    ws: torch.Tensor,
    bonus: Optional[torch.Tensor],  # noqa: UP045
    counts: List[int],  # noqa: UP006
    weights: List[torch.Tensor],  # noqa: UP006
    rest: List[torch.Tensor],  # noqa: UP006
    first_out: List[torch.Tensor],  # noqa: UP006
    common_grad: torch.Tensor,
    pad: torch.Tensor,
    adam: List[List[torch.Tensor]],  # noqa: UP006
    count: torch.Tensor,
    hyper: List[float],  # noqa: UP006
) -> int:
    """Steps of a block: ``xs`` each group's (S, k, 2B, d) batches, ``ys``/``ws``/``bonus`` (S, E, 2, B),
    ``counts`` the members with a batch per step (the first ones: ranked by tuple count). Returns how many
    steps ran: a step where only some members of several groups have a batch is left to the caller.

    The Adam lists ``adam`` (params, grads, avgs, sqs, step counts) hold every member's two rows, member
    after member, so the first k members' are their first 2k entries; ``hyper``: lr, beta1, beta2, weight
    decay, eps and the leaky ReLUs' slope. What :meth:`ferlctl.features.slabs.Slabs.step` does, in the same kernels.
    """
    members = ys.shape[1]
    for s in range(len(counts)):
        k = counts[s]
        step_bonus: Optional[torch.Tensor] = None  # noqa: UP045
        if k == members:
            if bonus is not None:
                step_bonus = bonus[s]
            _, others = _gradients([x[s] for x in xs], weights, rest, ys[s], ws[s], step_bonus, first_out, hyper[5])
        elif len(xs) == 1:
            if bonus is not None:
                step_bonus = bonus[s][:k]
            x, first, few = [xs[0][s][:k]], [first_out[0][:k]], [p[:k] for p in rest]
            _, others = _gradients(x, [weights[0][:k]], few, ys[s][:k], ws[s][:k], step_bonus, first, hyper[5])
        else:
            return s
        others.append(pad[:k])
        torch.cat(others, 1, out=common_grad[:k])
        count[:k].add_(1.0)
        lists = adam
        if k < members:  # the first k members' rows, appended one by one (a sliced list is not written back)
            lists = [[part[j] for j in range(2 * k)] for part in adam]
        torch._fused_adam_(
            lists[0],
            lists[1],
            lists[2],
            lists[3],
            [],
            lists[4],
            lr=hyper[0],
            beta1=hyper[1],
            beta2=hyper[2],
            weight_decay=hyper[3],
            eps=hyper[4],
            amsgrad=False,
            maximize=False,
        )
    return len(counts)


@functools.cache
def compiled() -> SimpleNamespace:
    """The scripted ``gradients`` and ``run`` (compiled once per process)."""
    return SimpleNamespace(gradients=torch.jit.script(_gradients), run=torch.jit.script(_run))
