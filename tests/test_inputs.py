"""Files a user hands over: scenes and URDFs that are unsafe or absurd are refused in one line, at once."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ferlctl.errors import KinematicsError, UsageError
from ferlctl.inputs import MAX_YAML_DEPTH, load_yaml, read_user_text
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from ferlctl.kinematics.urdf import MAX_DEPTH
from ferlctl.scene import MAX_OBJECTS, load_scene
from tests.conftest import assert_user_error, run_cli


def _write(tmp_path: Path, text: str, name: str = "scene.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("objects:\n  laptop: [0, 0, 0]\n  laptop: [1, 1, 1]\n", "the key 'laptop' appears twice (line 3)"),
        ("a: &x [1, 2]\nb: *x\n", "YAML aliases (*x) are not accepted"),
        ("a: " + "[" * (MAX_YAML_DEPTH + 1) + "]" * (MAX_YAML_DEPTH + 1) + "\n", "nested more than"),
        ("objects:\n  laptop: [0, 0\n", "not valid YAML"),
    ],
)
def test_yaml_traps_are_refused_naming_the_file(text: str, message: str) -> None:
    with pytest.raises(UsageError, match=r"^scene\.yaml: ") as error:
        load_yaml(text, "scene.yaml")
    assert message in str(error.value)


def test_an_alias_bomb_is_refused_before_anything_is_built() -> None:
    bomb = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{chr(98 + k)}: &{chr(98 + k)} [{', '.join(['*' + chr(97 + k)] * 9)}]\n" for k in range(8)
    )
    with pytest.raises(UsageError, match="aliases"):
        load_yaml(bomb, "bomb.yaml")


def test_nesting_within_the_limit_reads() -> None:
    assert load_yaml("objects:\n  laptop: [0.5, 0, 0]\n", "s") == {"objects": {"laptop": [0.5, 0, 0]}}


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("objects:\n  laptop: [true, 0, 0]\n", "non-numeric coordinate"),
        ("objects:\n  '': [0, 0, 0]\n", "object name '' must be a word"),
        ("objects:\n  7: [0, 0, 0]\n", "object name 7 must be a word"),
        ("objects:\n  'a b': [0, 0, 0]\n", "must be a word"),
        ("objects:\n  laptop: [0, 0, 0]\nper_trace:\n  laptop: {x: [false, 1]}\n", "needs [low, high]"),
    ],
)
def test_scene_values_that_cannot_be_objects_are_refused(tmp_path: Path, body: str, message: str) -> None:
    with pytest.raises(UsageError) as error:
        load_scene(_write(tmp_path, body))
    assert message in str(error.value)
    assert str(error.value).startswith(str(tmp_path / "scene.yaml"))


def test_too_many_objects_are_refused(tmp_path: Path) -> None:
    body = "objects:\n" + "".join(f"  o{k}: [0, 0, 0]\n" for k in range(MAX_OBJECTS + 1))
    with pytest.raises(UsageError, match=f"{MAX_OBJECTS + 1} objects, more than"):
        load_scene(_write(tmp_path, body))


def test_a_huge_scene_file_is_refused_by_its_size(tmp_path: Path) -> None:
    path = tmp_path / "huge.yaml"
    with path.open("w") as handle:
        handle.write("objects:\n")
        for k in range(100_000):
            handle.write(f"  o{k}: [0, 0, 0]\n")
    with pytest.raises(UsageError, match="bytes, larger than any scene file"):
        load_scene(path)


@pytest.mark.parametrize(
    ("data", "encoding"),
    [("objects:\n  café: [0, 0, 0]\n".encode("latin-1"), "latin-1"), ("objects: {}\n".encode("utf-16"), "utf-16")],
)
def test_text_in_another_encoding_is_refused(tmp_path: Path, data: bytes, encoding: str) -> None:
    path = tmp_path / f"{encoding}.yaml"
    path.write_bytes(data)
    with pytest.raises(UsageError, match="not UTF-8 text"):
        load_scene(path)


def test_special_files_and_folders_are_refused_without_reading(tmp_path: Path) -> None:
    fifo = tmp_path / "scene.fifo"
    os.mkfifo(fifo)  # opening it would block: it must be refused from its stat alone
    for path, message in [
        (Path("/dev/zero"), "not a regular file"),
        (fifo, "not a regular file"),
        (tmp_path, "is a folder, not a scene file"),
    ]:
        with pytest.raises(UsageError, match=message):
            load_scene(path)
    with pytest.raises(KinematicsError, match="not a regular file"):
        RobotModel.load(urdf=Path("/dev/urandom"))
    with pytest.raises(KinematicsError, match="is a folder, not a URDF file"):
        RobotModel.load(urdf=tmp_path)
    with pytest.raises(UsageError, match="no such URDF file"):
        RobotModel.load(urdf=tmp_path / "missing.urdf")


def test_the_cli_refuses_a_device_as_the_scene_in_one_line(tmp_path: Path) -> None:
    result = run_cli("testset", "--scene", "/dev/zero", "-o", tmp_path / "test.parquet")
    assert_user_error(result, result.code or 1, "/dev/zero", "not a regular file")
    assert not (tmp_path / "test.parquet").exists()


def _chain_urdf(links: int) -> str:
    parts = ['<robot name="snake">', *(f'<link name="l{k}"/>' for k in range(links))]
    parts += [
        f'<joint name="j{k}" type="revolute"><parent link="l{k}"/><child link="l{k + 1}"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1"/></joint>'
        for k in range(links - 1)
    ]
    return "\n".join([*parts, "</robot>"])


@pytest.mark.parametrize("links", [2_000, 20_000])
def test_an_absurdly_deep_chain_is_refused_in_one_line(links: int) -> None:
    with pytest.raises(KinematicsError, match=f"more than {MAX_DEPTH} joints deep"):
        RobotModel(_chain_urdf(links), "snake.urdf")


def test_a_long_chain_within_the_limit_still_builds() -> None:
    model = RobotModel(_chain_urdf(MAX_DEPTH // 4), "snake.urdf")
    assert len(model.joint_names) == MAX_DEPTH // 4 - 1


def test_an_object_named_like_a_robot_frame_is_refused() -> None:
    model = RobotModel.load()
    with pytest.raises(KinematicsError, match="has the name of a frame"):
        RawStateBuilder(model, ["laptop", model.frame_names[2]])
    assert RawStateBuilder(model, ["laptop"]).layout.objects == ("laptop",)


def test_user_text_reads_whole_small_files(tmp_path: Path) -> None:
    path = _write(tmp_path, "héllo\n", "note.txt")
    assert read_user_text(path, "note") == "héllo\n"
    with pytest.raises(UsageError, match="larger than any note"):
        read_user_text(path, "note", limit=3)
