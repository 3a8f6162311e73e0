"""The feature store: a FEATURE_DIR (``feature.json`` + ``weights.safetensors``) written, loaded and applied.

An ensemble is a folder of ``seed-<s>/`` FEATURE_DIRs, which is what learning several seeds writes
(one seed writes a plain FEATURE_DIR). Weights are read with safetensors only: no pickle.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import torch

from ferlctl.artefacts import atomic_directory, check_digest, read_json, sha256_path
from ferlctl.errors import ArtefactError, FeatureError, UsageError
from ferlctl.features.network import Architecture, FeatureModule, check_normaliser, load_weights, save_weights

if TYPE_CHECKING:
    from ferlctl.features.learn import LearnedFeature, StatesData
    from ferlctl.features.options import LearnOptions
    from ferlctl.kinematics.states import States

FEATURE_SCHEMA = "ferlctl.feature"
FEATURE_FILE = "feature.json"
WEIGHTS_FILE = "weights.safetensors"


def feature_document(
    feature: LearnedFeature, data: StatesData, options: LearnOptions, threads: int, provenance: dict[str, Any]
) -> dict[str, Any]:
    """The feature.json document of one learned feature."""
    config = options.config
    origin = options.subspace_origin
    if feature.selection:
        mode, selection = "auto", feature.selection.to_json()
    elif origin is not None:
        mode, selection = "from-file", {"file": str(origin.file), "choice": origin.choice}
    else:
        mode, selection = "explicit", None
    return {
        "schema": FEATURE_SCHEMA,
        "schema_version": 1,
        "architecture": {
            "inputs": len(feature.columns),
            "layers": config.layers,
            "units": config.units,
            "hidden_activation": "leaky_relu(0.01)",
            "output_activation": "softplus",
        },
        "subspace": {"groups": feature.groups, "columns": feature.columns, "mode": mode, "selection": selection},
        "normaliser": {
            "min": feature.member.minimum,
            "max": feature.member.maximum,
            "degenerate": feature.member.degenerate,
        },
        "training": {
            "seed": feature.member.seed,
            "epochs": config.epochs,
            "batch": config.batch,
            "lr": config.lr,
            "weight_decay": config.weight_decay,
            "optimiser": "Adam (L2 weight decay)",
            "equivalence_repeat": options.repeat,
            "equivalence_weight": options.equivalence_weight,
            "selection_epochs": options.selection_epochs,
            "selection_folds": options.selection_folds,
            "bootstrap": options.bootstrap,
            "threads": threads,
            "dtype": "float32",
        },
        "traces": {
            "ids": feature.traces,
            "order": data.order,
            "trained": sorted(feature.trained),
            "labels": {
                str(t): [spec.start_label, spec.end_label]
                for t, spec in sorted(feature.trained.items())
                if spec.start_label is not None or spec.end_label is not None
            },
            "contradictions": feature.checks.to_json() if feature.checks else None,
            "states": int(sum(len(spec.rows) for spec in feature.trained.values())),
            "tuples": {
                "monotonic": feature.tuples.monotonic,
                "equivalence": feature.tuples.equivalence,
                "total": len(feature.tuples),
                **({"sampling": feature.tuples.sampling} if feature.tuples.sampling else {}),
            },
            "labelled": feature.tuples.labelled,
        },
        "loss_curve": feature.member.losses,
        "baseline": feature.baseline,
        "layout": data.layout.to_json(),
        "robot": data.meta["states"].get("robot"),
        "provenance": provenance,
    }


def _write_member(directory: Path, params: list[torch.Tensor], document: dict[str, Any]) -> None:
    """One FEATURE_DIR; feature.json records the weights' SHA-256, so a flipped bit is found on load."""
    directory.mkdir(parents=True, exist_ok=True)
    save_weights(str(directory / WEIGHTS_FILE), params)
    document = {**document, "weights_sha256": sha256_path(directory / WEIGHTS_FILE)}
    (directory / FEATURE_FILE).write_text(json.dumps(document, indent=2, sort_keys=True) + "\n")


def write_features(
    output: Path,
    learned: list[LearnedFeature],
    data: StatesData,
    options: LearnOptions,
    threads: int,
    provenance: dict[str, Any],
) -> None:
    """Write one FEATURE_DIR, or an ensemble folder of ``seed-<s>/`` members, atomically."""
    with atomic_directory(output) as tmp:
        for feature in learned:
            target = tmp if len(learned) == 1 else tmp / f"seed-{feature.member.seed}"
            _write_member(target, feature.member.params, feature_document(feature, data, options, threads, provenance))


@dataclass
class LoadedFeature:
    """A feature directory read back: its document and its differentiable module."""

    path: Path
    document: dict[str, Any]
    module: FeatureModule

    @property
    def columns(self) -> list[str]:
        """The raw-state columns the feature reads, in order."""
        return list(self.document["subspace"]["columns"])

    @property
    def architecture(self) -> Architecture:
        """The network shape recorded in feature.json."""
        return _architecture(self.document)

    @property
    def normaliser(self) -> tuple[float, float]:
        """(min, max) raw output over the training states: the map to [0, 1]."""
        return _normaliser(self.document)


def _architecture(document: dict[str, Any]) -> Architecture:
    arch = document["architecture"]
    return Architecture(int(arch["inputs"]), int(arch["layers"]), int(arch["units"]))


def _normaliser(document: dict[str, Any]) -> tuple[float, float]:
    norm = document["normaliser"]
    return float(norm["min"]), float(norm["max"])


def is_feature_dir(path: Path) -> bool:
    """Whether ``path`` is a single FEATURE_DIR."""
    return (path / FEATURE_FILE).is_file()


def ensemble_members(path: Path) -> list[Path]:
    """The member FEATURE_DIRs of an ensemble folder (``seed-<s>/``, by seed), empty if it is none."""
    if not path.is_dir():
        return []

    def by_seed(member: Path) -> tuple[int, str]:
        suffix = member.name[len("seed-") :]
        return (int(suffix), member.name) if suffix.isdigit() else (1 << 62, member.name)

    return sorted((p for p in path.glob("seed-*") if is_feature_dir(p)), key=by_seed)


def load_feature(directory: Path, *, clip: bool = False) -> LoadedFeature:
    """Read a FEATURE_DIR as a torch module (differentiable; weights via safetensors only)."""
    if not directory.exists():
        msg = f"{directory}: no such feature directory"
        raise UsageError(msg)
    if not directory.is_dir():
        msg = f"{directory}: not a feature directory (a file)"
        raise ArtefactError(msg)
    if not is_feature_dir(directory) and ensemble_members(directory):
        msg = f"{directory}: an ensemble of {len(ensemble_members(directory))} features, not one feature"
        raise ArtefactError(msg)
    document = read_json(directory / FEATURE_FILE, "feature.json", "feature")
    check_normaliser(document["normaliser"], directory / FEATURE_FILE)
    architecture, (low, high) = _architecture(document), _normaliser(document)
    if architecture.inputs != len(document["subspace"]["columns"]):
        expected = len(document["subspace"]["columns"])
        msg = f"{directory / FEATURE_FILE}: architecture.inputs: expected {expected} (the subspace's columns), got "
        msg += str(architecture.inputs)
        raise ArtefactError(msg)
    check_digest(directory / WEIGHTS_FILE, document.get("weights_sha256"), directory / FEATURE_FILE)
    params = load_weights(str(directory / WEIGHTS_FILE), architecture)
    return LoadedFeature(directory, document, FeatureModule(params, low, high, clip=clip))


def load_features(paths: list[Path], *, clip: bool = False) -> list[LoadedFeature]:
    """Every feature the paths name: a FEATURE_DIR is one, an ensemble folder all its members; each once."""
    features: list[LoadedFeature] = []
    seen: set[Path] = set()
    for path in paths:
        members = [path] if is_feature_dir(path) or not ensemble_members(path) else ensemble_members(path)
        for member in members:
            resolved = member.resolve()
            if resolved in seen:
                msg = f"{member}: named twice (directly or through its ensemble folder)"
                raise ArtefactError(msg)
            seen.add(resolved)
            features.append(load_feature(member, clip=clip))
    return features


def apply_feature(feature: LoadedFeature, states: States) -> pa.Table:
    """The feature's normalised value and raw output on every state, keyed by trace and step."""
    x = torch.as_tensor(states.select(feature.columns), dtype=torch.float32)
    if not len(x):
        msg = f"{states.where}: holds no states"
        raise FeatureError(msg)
    with torch.no_grad():
        raw = feature.module.raw(x)
        value = feature.module(x)
    return pa.table(
        {
            "trace": pa.array(states.trace),
            "step": pa.array(states.step),
            "value": pa.array(value.double().numpy()),
            "raw": pa.array(raw.double().numpy()),
        }
    )


def values_summary(table: pa.Table) -> tuple[float, float, float]:
    """(mean, min, max) of an applied feature's values."""
    value = table.column("value").to_numpy()
    return float(np.mean(value)), float(np.min(value)), float(np.max(value))
