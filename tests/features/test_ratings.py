"""Start/end ratings: the simulated rater, the ratings CSV, and learning from them."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from ferlctl.errors import ArtefactError, UsageError
from ferlctl.features import StatesData
from ferlctl.features.ratings import Rating, read_ratings, simulated_ratings, write_ratings
from ferlctl.groundtruth import admit_typed
from ferlctl.kinematics.layout import StateLayout
from ferlctl.kinematics.states import read_states
from ferlctl.outputs import artefact_kind
from tests.conftest import run_cli
from tests.features.helpers import line_states

GT = admit_typed("tests.features.test_ratings:along_x")  # a library caller names its own code


def along_x(states: torch.Tensor, layout: StateLayout) -> torch.Tensor:
    """A ground truth for the line states: phi = x."""
    return states[:, layout.columns.index("ee.x")]


def _states(tmp_path: Path) -> Path:
    return line_states(tmp_path, [np.linspace(0.0, 1.0, 5), np.linspace(0.55, 0.8, 4)], [(None, None)] * 2)


def test_the_simulated_rater_reads_the_ground_truth_at_both_ends(tmp_path: Path) -> None:
    ratings = simulated_ratings(read_states(_states(tmp_path)), GT)
    assert ratings == [Rating(0, 0.0, 10.0), Rating(1, 6.0, 8.0)]  # 0.55 rounds to 6 (half to even: 5.5 -> 6)
    assert ratings[1].labels == (0.6, 0.8)
    path = tmp_path / "r.csv"
    write_ratings(path, [*ratings, Rating(2, None, 3.0), Rating(3, -0.0, 1.0)], {"stage": "test"})
    assert read_ratings(path) == [*ratings, Rating(2, None, 3.0), Rating(3, 0.0, 1.0)]
    assert "\n3,0,1\n" in path.read_text()


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("trace,start,end\n0,1,2\n", "starts with the header"),
        ("trace,start_rating,end_rating\n0,1,2\n0,3,4\n", "r.csv:3: trace 0 is rated twice"),
        ("# note\ntrace,start_rating,end_rating\n0,11,2\n", "r.csv:3: start_rating 11 is outside the 0-10 scale"),
        ("trace,start_rating,end_rating\nx,1,2\n", "trace 'x' is not a whole number"),
        ("trace,start_rating,end_rating\n0,1,high\n", "end_rating 'high' is not a number"),
    ],
)
def test_bad_ratings_files_are_refused_with_the_line(tmp_path: Path, text: str, fragment: str) -> None:
    (tmp_path / "r.csv").write_text(text)
    with pytest.raises(ArtefactError, match=re.escape(fragment)):
        read_ratings(tmp_path / "r.csv")


def test_rate_then_learn_with_the_ratings(tmp_path: Path) -> None:
    states = _states(tmp_path)
    ratings = tmp_path / "ratings.csv"
    result = run_cli("rate", states, "--gt", GT, "-o", ratings)
    assert result.code == 0, result.stderr
    assert "2 traces rated" in result.stdout
    assert "1 start above 0 (1)" in result.stdout
    assert artefact_kind(ratings) == "ferlctl.ratings"  # so a rerun may replace it, and nothing else
    (tmp_path / "mine.csv").write_text("trace,start_rating,end_rating\n7,1,2\n")
    assert artefact_kind(tmp_path / "mine.csv") is None
    learned = run_cli(
        "learn-feature", states, "--subspace", "positions", "--epochs", "5", "--ratings", ratings, "-o", tmp_path / "f"
    )
    assert learned.code == 0, learned.stderr
    doc = json.loads((tmp_path / "f" / "feature.json").read_text())
    assert doc["traces"]["labels"] == {"0": [0.0, 1.0], "1": [0.6, 0.8]}
    assert doc["traces"]["tuples"]["total"] == 10 + 6 + 2 * 5
    assert [i["path"] for i in doc["provenance"]["inputs"]] == [str(states), str(ratings)]
    data = StatesData.from_states(read_states(states))
    with pytest.raises(UsageError, match="not in the states") as refused:
        data.with_labels({r.trace: r.labels for r in read_ratings(tmp_path / "mine.csv")})
    assert (refused.value.parameter, refused.value.value) == ("ratings", [7])  # the CLI says --ratings 7: ...
