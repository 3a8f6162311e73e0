"""Artefacts are input too: every reader validates what it reads against the schema of its kind.

Each damage is made the way a hand-editor would (the footer digest recomputed, so the schema alone must
catch it); the refusal is one line naming the file and the field. A few run through the CLI end to end,
the rest through the readers the commands call (the same code, without a process each)."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
from safetensors.torch import load_file, save_file

from ferlctl.artefacts import _DIGEST_KEY, _footer_digest, provenance, read_json, read_table, sha256_path
from ferlctl.errors import ArtefactError
from ferlctl.features.store import load_feature
from ferlctl.features.suggest import read_starts
from ferlctl.kinematics.states import read_states
from ferlctl.planning.pairs import Pairs, read_pairs, write_pairs
from ferlctl.reward.terms import make_reward, make_term, read_reward, write_reward
from tests.conftest import assert_user_error, run_cli

JOINT = "j2s7s300_joint_1"


def rewrite(
    source: Path, target: Path, meta: Callable[[dict[str, Any]], None] | None = None, table: Any = None
) -> None:
    """Copy a ferlctl Parquet artefact with its ``ferlctl.*`` metadata (decoded) or its table changed; the
    digest is recomputed, as a hand-editor who knows the format would."""
    original = pq.read_table(source)
    entries = {k.decode()[8:]: json.loads(v) for k, v in original.schema.metadata.items() if k != _DIGEST_KEY}
    if meta is not None:
        meta(entries)
    encoded = {
        f"ferlctl.{k}".encode(): v if isinstance(v, bytes) else json.dumps(v).encode() for k, v in entries.items()
    }
    encoded[_DIGEST_KEY] = json.dumps(_footer_digest(encoded)).encode()
    changed = table(original) if table is not None else original
    pq.write_table(changed.replace_schema_metadata(encoded), target)


def raw(value: bytes) -> Callable[[dict[str, Any]], None]:
    def put(entries: dict[str, Any]) -> None:
        entries["dataset"] = value

    return put


def setting(path: str, value: object) -> Callable[[dict[str, Any]], None]:
    """Set a field given as ``key.key...`` (``-`` removes it)."""

    def put(document: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        for key in parents:
            document = document[int(key)] if isinstance(document, list) else document[key]
        if value == "-":
            del document[last]
        else:
            document[last] = value

    return put


def column(name: str, make: Callable[[pa.Table], pa.Array] | None) -> Callable[[pa.Table], pa.Table]:
    """Replace (or with None drop) one column."""

    def change(table: pa.Table) -> pa.Table:
        index = table.column_names.index(name)
        return table.remove_column(index) if make is None else table.set_column(index, name, make(table))

    return change


def with_value(value: float | None) -> Callable[[pa.Table], pa.Array]:
    return lambda t: pa.array([value, *t.column(JOINT).to_pylist()[1:]], pa.float64())


TRACES_DAMAGE = {
    "not JSON": ({"meta": raw(b"{not json")}, "metadata dataset: not a valid traces"),
    "null": ({"meta": raw(b"null")}, "dataset: expected a JSON object, got null"),
    "a list": ({"meta": raw(b"[1, 2]")}, "dataset: expected a JSON object, got a list"),
    "binary": ({"meta": raw(b"\xff\xfe\x00")}, "not a valid traces"),
    "deep": ({"meta": raw(b"[" * 100_000 + b"]" * 100_000)}, "nested deeper than 64 levels"),
    "NaN": (
        {"meta": setting("dataset.trim_threshold_rad", float("nan"))},
        "dataset.trim_threshold_rad: expected a finite",
    ),
    "key removed": ({"meta": setting("dataset.joints", "-")}, "dataset.joints: missing"),
    "retyped": (
        {"meta": setting("dataset.trace_count", 2.7)},
        "dataset.trace_count: expected an integer >= 1, got 2.7",
    ),
    "version": ({"meta": setting("dataset.schema_version", 999)}, "dataset.schema_version: expected 1, got 999"),
    "entry removed": ({"meta": setting("traces", "-")}, "traces: missing"),
    "column dropped": ({"table": column("trace", None)}, "columns.trace: missing"),
    "joint as text": (
        {"table": column(JOINT, lambda t: t.column(JOINT).cast(pa.string()))},
        f'columns.{JOINT}: expected "double"',
    ),
    "joint as bool": (
        {"table": column(JOINT, lambda t: t.column(JOINT).cast(pa.bool_()))},
        f'columns.{JOINT}: expected "double"',
    ),
    "joint as list": (
        {"table": column(JOINT, lambda t: pa.array([[v] for v in t.column(JOINT).to_pylist()]))},
        f'columns.{JOINT}: expected "double"',
    ),
    "NaN joint": (
        {"table": column(JOINT, with_value(float("nan")))},
        f"column {JOINT}: expected finite numbers, got nan",
    ),
    "inf joint": (
        {"table": column(JOINT, with_value(float("inf")))},
        f"column {JOINT}: expected finite numbers, got inf",
    ),
    "null joint": ({"table": column(JOINT, with_value(None))}, f"column {JOINT} has missing values"),
}


@pytest.mark.parametrize("damage", list(TRACES_DAMAGE))
def test_damaged_traces_metadata_and_columns_are_refused_by_field(
    chain: dict[str, Path], tmp_path: Path, damage: str
) -> None:
    change, expected = TRACES_DAMAGE[damage]
    damaged = tmp_path / "t.parquet"
    rewrite(chain["traces"], damaged, **change)  # type: ignore[arg-type]
    with pytest.raises(ArtefactError) as refused:
        read_table(damaged, "traces", "traces")
    assert str(refused.value).startswith(f"{damaged}: ")
    assert "\n" not in str(refused.value)
    assert expected in str(refused.value)


def test_states_and_demonstrations_readers_refuse_damage_through_the_cli(
    chain: dict[str, Path], tmp_path: Path
) -> None:
    traces, states = tmp_path / "t.parquet", tmp_path / "s.parquet"
    rewrite(chain["traces"], traces, meta=raw(b"null"))
    assert_user_error(run_cli("states", traces, "-o", states), 1, f"{traces}: dataset: expected a JSON object")
    assert not states.exists()
    demos = tmp_path / "demos.parquet"
    rewrite(chain["traces"], demos, setting("dataset.kind", "demos"), column(JOINT, with_value(float("nan"))))
    result = run_cli("learn-reward", demos, "--feature", "table", "-o", tmp_path / "r.json")
    assert_user_error(result, 1, f"{demos}: column {JOINT}: expected finite numbers")
    assert not (tmp_path / "r.json").exists()


STATES_DAMAGE = {
    "layout key removed": (setting("states.layout.joints", "-"), "states.layout.joints: missing"),
    "layout columns changed": (setting("states.layout.columns", ["x"]), "states.layout.columns: expected the columns"),
    "robot retyped": (setting("states.robot.urdf_sha256", ["a"]), "states.robot.urdf_sha256: expected a string"),
    "dtype": (setting("states.dtype", "int8"), 'states.dtype: expected one of "float64", "float32", got "int8"'),
    "traces removed": (setting("traces", "-"), "traces: missing"),
    "state count": (setting("dataset.state_count", 3), "dataset.state_count: expected 79 (the rows), got 3"),
    "provenance null": (setting("provenance", None), "provenance: expected a JSON object, got null"),
}


@pytest.mark.parametrize("damage", list(STATES_DAMAGE))
def test_damaged_states_are_refused_by_field(chain: dict[str, Path], tmp_path: Path, damage: str) -> None:
    change, expected = STATES_DAMAGE[damage]
    damaged = tmp_path / "s.parquet"
    rewrite(chain["states"], damaged, change)
    with pytest.raises(ArtefactError, match="^" + str(damaged)) as refused:
        read_states(damaged)
    assert expected in str(refused.value)


def test_starts_read_only_artefacts_that_hold_starts(chain: dict[str, Path], tmp_path: Path) -> None:
    joints = [f"j2s7s300_joint_{j}" for j in range(1, 8)]
    assert read_starts(chain["states"], joints).q.shape == (79, 7)  # states (and traces) give their rows
    damaged = tmp_path / "s.parquet"
    rewrite(
        chain["states"], damaged, table=column(JOINT, lambda t: pa.array([[v] for v in t.column(JOINT).to_pylist()]))
    )
    with pytest.raises(ArtefactError, match=f'columns.{JOINT}: expected one of "double", "float"'):
        read_starts(damaged, joints)
    foreign = tmp_path / "plain.parquet"
    pq.write_table(pa.table({JOINT: [0.0]}), foreign)
    with pytest.raises(ArtefactError, match="not a ferlctl starts"):
        read_starts(foreign, joints)


@pytest.fixture(scope="module")
def feature(chain: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("feature") / "f"
    shutil.copytree(chain["ensemble"] / "seed-0", folder)
    return folder


def damaged_feature(feature: Path, tmp_path: Path, change: Callable[[dict[str, Any]], None]) -> Path:
    copy = tmp_path / "f"
    shutil.copytree(feature, copy)
    document = json.loads((copy / "feature.json").read_text())
    change(document)
    (copy / "feature.json").write_text(json.dumps(document))
    return copy


FEATURE_DAMAGE = {
    "layers 2.7": (
        setting("architecture.layers", 2.7),
        "architecture.layers: expected an integer >= 1 and <= 64, got 2.7",
    ),
    "min == max": (setting("normaliser.max", 0.5), "normaliser.max: expected a number > normaliser.min"),
    "version": (setting("schema_version", 999), "schema_version: expected 1, got 999"),
    "subspace removed": (setting("subspace", "-"), "subspace: missing"),
    "columns empty": (setting("subspace.columns", []), "subspace.columns: expected at least 1 item(s)"),
    "columns numbers": (setting("subspace.columns", [1, 2]), "subspace.columns[0]: expected a string, got 1"),
    "loss curve removed": (setting("loss_curve", "-"), "loss_curve: missing"),
    "inputs": (setting("architecture.inputs", 3), "architecture.inputs: expected 27 (the subspace's columns), got 3"),
}


@pytest.mark.parametrize("damage", list(FEATURE_DAMAGE))
def test_damaged_feature_json_is_refused_by_field(feature: Path, tmp_path: Path, damage: str) -> None:
    change, expected = FEATURE_DAMAGE[damage]

    def both(document: dict[str, Any]) -> None:
        setting("normaliser.min", 0.5)(document)
        change(document)

    folder = damaged_feature(feature, tmp_path, both if damage == "min == max" else change)
    with pytest.raises(ArtefactError, match="^" + str(folder / "feature.json")) as refused:
        load_feature(folder)
    assert expected in str(refused.value), str(refused.value)


def test_feature_json_that_is_no_json_file_is_one_line(feature: Path, tmp_path: Path) -> None:
    folder = tmp_path / "f"
    shutil.copytree(feature, folder)
    document = json.loads((folder / "feature.json").read_text())
    setting("normaliser.min", float("nan"))(document)
    (folder / "feature.json").write_text(json.dumps(document))  # NaN, as Python's json writes it
    with pytest.raises(ArtefactError, match=r"normaliser.min: expected a finite number, got NaN"):
        load_feature(folder)
    (folder / "feature.json").write_text("[" * 5000 + "]" * 5000)
    with pytest.raises(ArtefactError, match="nested deeper than 64 levels"):
        load_feature(folder)
    (folder / "feature.json").unlink()
    (folder / "feature.json").mkdir()
    with pytest.raises(ArtefactError, match=r"a folder, not a feature\.json"):
        read_json(folder / "feature.json", "feature.json", "feature")


def damaged_weights(feature: Path, tmp_path: Path, change: Callable[[dict[str, torch.Tensor]], None]) -> Path:
    """The feature with its weights changed and their SHA-256 in feature.json recomputed."""
    copy = tmp_path / "f"
    shutil.copytree(feature, copy)
    tensors = load_file(str(copy / "weights.safetensors"))
    change(tensors)
    save_file(tensors, str(copy / "weights.safetensors"))
    document = json.loads((copy / "feature.json").read_text())
    document["weights_sha256"] = sha256_path(copy / "weights.safetensors")
    (copy / "feature.json").write_text(json.dumps(document))
    return copy


def test_weights_of_another_dtype_or_not_finite_are_refused(
    chain: dict[str, Path], feature: Path, tmp_path: Path
) -> None:
    def int8(tensors: dict[str, torch.Tensor]) -> None:
        tensors["layer0.bias"] = tensors["layer0.bias"].to(torch.int8)

    folder = damaged_weights(feature, tmp_path / "a", int8)
    with pytest.raises(ArtefactError, match="tensor 1: expected float32 or float64 weights, got int8"):
        load_feature(folder)

    def nan(tensors: dict[str, torch.Tensor]) -> None:
        tensors["layer1.weight"][0, 0] = float("nan")

    folder = damaged_weights(feature, tmp_path / "b", nan)
    result = run_cli("apply", folder, chain["states"], "-o", tmp_path / "v.parquet")
    assert_user_error(result, 1, f"{folder / 'weights.safetensors'}: tensor 2: expected finite weights")
    assert not (tmp_path / "v.parquet").exists()

    def double(tensors: dict[str, torch.Tensor]) -> None:
        for name, tensor in tensors.items():
            tensors[name] = tensor.double()

    folder = damaged_weights(feature, tmp_path / "c", double)  # another writer's float64: read, computed in float32
    assert {p.dtype for p in load_feature(folder).module.parameters()} <= {torch.float32}


def test_pairs_and_rewards_are_read_through_their_schemas(tmp_path: Path) -> None:
    pairs = tmp_path / "pairs.parquet"
    write_pairs(pairs, Pairs(np.zeros((2, 1)), np.ones((2, 1)), ["j"], np.ones(2)), provenance("pairs", [], {}))
    damaged = tmp_path / "p.parquet"
    rewrite(pairs, damaged, setting("pairs.count", 5))
    with pytest.raises(ArtefactError, match=r"pairs\.count: expected 2 \(the rows\), got 5"):
        read_pairs(damaged)
    rewrite(pairs, damaged, table=column("distance", lambda t: pa.array(np.full(t.num_rows, np.inf))))
    with pytest.raises(ArtefactError, match="column distance: expected finite numbers, got inf"):
        read_pairs(damaged)
    reward = tmp_path / "reward.json"
    write_reward(reward, make_reward([make_term("table", 1.0)]))
    document = json.loads(reward.read_text())
    for field, value, expected in (
        ("schema_version", "1", 'schema_version: expected 1, got "1"'),
        ("cost", None, "cost: expected a string, got null"),
    ):
        (tmp_path / "r.json").write_text(json.dumps({**document, field: value}))
        with pytest.raises(ArtefactError, match=expected):
            read_reward(tmp_path / "r.json")
    document["terms"][0] = {"name": "x", "kind": "feature", "weight": 1, "range": 1, "path": "/x" * 5000}
    (tmp_path / "r.json").write_text(json.dumps(document))
    result = run_cli("reward", "show", tmp_path / "r.json")
    assert_user_error(result, 1, "terms[0].path: expected at most 4096 character(s)")
    assert len(result.stderr) < 400  # the path is cut, not printed whole


def test_the_writers_output_satisfies_the_schemas(chain: dict[str, Path]) -> None:
    """Writer and schema cannot drift: the chain's artefacts, as written, pass their readers' validation."""
    read_table(chain["traces"], "traces", "traces")
    read_table(chain["states"], "states", "states")
    read_table(chain["states"], "states", "testset")
    for member in sorted(chain["ensemble"].glob("seed-*")):
        read_json(member / "feature.json", "feature.json", "feature")


def test_a_reward_term_validates_the_folder_it_names(feature: Path, tmp_path: Path) -> None:
    folder = damaged_feature(feature, tmp_path, setting("architecture", None))
    with pytest.raises(ArtefactError, match="architecture: expected a JSON object, got null"):
        make_term(str(folder), 1.0)


def test_weights_of_another_shape_are_refused(feature: Path, tmp_path: Path) -> None:
    def extra_axis(tensors: dict[str, torch.Tensor]) -> None:
        tensors["layer2.bias"] = tensors["layer2.bias"].reshape(1, 1, -1)

    folder = damaged_weights(feature, tmp_path, extra_axis)
    with pytest.raises(ArtefactError, match=r"do not match the architecture in feature\.json \(layer 2\)"):
        load_feature(folder)


def test_demonstrations_without_a_joint_column_are_refused(chain: dict[str, Path], tmp_path: Path) -> None:
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.reward.demos import read_demos

    demos = tmp_path / "demos.parquet"
    rewrite(chain["traces"], demos, setting("dataset.kind", "demos"), column(JOINT, None))
    with pytest.raises(ArtefactError, match=f"demonstrations without column\\(s\\) {JOINT}"):
        read_demos(demos, RobotModel.load())
