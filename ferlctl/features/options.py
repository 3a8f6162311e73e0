"""How a feature is learned: typed options with the defaults stated once (the paper's appendix values).

Torch-free, so the CLI can read the defaults without slowing ``--help``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Any

from ferlctl.errors import UsageError
from ferlctl.vocabulary import Contradicting

if TYPE_CHECKING:
    from pathlib import Path

#: Candidate subspaces of automatic selection: the paper's 27-D positions and 9-D EE rotation, the EE's
#: position alone and over the table plane, that plane with the EE's distances to the objects, and the EE
#: relative to each object that moves between traces (README "learn-feature"). Not ``ee_z``: a 1-D network
#: that learns next to nothing scores a low held-out loss, and selection chose it for laptop in 3 of 10 seeds
#: (raw MSE 0.38 there). Not ``ee_distances`` alone: it has the lower held-out loss on proxemics too, where
#: its round bump doubles the raw MSE (0.036 against 0.017); beside ``ee_xy`` the network can still learn
#: proxemics' elongated shape, and between objects is learned from 10 rated traces (0.038 against 0.105).
DEFAULT_CANDIDATES: tuple[tuple[str, ...], ...] = (
    ("positions",),
    ("ee_rotation",),
    ("ee_position",),
    ("ee_xy",),
    ("ee_xy", "ee_distances"),
    ("ee_relative:*",),
)


#: Upper bounds of the hyper-parameters, as feature.json's schema states them: a feature trained past them
#: would be refused by its own reader (a loss curve of a million epochs is about 20 MB of JSON, under the
#: 64 MiB any JSON read allows).
LIMITS = {"layers": 64, "units": 65536, "epochs": 1_000_000}


@dataclass(frozen=True)
class TrainConfig:
    """Hyper-parameters; defaults are the paper's appendix "FERL Training Details"."""

    layers: int = 2
    units: int = 64
    epochs: int = 100
    batch: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-3
    beta1: float = 0.9
    beta2: float = 0.999
    eps: float = 1e-8

    def __post_init__(self) -> None:
        for name in ("layers", "units", "epochs", "batch"):
            if getattr(self, name) < 1:
                raise UsageError("must be at least 1", parameter=name, value=getattr(self, name))
            if getattr(self, name) > LIMITS.get(name, math.inf):
                raise UsageError(f"must be at most {LIMITS[name]:,}", parameter=name, value=getattr(self, name))
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise UsageError("must be a positive number", parameter="lr", value=self.lr)
        if not (math.isfinite(self.weight_decay) and self.weight_decay >= 0):
            raise UsageError("must be a non-negative number", parameter="weight_decay", value=self.weight_decay)


@dataclass(frozen=True)
class SubspaceOrigin:
    """Where a fixed subspace came from when it was not chosen here: a SUBSPACE.json's choice."""

    file: Path
    choice: dict[str, Any]


@dataclass(frozen=True)
class LearnOptions:
    """How to pick traces and subspace, and how to train."""

    subspace: list[str] | None = None  # None: automatic selection
    subspace_origin: SubspaceOrigin | None = None
    candidates: tuple[tuple[str, ...], ...] = DEFAULT_CANDIDATES
    traces: int | None = None  # None: all traces (or trace_ids)
    trace_ids: list[int] | None = None
    seeds: tuple[int, ...] = (0,)
    config: TrainConfig = field(default_factory=TrainConfig)
    selection_epochs: int = 10
    selection_folds: int = 2  # 1: the paper's single split; 2: the halves also swap roles, scores averaged
    repeat: int = 5  # copies of every start-start / end-end tuple
    equivalence_weight: float = 10.0
    bootstrap: bool = False  # each member trains on a resample (with replacement) of its traces
    contradicting: Contradicting = Contradicting.warn  # traces that contradict the others (contradictions.py)
    check_folds: int = 5
    check_epochs: int = 10

    def __post_init__(self) -> None:
        for name in ("selection_epochs", "check_epochs"):
            if not 1 <= getattr(self, name) <= LIMITS["epochs"]:
                msg = f"must be between 1 and {LIMITS['epochs']:,}"
                raise UsageError(msg, parameter=name, value=getattr(self, name))
        if self.selection_folds not in (1, 2):
            msg = "must be 1 (the paper's single split) or 2 (both halves held out in turn)"
            raise UsageError(msg, parameter="selection_folds", value=self.selection_folds)
        if self.repeat < 0:
            raise UsageError("must be 0 or more", parameter="repeat", value=self.repeat)
        if not (math.isfinite(self.equivalence_weight) and self.equivalence_weight > 0):
            raise UsageError("must be a positive number", parameter="equivalence_weight", value=self.equivalence_weight)
        if self.check_folds < 2:
            raise UsageError("must be at least 2", parameter="check_folds", value=self.check_folds)
        if self.trace_ids is not None and self.traces is not None:
            raise UsageError("give a number of traces or trace ids, not both", parameter="traces", value=self.traces)
        if self.trace_ids is not None and len(set(self.trace_ids)) != len(self.trace_ids):
            raise UsageError("a trace may be named once", parameter="trace_ids", value=self.trace_ids)
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise UsageError("give one or more distinct seeds", parameter="seeds", value=list(self.seeds))
        if not self.candidates:
            raise UsageError("name at least one candidate subspace", parameter="candidates", value=[])


class StartScore(StrEnum):
    """How suggest-starts scores a candidate start: by the ensemble's disagreement, its confusion, or at random."""

    disagreement = "disagreement"  # standard deviation of the members' values
    weighted = "weighted"  # disagreement x mean: where the members disagree and expect the feature expressed
    confusion = "confusion"  # 0.5 - |mean - 0.5|: the ensemble cannot say high or low
    optimistic = "optimistic"  # mean + disagreement: where the feature may be high (an upper confidence bound)
    random = "random"  # the baseline: no model of what is informative


@dataclass(frozen=True)
class SuggestOptions:
    """How many starts to suggest, how to score candidates, and over how many top candidates to spread them."""

    k: int = 5
    score: StartScore = StartScore.weighted  # plain disagreement asks where the feature is 0 (see the README)
    pool: float = 0.05  # the k picks spread over this top fraction of the candidates (at least k of them)
    seed: int = 0  # the random score's draw
    away_from_traces: bool = True  # spread the picks from the ensemble's training traces too (not random's)

    def __post_init__(self) -> None:
        if self.k < 1:
            raise UsageError("suggest at least one start", parameter="k", value=self.k)
        if not (math.isfinite(self.pool) and 0 < self.pool <= 1):
            raise UsageError("must be a fraction in (0, 1]", parameter="pool", value=self.pool)
