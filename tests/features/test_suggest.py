"""suggest-starts' parts: normalisation over the candidates, the scores, spread picks, starts files, bootstrap."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from ferlctl.artefacts import provenance, write_table
from ferlctl.errors import ArtefactError, FeatureError, UsageError
from ferlctl.features import LearnOptions, LoadedFeature, StatesData, TrainConfig, learn_features, write_features
from ferlctl.features.network import Architecture, FeatureModule, init_member
from ferlctl.features.options import StartScore, SuggestOptions
from ferlctl.features.suggest import normalised_values, read_starts, spread_picks, start_scores, suggest_starts
from ferlctl.kinematics.states import read_states
from ferlctl.planning.pairs import Pairs, write_pairs
from tests.features.helpers import line_states

JOINTS = ["j1", "j2"]


def _member(seed: int, low: float, high: float) -> LoadedFeature:
    module = FeatureModule(init_member(Architecture(3, 1, 8), seed), low, high)
    return LoadedFeature(Path(f"seed-{seed}"), {"subspace": {"columns": ["ee.x", "ee.y", "ee.z"]}}, module)


def test_members_are_compared_after_normalising_over_the_candidates(tmp_path: Path) -> None:
    """Two copies of one network with different training normalisers agree exactly; another network does not."""
    states = read_states(line_states(tmp_path, [np.linspace(-2, 2, 40)], [(None, None)]))
    values = normalised_values([_member(1, 0.0, 1.0), _member(1, -5.0, 9.0), _member(2, 0.0, 1.0)], states)
    assert values.shape == (3, 40)
    assert values.min(axis=1) == pytest.approx([0, 0, 0])
    assert values.max(axis=1) == pytest.approx([1, 1, 1])
    assert np.array_equal(values[0], values[1])
    assert start_scores(values[:2], StartScore.disagreement, 0)["score"].max() == 0.0
    assert start_scores(values, StartScore.disagreement, 0)["score"].max() > 0.05


def test_scores() -> None:
    values = np.array([[0.0, 0.5, 1.0, 1.0], [1.0, 0.5, 1.0, 0.0]])
    scores = start_scores(values, StartScore.disagreement, 0)
    assert scores["disagreement"] == pytest.approx([0.5, 0.0, 0.0, 0.5])
    assert scores["mean"] == pytest.approx([0.5, 0.5, 1.0, 0.5])
    assert start_scores(values, StartScore.weighted, 0)["score"] == pytest.approx([0.25, 0.0, 0.0, 0.25])
    confusion = start_scores(values, StartScore.confusion, 0)["score"]
    assert confusion == pytest.approx([0.5, 0.5, 0.0, 0.5])  # mean 1.0: the members are sure it is high
    optimistic = start_scores(values, StartScore.optimistic, 0)["score"]
    assert optimistic == pytest.approx([1.0, 0.5, 1.0, 1.0])  # sure it is high, or maybe: both rank first
    random = start_scores(values, StartScore.random, 3)["score"]
    assert np.array_equal(random, start_scores(values, StartScore.random, 3)["score"])
    assert not np.array_equal(random, start_scores(values, StartScore.random, 4)["score"])


def test_picks_spread_over_the_top_candidates() -> None:
    """The best candidate first, then the farthest of the pool; a pool of exactly k holds the k best."""
    rng = np.random.default_rng(0)
    near, far = rng.normal(0, 0.01, (50, 3)), rng.normal(0, 0.01, (50, 3)) + np.array([1.0, 0, 0])
    points = np.vstack([near, far])
    scores = np.r_[np.linspace(1.0, 0.6, 50), np.linspace(0.59, 0.5, 50)]  # the near cluster scores higher
    spread = spread_picks(scores, points, 2, pool=1.0)
    assert spread[0] == 0
    assert spread[1] >= 50
    top = spread_picks(scores, points, 3, pool=0.01)
    assert top[0] == 0
    assert set(top) == {0, 1, 2}
    assert len(set(spread_picks(np.ones(100), np.zeros((100, 3)), 5, pool=1.0))) == 5  # duplicates: still 5 picks
    # a trace already through the near cluster: the first pick is the pool's farthest from it, the next the
    # farthest from it and the trace
    taught = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    away = spread_picks(scores, points, 2, pool=1.0, taught=taught)
    assert away[0] >= 50
    assert np.linalg.norm(points[away[0]] - taught, axis=1).min() == pytest.approx(
        np.linalg.norm(points[:, None] - taught[None], axis=2).min(axis=1).max()
    )
    assert away[1] >= 50  # the near cluster is where the trace already is
    assert np.array_equal(
        spread_picks(scores, points, 3, pool=1.0, taught=np.empty((0, 3))), spread_picks(scores, points, 3, pool=1.0)
    )


def test_starts_files(tmp_path: Path) -> None:
    """A starts table in rank order, a pairs table's start columns, and the errors."""
    ranked = pa.table(
        {
            "rank": pa.array([2, 1], pa.int32()),
            "candidate": pa.array([5, 3], pa.int64()),
            **{name: [0.0, 0.0] for name in ("score", "disagreement", "mean", "ee.x", "ee.y", "ee.z")},
            "j1": [0.2, 0.1],
            "j2": [2.0, 1.0],
        }
    )
    write_table(
        tmp_path / "s.parquet", ranked, {"starts": STARTS_ENTRY, "provenance": provenance("suggest-starts", [], {})}
    )
    starts = read_starts(tmp_path / "s.parquet", JOINTS)
    assert starts.q.tolist() == [[0.1, 1.0], [0.2, 2.0]]
    assert read_starts(tmp_path / "s.parquet", JOINTS, 1).q.tolist() == [[0.1, 1.0]]
    write_pairs(
        tmp_path / "p.parquet",
        Pairs(np.array([[0.3, 0.4]]), np.zeros((1, 2)), JOINTS, np.ones(1)),
        provenance("pairs", [], {}),
    )
    assert read_starts(tmp_path / "p.parquet", JOINTS).q.tolist() == [[0.3, 0.4]]
    with pytest.raises(ArtefactError, match=r"start\.<joint>"):
        read_starts(tmp_path / "p.parquet", ["j1", "j3"])
    with pytest.raises(UsageError, match="choose between 1 and 2"):
        read_starts(tmp_path / "s.parquet", JOINTS, 3)
    write_table(
        tmp_path / "nan.parquet",
        ranked.set_column(ranked.column_names.index("j1"), "j1", pa.array([np.nan, 0.0])),
        {"starts": STARTS_ENTRY, "provenance": provenance("suggest-starts", [], {})},
    )
    with pytest.raises(ArtefactError, match="column j1: expected finite numbers, got nan"):
        read_starts(tmp_path / "nan.parquet", JOINTS)


#: The ``ferlctl.starts`` entry of a suggested-starts table (as suggest-starts writes it).
STARTS_ENTRY = {
    "schema": "ferlctl.starts",
    "schema_version": 1,
    "score": "disagreement",
    "k": 2,
    "pool": 0.05,
    "seed": 0,
    "members": ["ens/seed-0"],
    "candidates": {"path": "c.parquet", "states": 10},
    "joints": JOINTS,
    "units": "rad",
    "ee_frame": "ee",
    "normalisation": "each member min-max over the candidates",
    "scores": {},
}


def test_bootstrap_members_resample_their_traces(tmp_path: Path) -> None:
    """Each member trains on as many traces, drawn with replacement from its stream, and equals its solo run."""
    traces = [np.linspace(0, 1, 5) + 0.01 * k for k in range(6)]
    data = StatesData.from_states(read_states(line_states(tmp_path, traces, [(None, None)] * 6)))
    options = LearnOptions(subspace=["positions"], seeds=(0, 1, 2, 3), config=TrainConfig(epochs=2), bootstrap=True)
    learned = learn_features(data, options)
    ids = [f.traces for f in learned]
    assert all(len(t) == 6 and t == sorted(t) and set(t) <= set(range(6)) for t in ids)
    assert any(len(set(t)) < 6 for t in ids)  # with replacement
    assert len({tuple(t) for t in ids}) > 1  # each member its own draw
    solo = learn_features(data, LearnOptions(**{**options.__dict__, "seeds": (2,)}))[0]
    assert solo.traces == ids[2]
    assert all(np.array_equal(a, b) for a, b in zip(solo.member.params, learned[2].member.params, strict=True))
    plain = learn_features(data, LearnOptions(**{**options.__dict__, "bootstrap": False}))
    assert all(f.traces == list(range(6)) for f in plain)


def test_refusals(tmp_path: Path) -> None:
    """One network cannot disagree with itself; candidates must hold joint angles to start from."""
    states = line_states(tmp_path, [np.linspace(0, 1, 5), np.linspace(0, 1, 4)], [(None, None)] * 2)
    data = StatesData.from_states(read_states(states))
    options = LearnOptions(subspace=["positions"], seeds=(0, 1), config=TrainConfig(epochs=1))
    write_features(
        tmp_path / "ens", learn_features(data, options), data, options, 1, provenance("learn-feature", [], {})
    )
    with pytest.raises(FeatureError, match="cannot disagree with itself"):
        suggest_starts([tmp_path / "ens" / "seed-0"], states, SuggestOptions(), {})
    with pytest.raises(ArtefactError, match="no joint angles"):
        suggest_starts([tmp_path / "ens"], states, SuggestOptions(), {})
