"""The suggest-starts stage: ask the person for traces starting where an ensemble of learned features disagrees.

The paper's discussion (after Reddy et al. 2019): fit an ensemble of features, then query new traces
from states where it disagrees. A feature is defined only up to monotone rescaling, so every member's
raw output is first min-max normalised over the candidates; a candidate's disagreement is the standard
deviation of the members' values there, its confusion 0.5 - |mean - 0.5|. Disagreement alone asks
mostly where the members extrapolate, far from the traces, where a sparse feature is 0 and the person
can only rate the start 0; such traces, where the ensemble did not expect the feature, lift the
learned feature off 0 around them (laptop, 10 seeds, 6 traces, test states above the table: MSE 0.052
against 0.010 from the teacher's own starts). So the default weighs the disagreement by the members'
mean, asking where they disagree and expect the feature (0.0063). The k picks are spread over the
top-scoring candidates by greedy farthest-point choice on the end effector's position, so that one
round does not ask k times for nearly the same trace. By default (``away_from_traces``) the first pick
is the top pool's farthest from the ensemble's training traces, so that a round does not ask for a
trace where one is already: with the top 5 % as the pool, this is what makes proxemics learn from 6
traces what random starts teach in 10, and laptop keeps its gain (README); without it the first pick
is the best score. Several ensembles (e.g. on different ``--subspace``) ask as one committee: members that
read different inputs disagree where the traces leave open what the feature depends on, which members that
differ only in their initialisation do not (table on ``positions``, README).
Out: the picks as a starts Parquet (which ``simulate_recording`` and a lab's teaching session start
from), and what their figure page (``ferlctl.evaluate.starts_page``) shows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import torch

from ferlctl.artefacts import provenance, read_table, write_table
from ferlctl.errors import ArtefactError, FeatureError, UsageError
from ferlctl.features.options import StartScore, SuggestOptions
from ferlctl.features.store import load_features
from ferlctl.features.traces import ensemble_traces
from ferlctl.kinematics.states import read_states
from ferlctl.progress import SILENT
from ferlctl.seeding import rng

if TYPE_CHECKING:
    from ferlctl.features.store import LoadedFeature
    from ferlctl.kinematics.states import States
    from ferlctl.progress import Progress

STARTS_SCHEMA = "ferlctl.starts"
#: What ``--starts`` reads, by its metadata: suggested starts, pairs, plans, states or a test set, or traces.
STARTS_KINDS = {
    "starts": "starts",
    "pairs": "pairs",
    "trajectories": "trajectories",
    "states": "testset",
    "dataset": "traces",
}
EE_COLUMNS = ("ee.x", "ee.y", "ee.z")


@dataclass(frozen=True)
class Starts:
    """Start configurations (n, J) in rad, in the order to use them, and the file they came from."""

    q: np.ndarray
    joints: list[str]
    path: Path


def read_starts(path: Path, joints: list[str], count: int | None = None) -> Starts:
    """Start configurations from a starts Parquet (by rank), a states Parquet (its joint columns, in row
    order) or a pairs Parquet (its ``start.<joint>`` columns); the first ``count`` of them when given."""
    table, _ = read_table(path, "starts", STARTS_KINDS)
    names = table.column_names
    if all(j in names for j in joints):
        columns = list(joints)
    elif all(f"start.{j}" in names for j in joints):
        columns = [f"start.{j}" for j in joints]
    else:
        msg = f"{path}: holds neither the joint columns {', '.join(joints[:2])}, ... nor start.<joint> columns"
        raise ArtefactError(msg)
    q = np.column_stack([table.column(c).to_numpy() for c in columns]).astype(np.float64)
    if not len(q):
        msg = f"{path}: holds no start configurations"
        raise ArtefactError(msg)
    if not np.isfinite(q).all():
        msg = f"{path}: row {int(np.argwhere(~np.isfinite(q))[0][0])} holds a non-finite joint angle"
        raise ArtefactError(msg)
    if "rank" in names:
        q = q[np.argsort(table.column("rank").to_numpy(), kind="stable")]
    if count is not None and not 1 <= count <= len(q):
        msg = f"{path} holds {len(q)} start configurations; choose between 1 and {len(q)} of them"
        raise UsageError(msg, parameter="count", value=count)
    return Starts(q[:count], list(joints), Path(path))


def normalised_values(features: list[LoadedFeature], candidates: States) -> np.ndarray:
    """Every member's raw output on the candidates, min-max normalised over them: (members, candidates).

    A member constant over the candidates has no opinion and is 0 everywhere.
    """
    rows = []
    for feature in features:
        x = torch.as_tensor(candidates.select(feature.columns), dtype=torch.float32)
        with torch.no_grad():
            raw = feature.module.raw(x).double().numpy()
        span = float(raw.max() - raw.min())
        rows.append((raw - raw.min()) / span if span > 0 else np.zeros_like(raw))
    return np.stack(rows)


def start_scores(values: np.ndarray, score: StartScore, seed: int) -> dict[str, np.ndarray]:
    """Per candidate: the members' mean, their disagreement (standard deviation), and the chosen score
    (higher is more informative)."""
    mean, spread = values.mean(axis=0), values.std(axis=0)
    if score is StartScore.disagreement:
        chosen = spread
    elif score is StartScore.weighted:
        chosen = spread * mean
    elif score is StartScore.confusion:
        chosen = 0.5 - np.abs(mean - 0.5)
    elif score is StartScore.optimistic:
        chosen = mean + spread
    else:
        chosen = rng(seed).random(values.shape[1])
    return {"score": chosen, "disagreement": spread, "mean": mean}


def spread_picks(
    scores: np.ndarray, points: np.ndarray, k: int, pool: float, taught: np.ndarray | None = None
) -> np.ndarray:
    """k candidates in pick order from the top ``pool`` fraction by score, each the one farthest from those
    already picked (greedy farthest-point on ``points``). The first is the best score, or with ``taught``
    (points of the training traces, (M, 3)) the one farthest from them."""
    order = np.argsort(-scores, kind="stable")
    top = order[: max(k, math.ceil(pool * len(scores)))]
    if taught is None or not len(taught):
        chosen = [0]
        distance = np.linalg.norm(points[top] - points[top[0]], axis=1)
    else:
        from scipy.spatial import cKDTree

        distance = cKDTree(taught).query(points[top])[0]  # nearest trace state, without a pool x states matrix
        chosen = [int(np.argmax(distance))]
        distance = np.minimum(distance, np.linalg.norm(points[top] - points[top[chosen[0]]], axis=1))
    for _ in range(k - 1):
        distance[chosen] = -1.0
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.linalg.norm(points[top] - points[top[chosen[-1]]], axis=1))
    picks: np.ndarray = top[chosen]
    return picks


@dataclass
class Suggestion:
    """Suggested starts: the ranked table with its metadata, and what the figure page shows."""

    table: pa.Table
    metadata: dict[str, Any]
    points: np.ndarray
    scores: dict[str, np.ndarray]
    picks: np.ndarray
    candidates: States
    features: list[LoadedFeature]
    traces: list[np.ndarray] | None = None  # the training traces' EE paths, when already read


def suggest_starts(
    feature_paths: list[Path],
    candidates_path: Path,
    options: SuggestOptions,
    parameters: dict[str, Any],
    progress: Progress = SILENT,
) -> Suggestion:
    """Score every candidate start by the members of the ensembles at ``feature_paths`` (one committee) and pick
    k informative, spread-out ones."""
    features = load_features(feature_paths)
    if len(features) < 2 and options.score in (StartScore.disagreement, StartScore.weighted, StartScore.optimistic):
        msg = f"{feature_paths[0]}: one feature cannot disagree with itself; give an ensemble (several `seeds`)"
        raise FeatureError(msg)
    candidates = read_states(candidates_path, "candidate states")
    joints = list(candidates.layout.joints)
    if not joints:
        msg = f"{candidates_path}: the candidate states hold no joint angles to start from"
        raise ArtefactError(msg)
    if len(candidates.x) < options.k:
        msg = f"{candidates_path} holds {len(candidates.x)} candidate states, fewer than the starts asked for"
        raise UsageError(msg, parameter="k", value=options.k)
    progress.start("scoring candidates", 1)
    ee = candidates.layout.ee_frame
    points = candidates.select([f"{ee}.{a}" for a in "xyz"])
    values = normalised_values(features, candidates)
    scores = start_scores(values, options.score, options.seed)
    traces = ensemble_traces(features) if options.away_from_traces and options.score is not StartScore.random else None
    taught = np.concatenate(traces) if traces else None  # None: not asked, or the states file is gone
    picks = spread_picks(scores["score"], points, options.k, options.pool, taught)
    progress.advance(1)
    columns: dict[str, Any] = {
        "rank": pa.array(np.arange(1, len(picks) + 1, dtype=np.int32)),
        "candidate": pa.array(picks.astype(np.int64)),
        **{name: pa.array(scores[name][picks]) for name in ("score", "disagreement", "mean")},
        **{j: pa.array(candidates.column(j)[picks]) for j in joints},
        **{name: pa.array(points[picks, i]) for i, name in enumerate(EE_COLUMNS)},
    }
    table = pa.table(columns)
    record = provenance("suggest-starts", [*feature_paths, candidates_path], parameters)
    metadata = {
        "starts": {
            "schema": STARTS_SCHEMA,
            "schema_version": 1,
            "score": str(options.score),
            "k": options.k,
            "pool": options.pool,
            "seed": options.seed,
            "members": [str(f.path) for f in features],
            "candidates": {"path": str(candidates_path), "states": len(candidates.x)},
            "joints": joints,
            "units": "rad",
            "ee_frame": ee,
            "normalisation": "each member min-max over the candidates",
            # states of the training traces the picks were spread from (None: not asked, or not found)
            "away_from_traces": None if taught is None else {"states": len(taught)},
            "scores": {name: _summary(values_) for name, values_ in scores.items()},
        },
        "provenance": record,
    }
    return Suggestion(table, metadata, points, scores, picks, candidates, features, traces)


def _summary(values: np.ndarray) -> dict[str, float]:
    return {"min": float(values.min()), "median": float(np.median(values)), "max": float(values.max())}


def write_suggestion(output: Path, suggestion: Suggestion) -> None:
    """The starts Parquet, written atomically (its figure page: ``ferlctl.evaluate.starts_page``)."""
    write_table(output, suggestion.table, suggestion.metadata)
