"""Adam as ``torch.optim.Adam`` computes it on CPU (its single-tensor path, L2 weight decay), number for number.

Constructing any ``torch.optim`` optimiser imports ``torch._dynamo`` (1.6 s of CPU per process), and torch 2.x
wraps every ``step()`` to keep the compiler out; ME-IRL takes about 25,000 small steps a run, which took
21.4 s with ``torch.optim.Adam`` and take 11.6 s with this one. The tests compare both bit for bit.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from collections.abc import Iterable


class Adam:
    """Adam over tensors that receive ``.grad``: ``zero_grad()`` drops the gradients, ``step()`` moves each
    parameter that has one (its own step count, as ``torch.optim.Adam`` keeps it)."""

    def __init__(
        self,
        params: Iterable[torch.Tensor],
        *,
        lr: float,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
        weight_decay: float = 0.0,
    ) -> None:
        self.params = list(params)
        self.lr, (self.beta1, self.beta2), self.eps, self.weight_decay = lr, betas, eps, weight_decay
        self.averages = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.params]
        self.squares = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.params]
        self.steps = [0] * len(self.params)

    def zero_grad(self) -> None:
        """Drop every parameter's gradient (``set_to_none``, torch's default)."""
        for param in self.params:
            param.grad = None

    @torch.no_grad()
    def step(self) -> None:
        """One Adam step of every parameter with a gradient."""
        for i, (param, average, square) in enumerate(zip(self.params, self.averages, self.squares, strict=True)):
            if param.grad is None:
                continue
            self.steps[i] += 1
            grad = param.grad if self.weight_decay == 0 else param.grad.add(param, alpha=self.weight_decay)
            average.lerp_(grad, 1 - self.beta1)
            square.mul_(self.beta2).addcmul_(grad, grad, value=1 - self.beta2)
            step_size = self.lr / (1 - self.beta1 ** float(self.steps[i]))
            denominator = (square.sqrt() / (1 - self.beta2 ** float(self.steps[i])) ** 0.5).add_(self.eps)
            param.addcdiv_(average, denominator, value=-step_size)
