"""The deep MaxEnt IRL cost network (the paper's ME-IRL baseline) and its folder: a cost like any other.

The network reads the 27-D ``positions`` columns (7 frame xyz + 2 object xyz): 2 hidden layers of 128
units with leaky ReLU (also on the scalar output, as the authors' ``ReLuNet``), Xavier-normal weights with
the leaky-ReLU gain and zero biases; that scalar and the k known features (range-normalised) go through
one ``Linear(1 + k, 1)`` (PyTorch's default init) and a softplus: the cost C(s) >= 0, reward -C.

An IRL folder holds ``irl.json`` (columns, known features, architecture, normaliser, provenance) and
``weights.safetensors``; a REWARD.json term of kind ``irl`` (weight 1, range 1) points at it. The training
loop is :mod:`ferlctl.reward.irl`.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from ferlctl.artefacts import check_digest, read_json, sha256_path, write_json
from ferlctl.errors import ArtefactError, UsageError
from ferlctl.features.network import NEGATIVE_SLOPE, check_normaliser, check_tensors
from ferlctl.reward.state_terms import ground_truth_term, term_features
from ferlctl.reward.terms import IRL_FILE, make_term

if TYPE_CHECKING:
    from collections.abc import Sequence

    from ferlctl.kinematics.layout import StateLayout
    from ferlctl.reward.terms import Term

IRL_SCHEMA = "ferlctl.irl"
IRL_WEIGHTS = "weights.safetensors"
#: Also importable from here, with the folder it names.
__all__ = [
    "IRL_FILE",
    "IRL_SCHEMA",
    "IRL_WEIGHTS",
    "IrlCost",
    "IrlNetwork",
    "known_terms",
    "load_irl",
    "parameter_shapes",
    "write_irl",
]


def parameter_shapes(inputs: int, known: int, layers: int, units: int) -> list[tuple[int, int]]:
    """Shapes of [W1 (in, out), b1 (1, out), ..., W (1 + known, 1), b (1, 1)]: MLP to one unit, then the combiner."""
    widths = [inputs] + [units] * layers + [1]
    mlp = [shape for pair in itertools.pairwise(widths) for shape in (pair, (1, pair[1]))]
    return [*mlp, (1 + known, 1), (1, 1)]


def known_terms(known: Sequence[str]) -> list[Term]:
    """Ground-truth terms (weight 1, the authors' ranges) for the known features an IRL cost combines."""
    terms = [make_term(name, 1.0) for name in known]
    odd = [t.name for t in terms if t.kind != "ground_truth"]
    if odd:
        msg = f"known feature(s) {', '.join(odd)}: an IRL cost combines ground-truth features only"
        raise UsageError(msg, parameter="known", value=list(known))
    if len({t.name for t in terms}) != len(terms):
        raise UsageError("a known feature may be named once", parameter="known", value=list(known))
    return terms


class IrlNetwork(torch.nn.Module):
    """The cost network: MLP on ``columns`` -> scalar, combined with the known features -> softplus."""

    def __init__(self, columns: list[str], known: list[Term], params: list[torch.Tensor]) -> None:
        super().__init__()
        self.columns = list(columns)
        self.known = list(known)
        self.params = torch.nn.ParameterList([torch.nn.Parameter(p.clone()) for p in params])

    @classmethod
    def initial(
        cls, columns: list[str], known: list[Term], *, layers: int, units: int, seed: int, dtype: torch.dtype
    ) -> IrlNetwork:
        """A fresh network: Xavier-normal (leaky-ReLU gain) MLP weights, zero biases, default-init combiner."""
        generator = torch.Generator().manual_seed(seed)
        gain = torch.nn.init.calculate_gain("leaky_relu", NEGATIVE_SLOPE)
        shapes = parameter_shapes(len(columns), len(known), layers, units)
        params: list[torch.Tensor] = []
        for fan_in, fan_out in shapes[:-2:2]:
            std = gain * math.sqrt(2.0 / (fan_in + fan_out))
            params += [torch.randn(fan_in, fan_out, generator=generator, dtype=torch.float64) * std]
            params += [torch.zeros(1, fan_out, dtype=torch.float64)]
        bound = 1.0 / math.sqrt(1 + len(known))  # torch.nn.Linear's default init, as the authors' combiner
        for shape in shapes[-2:]:
            params += [(torch.rand(*shape, generator=generator, dtype=torch.float64) * 2 - 1) * bound]
        return cls(columns, known, [p.to(dtype) for p in params])

    def forward(self, x: torch.Tensor, known: torch.Tensor) -> torch.Tensor:
        """(B,) cost of inputs (B, d) and range-normalised known features (B, k)."""
        hidden = x
        for layer in range(len(self.params) // 2 - 1):
            hidden = torch.nn.functional.leaky_relu(
                hidden @ self.params[2 * layer] + self.params[2 * layer + 1], NEGATIVE_SLOPE
            )
        combined = torch.cat([hidden, known.to(hidden.dtype)], 1) @ self.params[-2] + self.params[-1]
        return torch.nn.functional.softplus(combined).squeeze(1)


class IrlCost(torch.nn.Module):
    """An IRL network on the raw states of one layout: states (B, D) -> cost (B,); checks columns and objects."""

    def __init__(self, network: IrlNetwork, layout: StateLayout, *, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        missing = [c for c in network.columns if c not in layout.columns]
        if missing:
            msg = (
                f"the IRL cost reads column(s) {', '.join(missing[:3])}, which the scene's raw state lacks "
                f"(objects: {', '.join(layout.objects) or 'none'})"
            )
            raise ArtefactError(msg)
        self.network = network.to(dtype)
        self.index: torch.Tensor
        self.register_buffer("index", torch.tensor([layout.columns.index(c) for c in network.columns]))
        self.known = (
            term_features(
                [ground_truth_term(t, layout) for t in network.known], [t.range for t in network.known], dtype
            )
            if network.known
            else None
        )

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """(B,) cost."""
        known = self.known(states) if self.known is not None else states.new_zeros(len(states), 0)
        cost: torch.Tensor = self.network(states.index_select(1, self.index).to(self.network.params[0].dtype), known)
        return cost


def _known_json(term: Term) -> dict[str, Any]:
    return {"feature": term.feature, "range": term.range}


def write_irl(folder: Path, network: IrlNetwork, normaliser: tuple[float, float], record: dict[str, Any]) -> None:
    """An IRL folder: irl.json and weights.safetensors (``p0`` .. ``pN``)."""
    from safetensors.torch import save_file

    folder.mkdir(parents=True, exist_ok=True)
    save_file({f"p{i}": p.detach().contiguous() for i, p in enumerate(network.params)}, str(folder / IRL_WEIGHTS))
    units = int(network.params[0].shape[1])
    document = {
        "schema": IRL_SCHEMA,
        "schema_version": 1,
        "columns": network.columns,
        "known": [_known_json(t) for t in network.known],
        "architecture": {"inputs": len(network.columns), "layers": len(network.params) // 2 - 2, "units": units},
        "cost": "softplus(Linear(1+k,1)(cat(leaky_relu(MLP(columns)), known / range)))",
        "normaliser": {"min": normaliser[0], "max": normaliser[1], "over": "demonstration states"},
        "provenance": record,
        "weights_sha256": sha256_path(folder / IRL_WEIGHTS),
    }
    write_json(folder / IRL_FILE, document)


def load_irl(folder: Path) -> IrlNetwork:
    """Read an IRL folder, weights checked against irl.json (never unpickles)."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    document = read_json(Path(folder) / IRL_FILE, "IRL cost", "irl")
    columns = [str(c) for c in document["columns"]]
    known = [make_term(str(k["feature"]), 1.0, range_=float(k["range"])) for k in document["known"]]
    layers, units = int(document["architecture"]["layers"]), int(document["architecture"]["units"])
    check_normaliser(document["normaliser"], Path(folder) / IRL_FILE)
    check_digest(Path(folder) / IRL_WEIGHTS, document.get("weights_sha256"), Path(folder) / IRL_FILE)
    try:
        tensors = load_file(str(Path(folder) / IRL_WEIGHTS))
    except (SafetensorError, OSError, ValueError) as err:
        msg = f"{folder}: unreadable IRL weights ({err})"
        raise ArtefactError(msg) from None
    expected = parameter_shapes(len(columns), len(known), layers, units)
    params = [tensors[f"p{i}"] for i in range(len(expected)) if f"p{i}" in tensors]
    if len(tensors) != len(expected) or [tuple(p.shape) for p in params] != expected:
        msg = f"{folder}: weights do not match the architecture in {IRL_FILE}"
        raise ArtefactError(msg)
    check_tensors(params, f"{folder / IRL_WEIGHTS}")
    return IrlNetwork(columns, known, [p.to(torch.float64) for p in params])  # written in float64
