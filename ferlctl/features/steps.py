"""The trainer's step as TorchScript: hand-written gradients and fused Adam, a block of steps per call.

A step of a small ensemble is launch-bound (for one member ~30 tiny kernels, 5x its arithmetic), and
most of each launch was Python: argument parsing, list building, the ``torch.ops`` dispatch. Compiled
with ``torch.jit.script`` the same ATen kernels run with the same arguments in the same order, so every
number is the same bit for bit; only the interpreter between them is C++. Compiled on first use
(~0.2 s), so commands that do not train do not pay it.

No ``from __future__ import annotations`` here: TorchScript reads the annotations.
"""

import contextlib
import functools
import warnings
from collections.abc import Iterator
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
    active: torch.Tensor,
    counts: List[int],  # noqa: UP006
    weights: List[torch.Tensor],  # noqa: UP006
    rest: List[torch.Tensor],  # noqa: UP006
    first_out: Optional[List[torch.Tensor]],  # noqa: UP006, UP045
    state: List[List[torch.Tensor]],  # noqa: UP006
    adam: List[List[torch.Tensor]],  # noqa: UP006
    hyper: List[float],  # noqa: UP006
) -> None:
    """The steps of a block: gradients, then one fused Adam step (torch.optim.Adam's, L2 weight decay) of the
    members that have a batch. Members without one are left as they are.

    ``xs``: each group's (S, k, 2B, d) batches; ``ys``/``ws``/``bonus`` (S, E, 2, B); ``active`` (S, E) which
    members have a batch, ``counts`` how many (with one input width they are the first ones: ranked by tuple
    count). ``first_out``: the groups' first-layer gradient slabs to write into, or None (rows with padding:
    then copied in with it). ``state``: [the groups' first-layer gradient rows, their padding, [the common
    gradient slab, its padding, the step counts]] (:meth:`ferlctl.features.slabs.Slabs.compiled_state`).
    ``adam`` (params, grads, avgs, sqs, step counts) holds every member's two rows, member after member;
    ``hyper``: lr, beta1, beta2, weight decay, eps and the leaky ReLUs' slope.
    """
    members = ys.shape[1]
    first_grad, first_pads = state[0], state[1]
    common_grad, pad, count = state[2][0], state[2][1], state[2][2]
    for s in range(len(counts)):
        k = counts[s]
        step_bonus: Optional[torch.Tensor] = None  # noqa: UP045
        if k == members or len(xs) > 1:
            if bonus is not None:
                step_bonus = bonus[s]
            first, others = _gradients([x[s] for x in xs], weights, rest, ys[s], ws[s], step_bonus, first_out, hyper[5])
        else:  # one width: the members with a batch are the first k, the only ones run
            if bonus is not None:
                step_bonus = bonus[s][:k]
            out: Optional[List[torch.Tensor]] = None  # noqa: UP006, UP045
            if first_out is not None:
                out = [first_out[0][:k]]
            x, few = [xs[0][s][:k]], [p[:k] for p in rest]
            first, others = _gradients(x, [weights[0][:k]], few, ys[s][:k], ws[s][:k], step_bonus, out, hyper[5])
        rows = others[0].shape[0]
        others.append(pad[:rows])
        torch.cat(others, 1, out=common_grad[:rows])
        for g in range(len(first)):
            size = first[g].shape[0]
            torch.cat([first[g], first_pads[g][:size]], 1, out=first_grad[g][:size])
        lists = adam
        if k == members:
            count.add_(1.0)
        else:  # the active members' rows, appended one by one (a sliced list is not written back)
            on: List[int] = []  # noqa: UP006
            for e in range(members):
                if bool(active[s, e]):
                    on.append(e)  # noqa: PERF401 -- TorchScript has no comprehension ifs
            count.index_add_(0, torch.tensor(on), torch.ones(len(on)))
            lists = [[part[2 * on[j // 2] + j % 2] for j in range(2 * len(on))] for part in adam]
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


@functools.cache
def compiled() -> SimpleNamespace:
    """The scripted ``gradients`` and ``run`` (compiled once per process); where TorchScript cannot compile
    them (no source files, a torch without it), the same functions run as Python, slower, with the same numbers."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # torch 2.13 deprecates TorchScript; it still runs
            return SimpleNamespace(gradients=torch.jit.script(_gradients), run=torch.jit.script(_run))
    except Exception:  # whatever TorchScript refuses, the functions run as they are
        return SimpleNamespace(gradients=_gradients, run=_run)


@contextlib.contextmanager
def running() -> Iterator[None]:
    """Where the steps run: in inference mode, so every kernel skips autograd's dispatch (no graph is built
    anyway; 1.25x a step), and without the executor's optimisation, which profiles and rewrites the step on
    its first two calls in every process (those then ran 1.9-2.6x slower) and gains nothing on CPU (no fusion).
    The kernels are the same either way. Tensors made inside are inference tensors: keep them inside."""
    with torch.inference_mode(), torch.jit.optimized_execution(False):  # type: ignore[attr-defined]
        yield
