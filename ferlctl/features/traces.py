"""Where a feature's training traces ran: end-effector paths read back from the states file it was trained on."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ferlctl.artefacts import sha256_path
from ferlctl.errors import FerlError
from ferlctl.kinematics.states import read_states

if TYPE_CHECKING:
    from ferlctl.features.store import LoadedFeature


def training_traces(feature: LoadedFeature) -> list[np.ndarray] | None:
    """EE positions of the feature's training traces, from the states file it was trained on (if still there)."""
    inputs = feature.document.get("provenance", {}).get("inputs", [])
    if not inputs:
        return None
    source = Path(inputs[0]["path"])
    if not source.is_file() or sha256_path(source) != inputs[0]["sha256"]:
        return None
    try:
        states = read_states(source)
    except FerlError:
        return None
    ee = states.layout.ee_frame
    xyz = states.select([f"{ee}.{a}" for a in "xyz"])
    lines = []
    for t in feature.document["traces"]["ids"]:
        rows = np.flatnonzero(states.trace == t)
        lines.append(xyz[rows[np.argsort(states.step[rows])]])
    return lines


def ensemble_traces(features: list[LoadedFeature]) -> list[np.ndarray]:
    """EE paths of every training trace of the ensemble (once each), when the states are still there."""
    seen: dict[bytes, np.ndarray] = {}
    for feature in features:
        for line in training_traces(feature) or []:
            seen.setdefault(line.tobytes(), line)
    return list(seen.values())
