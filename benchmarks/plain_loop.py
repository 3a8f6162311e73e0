"""The baseline of feature learning: a plain PyTorch loop, which is what the authors' code is.

One tuple per ``Dataset`` item (a dict of small arrays), ``DataLoader`` with batch 32 and shuffling,
an ``nn.Sequential`` of the same architecture, ``BCEWithLogitsLoss`` with the tuple weights,
autograd, ``torch.optim.Adam`` with L2 weight decay, and the loss read back every step (the
authors log it). Same tuples and hyper-parameters as ferlctl's trainer. Unlabelled traces only
(the shared data has no labels), so the label bonus is left out.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from ferlctl.features.network import NEGATIVE_SLOPE

if TYPE_CHECKING:
    from ferlctl.features.options import TrainConfig
    from ferlctl.features.tuples import TupleSet


class TupleDataset(Dataset[dict[str, np.ndarray]]):
    """Each item one tuple: both states, the label and the weight."""

    def __init__(self, x: np.ndarray, tuples: TupleSet) -> None:
        self.x = x.astype(np.float32)
        self.tuples = tuples

    def __len__(self) -> int:
        return len(self.tuples)

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        t = self.tuples
        return {
            "a": self.x[t.a[i]],
            "b": self.x[t.b[i]],
            "y": np.float32(t.y[i]),
            "w": np.float32(t.weight[i]),
        }


def network(inputs: int, config: TrainConfig) -> torch.nn.Sequential:
    """The feature network as nn modules: leaky-ReLU hidden layers, softplus output."""
    layers: list[torch.nn.Module] = []
    width = inputs
    for _ in range(config.layers):
        layers += [torch.nn.Linear(width, config.units), torch.nn.LeakyReLU(NEGATIVE_SLOPE)]
        width = config.units
    return torch.nn.Sequential(*layers, torch.nn.Linear(width, 1), torch.nn.Softplus())


def seconds_per_epoch(x: np.ndarray, tuples: TupleSet, config: TrainConfig, epochs: int, seed: int = 0) -> float:
    """Train ``epochs`` epochs the plain way; CPU seconds per epoch."""
    if tuples.labelled:
        msg = "the plain loop leaves the label bonus out: give unlabelled traces"
        raise ValueError(msg)
    torch.manual_seed(seed)
    model = network(x.shape[1], config)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    loader = DataLoader(TupleDataset(x, tuples), batch_size=config.batch, shuffle=True)
    losses = []
    start = time.process_time()
    for _ in range(epochs):
        for batch in loader:
            optimiser.zero_grad()
            delta = model(batch["a"]).squeeze(1) - model(batch["b"]).squeeze(1)
            loss = torch.nn.functional.binary_cross_entropy_with_logits(delta, batch["y"], weight=batch["w"])
            loss.backward()
            optimiser.step()
            losses.append(loss.item())
    return (time.process_time() - start) / epochs
