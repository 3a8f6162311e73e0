"""URDFs as labs ship them: xacro output with transmissions and gazebo, trees, and broken files refused in one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from ferlctl.errors import KinematicsError
from ferlctl.kinematics.model import RobotModel
from tests.conftest import assert_user_error, run_cli
from tests.kinematics.helpers import TOY_URDF, write_traces

LAB_ARM = Path(__file__).parent / "urdf" / "lab_arm.urdf"
LAB_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_joint"]

#: An arm with a two-finger gripper and a continuous motor screw: three movable ends.
GRIPPER_URDF = """<robot name="gripper_arm">
  <link name="base"/><link name="arm"/><link name="palm"/><link name="screw"/>
  <link name="left_finger"/><link name="right_finger"/><link name="left_tip"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="arm"/><origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="arm"/><child link="palm"/><origin xyz="0.3 0 0" rpy="0 0.4 0"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="screw_joint" type="continuous">
    <parent link="palm"/><child link="screw"/><origin xyz="0 0 0.02"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="left_joint" type="prismatic">
    <parent link="palm"/><child link="left_finger"/><origin xyz="0 0.02 0.05"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="right_joint" type="prismatic">
    <parent link="palm"/><child link="right_finger"/><origin xyz="0 -0.02 0.05"/><axis xyz="0 -1 0"/>
    <mimic joint="left_joint"/>
  </joint>
  <joint name="left_tip_joint" type="fixed">
    <parent link="left_finger"/><child link="left_tip"/><origin xyz="0 0 0.04"/>
  </joint>
</robot>
"""


def load_text(tmp_path: Path, text: str, **ends: str) -> RobotModel:
    path = tmp_path / "robot.urdf"
    path.write_text(text)
    return RobotModel.load(urdf=path, **ends)


def assert_matches_pytorch_kinematics(model: RobotModel) -> None:
    q = torch.rand(33, len(model.joint_names), dtype=torch.float64, generator=torch.Generator().manual_seed(1)) * 3
    chain = model.chain
    chain.to(dtype=torch.float64)
    expected = chain.forward_kinematics_tensor(q)
    names = [chain.idx_to_frame[i] for i in range(chain._num_frames)]
    rotations, positions = model.frames(q, names)
    assert torch.allclose(rotations, expected[..., :3, :3].transpose(0, 1), atol=5e-6)
    assert torch.allclose(positions, expected[..., :3, 3].transpose(0, 1), atol=5e-6)


def test_a_xacro_expanded_urdf_with_transmissions_gazebo_and_materials_loads(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    from pytorch_kinematics.urdf_parser_py.urdf import URDF

    with pytest.raises(Exception, match="geometric"):  # what the parser alone makes of this file
        URDF.from_xml_string(LAB_ARM.read_bytes())
    capfd.readouterr()
    model = RobotModel.load(urdf=LAB_ARM)
    assert capfd.readouterr() == ("", "")  # none of the parser's warnings
    assert model.name == "lab_arm"
    assert model.joint_names == LAB_JOINTS
    assert model.ee_frame == "wrist_link"  # the fixed camera on the base is no candidate
    assert model.notes == [
        f"{LAB_ARM}: kinematics reads links and joints only; left out 2 <material>, 3 <transmission>, 2 <gazebo>"
    ]
    assert_matches_pytorch_kinematics(model)
    assert RobotModel.load().notes == []
    assert load_text(tmp_path, "\ufeff\n" + TOY_URDF).joint_names == ["yaw", "lift", "wrist"]  # a BOM, a blank line


def test_origins_are_exact_and_a_missing_axis_is_the_urdf_default_x(tmp_path: Path) -> None:
    model = RobotModel.load(urdf=LAB_ARM, ee="tool0")
    explicit = load_text(
        tmp_path,
        LAB_ARM.read_text().replace('xyz="0.0 0.0 0.39225"/>', 'xyz="0.0 0.0 0.39225"/><axis xyz="1 0 0"/>', 1),
        ee="tool0",
    )
    q = torch.tensor([[0.1, -0.7, 1.2, 0.9]], dtype=torch.float64)
    rotations, positions = model.frames(q)
    assert torch.equal(rotations, explicit.frames(q)[0])
    assert torch.equal(positions, explicit.frames(q)[1])
    # the wrist turns about its own x axis: the wrist frame's x column does not move with it
    turned = model.frames(torch.tensor([[0.1, -0.7, 1.2, -0.4]], dtype=torch.float64))[0]
    assert torch.allclose(turned[0, 3, :, 0], rotations[0, 3, :, 0], atol=1e-15)
    assert not torch.allclose(turned[0, 3, :, 1], rotations[0, 3, :, 1])
    # the first origin is z = 0.75 + 0.089159 in float64, not a float32 rounding of it
    assert positions[0, 0, 2].item() == 0.75 + 0.089159


def test_a_tree_without_ee_is_refused_listing_its_ends_and_works_with_one(tmp_path: Path) -> None:
    with pytest.raises(KinematicsError) as refused:
        load_text(tmp_path, GRIPPER_URDF)
    assert "branch to 3 ends (screw, left_finger, right_finger)" in str(refused.value)
    assert "the end effector is ambiguous" in str(refused.value)
    assert str(refused.value).endswith("choose one with `ee`")
    left = load_text(tmp_path, GRIPPER_URDF, ee="left_tip")
    assert left.joint_names == ["shoulder", "elbow", "left_joint"]
    assert left.frame_names == ["arm", "palm", "left_finger", "left_tip"]
    assert left.notes == []
    assert_matches_pytorch_kinematics(left)
    right = load_text(tmp_path, GRIPPER_URDF, ee="right_finger", base="arm")
    assert right.joint_names == ["elbow", "right_joint"]
    assert right.notes == [f"{tmp_path / 'robot.urdf'}: mimic joints right_joint are read as independent joint angles"]
    with pytest.raises(KinematicsError, match="base link 'left_finger' is not above end-effector link 'screw'"):
        load_text(tmp_path, GRIPPER_URDF, ee="screw", base="left_finger")
    with pytest.raises(
        KinematicsError, match="no movable joint moves end-effector link 'left_tip' relative to base link 'left_finger'"
    ):
        load_text(tmp_path, GRIPPER_URDF, ee="left_tip", base="left_finger")


def _toy(old: str, new: str) -> str:
    assert old in TOY_URDF
    return TOY_URDF.replace(old, new)


BROKEN = {
    "unknown parent": (
        _toy('<parent link="a"/>', '<parent link="nowhere"/>'),
        "joint 'lift': its parent link 'nowhere' is not declared by a <link>",
    ),
    "no parent": (_toy('<parent link="a"/>', ""), "joint 'lift' has no <parent link=...>"),
    "cycle": (
        _toy('<parent link="base"/><child link="a"/>', '<parent link="c"/><child link="a"/>'),
        "the joints 'yaw', 'lift', 'wrist' form a cycle (a -> b -> c -> a)",
    ),
    "self loop": (
        _toy('<parent link="b"/><child link="c"/>', '<parent link="c"/><child link="c"/>'),
        "the joints 'wrist' form a cycle (c -> c)",
    ),
    "non-numeric origin": (
        _toy('xyz="0.1 0 0"', 'xyz="0.1 ${l} 0"'),
        "joint 'lift': <origin xyz='0.1 ${l} 0'> is not three finite numbers",
    ),
    "two numbers": (_toy('rpy="0.3 0 0"', 'rpy="0.3 0"'), "joint 'lift': <origin rpy='0.3 0'> is not three finite"),
    "nan": (_toy('xyz="0 0 0.3"', 'xyz="0 nan 0.3"'), "joint 'yaw': <origin xyz='0 nan 0.3'> is not three finite"),
    "zero axis": (_toy('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'), "joint 'lift': its <axis> is zero"),
    "floating": (
        _toy('type="prismatic"', 'type="floating"'),
        "joint 'lift' is floating: only revolute, continuous, prismatic and fixed joints are supported",
    ),
    "unknown type": (_toy('type="prismatic"', 'type="slider"'), "joint 'lift' has an unknown type 'slider'"),
    "no type": (_toy(' type="prismatic"', ""), "joint 'lift' has no type"),
    "two parents": (
        _toy('<parent link="b"/><child link="c"/>', '<parent link="b"/><child link="b"/>'),
        "link 'b' is the child of two joints, 'lift' and 'wrist'",
    ),
    "two roots": (_toy('<link name="tool"/>', '<link name="tool"/><link name="stray"/>'), "2 root links (base, stray)"),
    "duplicate link": (
        _toy('<link name="tool"/>', '<link name="tool"/><link name="a"/>'),
        "link 'a' is declared twice",
    ),
    "duplicate joint": (_toy('name="wrist"', 'name="yaw"'), "joint 'yaw' is declared twice"),
    "nameless link": (_toy('<link name="tool"/>', '<link name="tool"/><link/>'), "<link> number 6 has no name"),
    "no links": ('<robot name="empty"><material name="red"/></robot>', "no <link> elements"),
    "no movable joint": (
        '<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="fixed">'
        '<parent link="a"/><child link="b"/></joint></robot>',
        "no movable joint (revolute, continuous or prismatic)",
    ),
    "not a robot": ('<sdf version="1.6"><model name="m"/></sdf>', "the top element is <sdf>, not <robot>"),
    "not XML": ("<robot name='x'><link name='a'/><joint name='j' type='revolute'>", "not well-formed XML (no element"),
    "entities": (
        '<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;">]>'
        '<robot name="&b;"><link name="a"/></robot>',
        "a DOCTYPE declaration (<!DOCTYPE robot>)",
    ),
    "unexpanded xacro": (
        '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:property name="l" value="1"/>'
        '<link name="a"/></robot>',
        "unexpanded xacro (<xacro:property>): expand it with xacro first",
    ),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_a_broken_urdf_is_refused_in_one_line_naming_the_element(
    tmp_path: Path, case: str, capfd: pytest.CaptureFixture[str]
) -> None:
    text, fragment = BROKEN[case]
    with pytest.raises(KinematicsError) as refused:
        load_text(tmp_path, text)
    message = str(refused.value)
    assert message.startswith(f"{tmp_path / 'robot.urdf'}: ")
    assert fragment in message
    assert "\n" not in message
    assert capfd.readouterr() == ("", "")


@pytest.mark.slow
def test_the_cli_loads_a_lab_urdf_with_one_note_and_refuses_a_tree_without_ee(tmp_path: Path) -> None:
    traces, out = tmp_path / "traces.parquet", tmp_path / "states.parquet"
    write_traces(traces, LAB_JOINTS, np.linspace(-1, 1, 12).reshape(3, 4), {"cup": [0.5, 0.0, 0.8]})
    result = run_cli("states", traces, "--urdf", LAB_ARM, "--ee", "tool0", "-o", out)
    assert result.code == 0, result.stderr
    assert result.stderr.splitlines() == [
        f"note: {LAB_ARM}: kinematics reads links and joints only; left out 2 <material>, 3 <transmission>, 2 <gazebo>"
    ]
    assert "tool0.x" in pq.read_table(out).column_names
    tree = tmp_path / "gripper.urdf"
    tree.write_text(GRIPPER_URDF.replace('name="elbow"', "name=\"elbow[@name='pr2']\""))
    write_traces(traces, ["shoulder", "elbow[@name='pr2']", "left_joint"], np.zeros((2, 3)))
    assert_user_error(
        run_cli("states", traces, "--urdf", tree, "-o", out), 1, "(screw, left_finger, right_finger)", "--ee"
    )
    assert_user_error(
        run_cli("states", traces, "--urdf", tree, "--ee", "nowhere", "-o", out), 1, "'nowhere' is not in the URDF"
    )
    broken = tmp_path / "broken.urdf"
    broken.write_text(tree.read_text().replace('<origin xyz="0.3 0 0"', '<origin xyz="0.3 [bold]0[/bold] 0"'))
    assert_user_error(
        run_cli("states", traces, "--urdf", broken, "--ee", "left_finger", "-o", out),
        1,
        "joint \"elbow[@name='pr2']\": <origin xyz='0.3 [bold]0[/bold] 0'> is not three finite numbers",
    )


def test_position_limits_are_read_and_given_configurations_checked(tmp_path: Path) -> None:
    model = load_text(tmp_path, TOY_URDF)
    np.testing.assert_array_equal(model.limits, [[-3.0, 3.0], [0.0, 0.5], [-np.inf, np.inf]])  # wrist: continuous
    model.check_limits(np.array([[2.9, 0.5, 40.0]]), "starts")
    with pytest.raises(KinematicsError, match=r"starts row 1: lift = 0.6 is outside its limits \[0, 0.5\]"):
        model.check_limits(np.array([[0.0, 0.1, 0.0], [0.0, 0.6, 0.0]]), "starts")
    backwards = TOY_URDF.replace('lower="0" upper="0.5"', 'lower="0.5" upper="0"')
    with pytest.raises(KinematicsError, match=r"joint 'lift'.*no range"):
        load_text(tmp_path, backwards)
