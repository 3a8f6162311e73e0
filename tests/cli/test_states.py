"""ferlctl states and kinematics check as a user runs them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from ferlctl.errors import KinematicsError
from ferlctl.kinematics.model import RobotModel
from tests.conftest import assert_user_error, run_cli
from tests.kinematics.helpers import TOY_URDF, write_traces


@pytest.mark.slow
def test_bad_inputs_give_one_line_errors(tmp_path: Path) -> None:
    toy = tmp_path / "toy.urdf"
    toy.write_text(TOY_URDF)
    out = tmp_path / "s.parquet"
    good = np.zeros((3, 3))
    write_traces(tmp_path / "wrong.parquet", ["yaw", "lift", "elbow"], good)
    assert_user_error(run_cli("states", tmp_path / "wrong.parquet", "--urdf", toy, "-o", out), 1, "elbow", "wrist")
    write_traces(tmp_path / "short.parquet", ["yaw", "lift"], good[:, :2])
    assert_user_error(run_cli("states", tmp_path / "short.parquet", "--urdf", toy, "-o", out), 1, "missing wrist")
    bad = good.copy()
    bad[1, 2] = np.inf
    write_traces(tmp_path / "inf.parquet", ["yaw", "lift", "wrist"], bad)
    assert_user_error(
        run_cli("states", tmp_path / "inf.parquet", "--urdf", toy, "-o", out),
        1,
        "inf.parquet",
        "column wrist: expected finite numbers",
    )
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'>")
    write_traces(tmp_path / "ok.parquet", ["yaw", "lift", "wrist"], good)
    assert_user_error(
        run_cli("states", tmp_path / "ok.parquet", "--urdf", tmp_path / "broken.urdf", "-o", out), 1, "malformed URDF"
    )
    assert_user_error(
        run_cli("states", tmp_path / "ok.parquet", "--urdf", toy, "--ee", "gripper", "-o", out), 1, "gripper"
    )
    write_traces(tmp_path / "cup.parquet", ["yaw", "lift", "wrist"], good, {"cup": [0.1, 0.2, 0.3]})
    scene = tmp_path / "scene.yaml"
    scene.write_text("objects:\n  laptop: [0, 0, 0]\n")
    result = run_cli("states", tmp_path / "cup.parquet", "--urdf", toy, "--scene", scene, "-o", out)
    assert result.code == 0, result.stderr  # the trace's own cup plus the scene's laptop
    assert pq.read_table(out).column_names[-6:] == ["laptop.x", "laptop.y", "laptop.z", "cup.x", "cup.y", "cup.z"]
    out.unlink()
    lacking = tmp_path / "lacking.parquet"
    write_traces(lacking, ["yaw", "lift", "wrist"], good)
    table = pq.read_table(lacking)
    meta = dict(table.schema.metadata)
    meta[b"ferlctl.dataset"] = json.dumps({**json.loads(meta[b"ferlctl.dataset"]), "objects": ["human"]}).encode()
    pq.write_table(table.replace_schema_metadata(meta), lacking)
    assert_user_error(run_cli("states", lacking, "--urdf", toy, "-o", out), 1, "no position for human", "--scene")
    assert not out.exists()
    assert_user_error(run_cli("states", tmp_path / "missing.parquet", "-o", out), 2, "no such traces file")
    with pytest.raises(KinematicsError, match="expected joint angles"):
        RobotModel.load().frames(torch.zeros(2, 6))


def test_kinematics_check_reports_per_frame_errors(shared: Path, tmp_path: Path) -> None:
    result = run_cli("kinematics", "check", "--against", shared / "arrays" / "traces_laptop.npz", "--tolerance", "1e-5")
    assert result.code == 0, result.stderr
    assert "j2s7s300_link_7" in result.stdout
    # a miscalibrated model: link 3's offset 1 mm off shows up from frame 3 on
    urdf = (Path(__file__).resolve().parents[2] / "ferlctl" / "kinematics" / "robots" / "j2s7s300.urdf").read_text()
    off = tmp_path / "off.urdf"
    off.write_text(urdf.replace('xyz="0 -0.205 0"', 'xyz="0 -0.206 0"'))
    bad = run_cli(
        "kinematics",
        "check",
        "--urdf",
        off,
        "--against",
        shared / "arrays" / "traces_laptop.npz",
        "--tolerance",
        "1e-5",
    )
    assert bad.code == 1
    lines = {line.split()[1]: line for line in bad.stdout.splitlines() if "j2s7s300_link_" in line}
    assert "0.00e+00" in lines["j2s7s300_link_2"] or "e-1" in lines["j2s7s300_link_2"]
    assert "1.00e-03" in lines["j2s7s300_link_3"]
