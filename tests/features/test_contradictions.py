"""The k-fold check for traces that contradict the others, and what learning does with them."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from ferlctl.features import LearnOptions, StatesData, TrainConfig, learn_features
from ferlctl.features.contradictions import check_traces, fold_split, resolve
from ferlctl.kinematics.states import read_states
from ferlctl.vocabulary import Contradicting
from tests.conftest import run_cli
from tests.features.helpers import line_states

GOOD = [np.linspace(0.0, 1.0, 8) + 0.02 * k for k in range(5)]


def _data(tmp_path: Path, odd: np.ndarray) -> StatesData:
    return StatesData.from_states(read_states(line_states(tmp_path, [*GOOD, odd], [(None, None)] * 6)))


def _checks(data: StatesData) -> tuple[dict, dict]:
    options = LearnOptions(check_folds=3, check_epochs=30)
    _, x = data.columns(["positions"])
    given = {0: dict(zip(sorted(data.rows), data.specs(sorted(data.rows)), strict=True))}
    return given, check_traces(x, given, data.order, options)


def test_folds_hold_every_trace_out_once() -> None:
    split = fold_split([3, 5, 8, 13, 21, 34, 55], 3, seed=4)
    assert sorted(t for fold in split for t in fold) == [3, 5, 8, 13, 21, 34, 55]
    assert [len(f) for f in split] == [3, 2, 2]
    assert split == fold_split([3, 5, 8, 13, 21, 34, 55], 3, seed=4)


@pytest.mark.parametrize(
    ("odd", "reason"),
    [(np.linspace(1.2, 1.5, 8), "starts high"), (np.linspace(1.0, 0.0, 8), "runs the wrong way")],
)
def test_a_contradicting_trace_is_flagged_and_acted_on(tmp_path: Path, odd: np.ndarray, reason: str) -> None:
    data = _data(tmp_path, odd)
    given, checks = _checks(data)
    check = checks[0]
    assert check.flagged == [5], [c.to_json() for c in check.checks]
    assert reason in check.checks[5].reasons
    assert all(not c.reasons for c in check.checks[:5])
    assert list(resolve(given[0], check)) == [0, 1, 2, 3, 4, 5]  # warn changes nothing
    dropped = resolve(given[0], replace(check, action=Contradicting.drop))
    assert list(dropped) == [0, 1, 2, 3, 4]
    flipped = resolve(given[0], replace(check, action=Contradicting.flip))[5]
    assert np.array_equal(flipped.rows, given[0][5].rows[::-1])
    relabelled = resolve(given[0], replace(check, action=Contradicting.relabel))[5]
    reasons = check.checks[5].reasons
    if "starts high" in reasons:  # the flagged end gets the fold network's estimate as its label
        assert relabelled.start_label is not None
        assert relabelled.start_label > 0.5
    if "ends low" in reasons:
        assert relabelled.end_label is not None
        assert relabelled.end_label < 0.5
    assert relabelled.start_label is not None or relabelled.end_label is not None


def test_rated_and_short_trace_sets_are_not_checked(tmp_path: Path) -> None:
    rated = line_states(tmp_path, GOOD[:3], [(0.0, 1.0)] * 3)
    data = StatesData.from_states(read_states(rated))
    assert _checks(data)[1] == {}
    short = StatesData.from_states(read_states(line_states(tmp_path, GOOD[:2], [(None, None)] * 2)))
    assert _checks(short)[1] == {}


def test_learn_feature_names_the_contradicting_traces_and_drops_them(tmp_path: Path) -> None:
    states = line_states(tmp_path, [*GOOD, np.linspace(1.2, 1.5, 8)], [(None, None)] * 6)
    out = tmp_path / "f"
    args = ("--subspace", "positions", "--epochs", "5", "--check-folds", "3", "--contradicting", "drop")
    result = run_cli("learn-feature", states, *args, "-o", out)
    assert result.code == 0, result.stderr
    assert "seed 0: trace(s) 5 contradict the others (5 starts high" in " ".join(result.stderr.split())
    assert "left out of training" in result.stderr
    traces = json.loads((out / "feature.json").read_text())["traces"]
    assert (traces["ids"], traces["trained"]) == ([0, 1, 2, 3, 4, 5], [0, 1, 2, 3, 4])
    assert traces["contradictions"]["action"] == "drop"
    assert traces["contradictions"]["flagged"] == [5]
    assert traces["states"] == 5 * 8


def test_the_check_trained_beside_the_features_is_the_check_trained_alone(tmp_path: Path) -> None:
    """With ``warn`` the check's networks train in the features' run: the same checks as a run of their own,
    and the same features as without the check."""
    data = _data(tmp_path, np.linspace(1.2, 1.5, 8))
    options = LearnOptions(
        subspace=["positions"], seeds=(0, 1), check_folds=3, check_epochs=3, config=TrainConfig(epochs=5)
    )
    warned = learn_features(data, options)
    silent = learn_features(data, replace(options, contradicting=Contradicting.off))
    _, x = data.columns(["positions"])
    for with_check, without in zip(warned, silent, strict=True):
        assert all(torch.equal(a, b) for a, b in zip(with_check.member.params, without.member.params, strict=True))
        alone = check_traces(x, {with_check.member.seed: with_check.trained}, data.order, options)
        assert with_check.checks == alone[with_check.member.seed]
        assert without.checks is None
