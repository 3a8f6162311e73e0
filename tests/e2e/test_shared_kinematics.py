"""The embedded JACO2 against every recorded frame, and states built from the rosbag2 recordings."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from ferlctl.kinematics.model import RobotModel
from tests.conftest import run_cli, validate_artefact
from tests.kinematics.helpers import FEATURES, recorded


@pytest.mark.parametrize("feature", FEATURES)
def test_embedded_jaco2_reproduces_every_recorded_frame(shared: Path, feature: str) -> None:
    rows = recorded(feature)
    model = RobotModel.load()
    for dtype, bound in ((torch.float64, 1e-9), (torch.float32, 1e-5)):
        rotations, positions = model.frames(torch.as_tensor(rows[:, :7], dtype=dtype))
        assert np.abs(rotations.double().numpy().reshape(-1, 63) - rows[:, 7:70]).max() <= bound
        assert np.abs(positions.double().numpy().reshape(-1, 21) - rows[:, 70:91]).max() <= bound


def test_states_from_rosbag2_match_the_arrays_column_by_column(shared: Path, tmp_path: Path) -> None:
    """Proxemics: the laptop moves between traces, so per-trace objects must reach the states."""
    sidecar = json.loads((shared / "arrays" / "traces_proxemics.json").read_text())
    segs = (shared / "ros2" / "proxemics" / "segments.csv").read_text().splitlines()
    lines = [segs[0] + ",laptop_x,laptop_y,laptop_z"]
    for line, trace in zip(segs[1:], sidecar["traces"], strict=True):
        (run,) = trace["objects"]
        lines.append(line + "," + ",".join(str(v) for v in run["laptop"]))
    (tmp_path / "segs.csv").write_text("\n".join(lines) + "\n")
    traces, states = tmp_path / "t.parquet", tmp_path / "s.parquet"
    scene = Path(__file__).resolve().parents[2] / "examples" / "scenes" / "laptop.yaml"
    assert run_cli("ingest", shared / "ros2" / "proxemics", "--segments", tmp_path / "segs.csv", "-o", traces).code == 0
    result = run_cli("states", traces, "--scene", scene, "-o", states)
    assert result.code == 0, result.stderr
    doc = validate_artefact(states, "states.schema.json")
    assert doc["states"]["layout"]["objects"] == ["human", "laptop"]  # type: ignore[index]
    table = pq.read_table(states).to_pandas()
    expected = recorded("proxemics")
    got = table[doc["states"]["layout"]["columns"]].to_numpy()  # type: ignore[index]
    assert got.shape == expected.shape
    assert np.abs(got - expected).max() <= 1e-9
