"""The feature network phi_psi: MLP with leaky-ReLU hidden layers and a softplus output, normalised to [0, 1].

Parameters are kept stacked, one slice per ensemble member: (E, in, out) weights and (E, 1, out)
biases, so many seeds train in one process with batched matmuls. A trained member becomes a
plain ``torch.nn.Module`` (:class:`FeatureModule`) for planning and evaluation.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import torch

from ferlctl.errors import ArtefactError

NEGATIVE_SLOPE = 0.01  # torch's leaky ReLU default, as in the reference implementation


@dataclass(frozen=True)
class Architecture:
    """Input width and hidden layers of the feature network."""

    inputs: int
    layers: int = 2
    units: int = 64

    def shapes(self) -> list[tuple[int, int]]:
        """(in, out) of every linear layer, input to output."""
        widths = [self.inputs] + [self.units] * self.layers + [1]
        return list(itertools.pairwise(widths))


def init_member(arch: Architecture, seed: int, dtype: torch.dtype = torch.float32) -> list[torch.Tensor]:
    """Weights and biases of one member, drawn like ``torch.nn.Linear``'s default from a seeded generator.

    Returns [W1 (in, out), b1 (1, out), W2, b2, ...]: weights stored transposed for ``x @ W``.
    """
    generator = torch.Generator().manual_seed(seed)
    params: list[torch.Tensor] = []
    for fan_in, fan_out in arch.shapes():
        bound = 1.0 / math.sqrt(fan_in)
        weight = (torch.rand(fan_out, fan_in, generator=generator, dtype=torch.float64) * 2 - 1) * bound
        bias = (torch.rand(fan_out, generator=generator, dtype=torch.float64) * 2 - 1) * bound
        params += [weight.T.contiguous().to(dtype), bias.reshape(1, fan_out).to(dtype)]
    return params


def forward_raw(params: list[torch.Tensor], x: torch.Tensor) -> torch.Tensor:
    """Unnormalised output softplus(MLP(x)); works for one member (x: (B, d)) or stacked (E, B, d)."""
    hidden = x
    for layer in range(len(params) // 2 - 1):
        hidden = torch.nn.functional.leaky_relu(hidden @ params[2 * layer] + params[2 * layer + 1], NEGATIVE_SLOPE)
    return torch.nn.functional.softplus(hidden @ params[-2] + params[-1]).squeeze(-1)


class FeatureModule(torch.nn.Module):
    """A learned feature: raw state columns -> phi in [0, 1] (clipped when ``clip``), differentiable."""

    def __init__(self, params: list[torch.Tensor], minimum: float, maximum: float, *, clip: bool = False) -> None:
        super().__init__()
        self.weights = torch.nn.ParameterList([torch.nn.Parameter(p.clone()) for p in params])
        self.minimum: torch.Tensor
        self.maximum: torch.Tensor
        self.register_buffer("minimum", torch.tensor(minimum, dtype=params[0].dtype))
        self.register_buffer("maximum", torch.tensor(maximum, dtype=params[0].dtype))
        self.clip = clip

    def raw(self, x: torch.Tensor) -> torch.Tensor:
        """The network's output before normalisation."""
        return forward_raw(list(self.weights), x.to(self.weights[0].dtype))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised feature values (B,)."""
        value = (self.raw(x) - self.minimum) / (self.maximum - self.minimum)
        return value.clamp(0.0, 1.0) if self.clip else value


def save_weights(path: str, params: list[torch.Tensor]) -> None:
    """Weights as safetensors: ``layer{i}.weight`` (in, out) and ``layer{i}.bias`` (1, out)."""
    from safetensors.torch import save_file

    tensors = {}
    for i in range(len(params) // 2):
        tensors[f"layer{i}.weight"] = params[2 * i].contiguous()
        tensors[f"layer{i}.bias"] = params[2 * i + 1].contiguous()
    save_file(tensors, path)


def load_weights(path: str, arch: Architecture) -> list[torch.Tensor]:
    """Read safetensors weights and check them against the architecture (never unpickles)."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    try:
        tensors = load_file(path)
    except (SafetensorError, OSError, ValueError) as err:
        msg = f"{path}: unreadable weights ({err})"
        raise ArtefactError(msg) from None
    params = []
    for i, (fan_in, fan_out) in enumerate(arch.shapes()):
        weight, bias = tensors.get(f"layer{i}.weight"), tensors.get(f"layer{i}.bias")
        if weight is None or bias is None or tuple(weight.shape) != (fan_in, fan_out) or bias.shape != (1, fan_out):
            msg = f"{path}: weights do not match the architecture in feature.json (layer {i})"
            raise ArtefactError(msg)
        params += [weight, bias]
    check_tensors(params, path)
    return [p.to(torch.float32) for p in params]  # float64 from another writer: the network computes in float32


def check_tensors(params: list[torch.Tensor], where: str) -> None:
    """Loaded weights must be float32 or float64 and finite: NaN/inf weights would give NaN values, not an error."""
    for i, p in enumerate(params):
        if p.dtype not in (torch.float32, torch.float64):
            msg = f"{where}: tensor {i}: expected float32 or float64 weights, got {str(p.dtype).removeprefix('torch.')}"
            raise ArtefactError(msg)
        if not bool(torch.isfinite(p).all()):
            msg = f"{where}: tensor {i}: expected finite weights, got NaN or infinity"
            raise ArtefactError(msg)


def check_normaliser(normaliser: dict[str, float], where: object) -> None:
    """A normaliser maps raw outputs to [0, 1] by (min, max): max must exceed min (both are finite when read)."""
    if not normaliser["max"] > normaliser["min"]:
        low, high = normaliser["min"], normaliser["max"]
        msg = f"{where}: normaliser.max: expected a number > normaliser.min ({low}), got {high}"
        raise ArtefactError(msg)
