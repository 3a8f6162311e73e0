"""Ground truths: the paper's definitions on the shared arrays, and users' own."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from ferlctl.groundtruth import BUILTIN, evaluate_gt
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from tests.conftest import load_arrays
from tests.evaluate.helpers import reference


@pytest.mark.parametrize("name", list(BUILTIN))
def test_ground_truth_matches_the_definitions_on_the_shared_arrays(shared: Path, name: str) -> None:
    source = "betweenobjects" if name == "between_objects" else "laptop"
    rows = np.concatenate(load_arrays(f"traces_{source}"))
    objects = ["object1", "object2"] if source == "betweenobjects" else ["human", "laptop"]
    layout = RawStateBuilder(RobotModel.load(), objects).layout
    got = BUILTIN[name](torch.as_tensor(rows), layout).numpy()
    assert np.allclose(got, reference(name, rows), atol=1e-12)
    normalised = evaluate_gt(name, torch.as_tensor(rows), layout).numpy()
    assert normalised.max() == pytest.approx(1.0 if got.max() > 0 else 0.0)  # human: never near it here


def test_users_register_their_own_ground_truth(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ferlctl.errors import UsageError
    from ferlctl.groundtruth import admit_typed, resolve

    (tmp_path / "lab_features.py").write_text(
        "def shelf(states, layout):\n    return (states[:, layout.columns.index(layout.ee_frame + '.z')] - 0.4).abs()\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    layout = RawStateBuilder(RobotModel.load(), []).layout
    states = RawStateBuilder(RobotModel.load(), [])(torch.zeros(3, 7, dtype=torch.float64))
    with pytest.raises(UsageError, match="names code to import"):  # nobody typed it yet
        evaluate_gt("lab_features:shelf", states, layout)
    values = evaluate_gt(admit_typed("lab_features:shelf"), states, layout)
    assert torch.allclose(values, torch.ones(3, dtype=torch.float64))
    with pytest.raises(UsageError, match="cannot import"):
        resolve(admit_typed("lab_features:nope"))


def test_any_group_of_positions_holding_the_feature_s_axes_is_its_subspace() -> None:
    from ferlctl.groundtruth import in_subspace

    assert in_subspace("ee_position", "laptop")
    assert in_subspace("ee_relative:laptop+relative:human", "proxemics")
    assert in_subspace("ee_xy", "between_objects")
    assert not in_subspace("ee_z", "laptop")  # the height alone lacks the plane
    assert in_subspace("ee_z", "table")
    assert not in_subspace("ee_xy", "table")
    assert in_subspace("ee_xy+ee_z", "table")
    assert not in_subspace("ee_rotation", "laptop")
    assert not in_subspace("positions+ee_rotation", "laptop")
    assert in_subspace("ee_rotation", "coffee")
    assert not in_subspace("ee_position", "coffee")
    assert in_subspace("ee_position", "positions")  # a subspace name in place of a ground truth: any axes
