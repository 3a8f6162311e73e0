"""Forward kinematics, the raw-state layout, the states stage and the URDF check."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from ferlctl.errors import KinematicsError
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from tests.conftest import assert_user_error, load_arrays, run_cli, validate_artefact

FEATURES = ["betweenobjects", "coffee", "laptop", "proxemics"]

TOY_URDF = """<?xml version="1.0"?>
<robot name="toy">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="tool"/>
  <joint name="yaw" type="revolute">
    <parent link="base"/><child link="a"/><origin xyz="0 0 0.3" rpy="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <joint name="lift" type="prismatic">
    <parent link="a"/><child link="b"/><origin xyz="0.1 0 0" rpy="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <joint name="wrist" type="continuous">
    <parent link="b"/><child link="c"/><origin xyz="0 0.2 0.05" rpy="0.1 -0.4 0.7"/><axis xyz="0.6 0 0.8"/>
  </joint>
  <joint name="mount" type="fixed">
    <parent link="c"/><child link="tool"/><origin xyz="0 0 0.12" rpy="0 1.5707963267948966 0"/>
  </joint>
</robot>
"""


def recorded(feature: str) -> np.ndarray:
    return np.concatenate(load_arrays(f"traces_{feature}"))


@pytest.mark.parametrize("feature", FEATURES)
def test_embedded_jaco2_reproduces_every_recorded_frame(shared: Path, feature: str) -> None:
    rows = recorded(feature)
    model = RobotModel.load()
    for dtype, bound in ((torch.float64, 1e-9), (torch.float32, 1e-5)):
        rotations, positions = model.frames(torch.as_tensor(rows[:, :7], dtype=dtype))
        assert np.abs(rotations.double().numpy().reshape(-1, 63) - rows[:, 7:70]).max() <= bound
        assert np.abs(positions.double().numpy().reshape(-1, 21) - rows[:, 70:91]).max() <= bound


@pytest.mark.parametrize("urdf", ["jaco2", "toy"])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_kernel_equals_pytorch_kinematics(tmp_path: Path, urdf: str, dtype: torch.dtype) -> None:
    if urdf == "toy":
        path = tmp_path / "toy.urdf"
        path.write_text(TOY_URDF)
        model = RobotModel.load(urdf=path)
    else:
        model = RobotModel.load()
    q = torch.rand(257, len(model.joint_names), dtype=torch.float64, generator=torch.Generator().manual_seed(0)) * 6
    chain = model.chain
    chain.to(dtype=torch.float64)
    chain._static_offsets = chain._static_offsets.double()  # pk's own (float32-parsed) origins
    chain.axes = chain.axes.double()
    expected = chain.forward_kinematics_tensor(q)  # (frames, B, 4, 4)
    names = [chain.idx_to_frame[i] for i in range(chain._num_frames)]
    rotations, positions = model.frames(q.to(dtype), names)
    # pk parses origins in float32: agreement is to ~1e-6, not to float64 precision
    assert torch.allclose(rotations.double(), expected[..., :3, :3].transpose(0, 1), atol=5e-6)
    assert torch.allclose(positions.double(), expected[..., :3, 3].transpose(0, 1), atol=5e-6)


def test_toy_robot_frames_and_layout(tmp_path: Path) -> None:
    path = tmp_path / "toy.urdf"
    path.write_text(TOY_URDF)
    model = RobotModel.load(urdf=path)
    assert model.joint_names == ["yaw", "lift", "wrist"]
    assert model.frame_names == ["a", "b", "c"]
    tool = RobotModel.load(urdf=path, ee="tool")
    assert tool.ee_frame == "tool"
    assert tool.frame_names == ["a", "b", "c", "tool"]
    layout = RawStateBuilder(tool, ["cup"]).layout
    assert len(layout.columns) == 3 + 9 * 4 + 3 * 4 + 3
    assert layout.groups["ee_position"] == ["tool.x", "tool.y", "tool.z"]
    # the fixed mount: tool = c * origin, independent of q beyond c
    q = torch.tensor([[0.3, 0.2, -1.0]], dtype=torch.float64)
    rotations, positions = tool.frames(q, ["c", "tool"])
    assert torch.allclose(
        positions[0, 1], positions[0, 0] + rotations[0, 0] @ torch.tensor([0, 0, 0.12], dtype=torch.float64)
    )
    sub = RobotModel.load(urdf=path, base="a", ee="c")
    assert sub.joint_names == ["lift", "wrist"]


def test_raw_state_is_differentiable() -> None:
    model = RobotModel.load()
    builder = RawStateBuilder(model, ["human", "laptop"])
    q = torch.rand(3, 7, dtype=torch.float64, requires_grad=True)
    objects = torch.tensor([[-0.2, -0.5, 0.6], [-0.8, 0.0, 0.0]], dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda x: builder(x, objects), (q,))


def test_jaco2_layout_is_the_recorded_97_columns() -> None:
    layout = RawStateBuilder(RobotModel.load(), ["human", "laptop"]).layout
    columns = layout.columns
    index = {c: i for i, c in enumerate(columns)}
    groups = {k: [index[c] for c in v] for k, v in layout.groups.items()}
    assert len(columns) == 97
    assert groups["angles"] == list(range(7))
    assert groups["rotations"] == list(range(7, 70))
    assert groups["ee_rotation"] == list(range(61, 70))
    assert groups["positions"] == list(range(70, 97))
    assert groups["ee_position"] == list(range(88, 91))
    assert groups["objects"] == list(range(91, 97))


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


def write_traces(path: Path, joints: list[str], q: np.ndarray, objects: dict[str, list[float]] | None = None) -> None:
    table = pa.table(
        {
            "trace": pa.array(np.zeros(len(q), np.int32)),
            "step": pa.array(np.arange(len(q), dtype=np.int32)),
            **{j: pa.array(q[:, i]) for i, j in enumerate(joints)},
        }
    )
    meta = {
        b"ferlctl.dataset": json.dumps({"joints": joints, "objects": list(objects or {})}).encode(),
        b"ferlctl.traces": json.dumps([{"trace": 0, "objects": objects or {}}]).encode(),
    }
    pq.write_table(table.replace_schema_metadata(meta), path)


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
    assert_user_error(run_cli("states", tmp_path / "inf.parquet", "--urdf", toy, "-o", out), 1, "non-finite")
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
    meta[b"ferlctl.dataset"] = json.dumps({"joints": ["yaw", "lift", "wrist"], "objects": ["human"]}).encode()
    pq.write_table(table.replace_schema_metadata(meta), lacking)
    assert_user_error(run_cli("states", lacking, "--urdf", toy, "-o", out), 1, "no position for human", "--scene")
    assert not out.exists()
    assert_user_error(run_cli("states", tmp_path / "missing.parquet", "-o", out), 1, "no such traces file")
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
