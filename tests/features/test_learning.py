"""FERL feature learning: tuples, loss, gradients, optimiser, determinism, selection, artefacts, quality."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from ferlctl.features import LearnOptions, StatesData, TrainConfig, learn_features, load_feature, write_features
from ferlctl.features.network import Architecture, forward_raw, init_member
from ferlctl.features.trainer import (
    MemberData,
    epoch_batches,
    ferl_loss,
    stacked_gradients,
    train_ensemble,
)
from ferlctl.features.tuples import TraceSpec, build_tuples
from ferlctl.kinematics.states import read_states
from tests.conftest import assert_user_error, run_cli

ROOT = Path(__file__).resolve().parents[2]


def specs_of(lengths: list[int]) -> list[TraceSpec]:
    starts = np.cumsum([0, *lengths[:-1]])
    return [TraceSpec(np.arange(s, s + n)) for s, n in zip(starts, lengths, strict=True)]


@pytest.mark.parametrize("lengths", [[5], [3, 4], [10, 2, 7, 4]])
def test_tuple_count_is_the_papers(lengths: list[int]) -> None:
    tuples = build_tuples(specs_of(lengths), "decreasing", repeat=1, weight=1.0)
    n_traces = len(lengths)
    expected = sum(math.comb(n, 2) for n in lengths) + 2 * math.comb(n_traces, 2)  # states = n_i + 1
    assert len(tuples) == expected
    augmented = build_tuples(specs_of(lengths), "decreasing")
    assert augmented.equivalence == 5 * 2 * math.comb(n_traces, 2)
    assert np.all(augmented.weight[augmented.monotonic :] == 10.0)
    assert np.all(augmented.y[augmented.monotonic :] == 0.5)


def test_tuple_labels_follow_the_teaching_direction() -> None:
    for order, y in (("decreasing", 1.0), ("increasing", 0.0)):
        tuples = build_tuples(specs_of([4]), order)
        assert np.all(tuples.y == y)
        assert np.all(tuples.a < tuples.b)  # (s_i, s_j) with i < j


def test_loss_is_equation_3() -> None:
    """ferl_loss equals -sum y log P + (1-y) log(1-P) with P = e^phi / (e^phi + e^phi'), per tuple."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(9, 4))
    tuples = build_tuples(specs_of([4, 5]), "decreasing", repeat=1, weight=1.0)
    params = init_member(Architecture(4, 2, 8), 3, torch.float64)
    phi = forward_raw(params, torch.as_tensor(x)).numpy()
    p = np.exp(phi[tuples.a]) / (np.exp(phi[tuples.a]) + np.exp(phi[tuples.b]))
    direct = -(tuples.y * np.log(p) + (1 - tuples.y) * np.log(1 - p)).sum() / len(tuples)
    assert ferl_loss(x, params, tuples, np.arange(9)) == pytest.approx(direct, rel=1e-10)


def test_hand_written_gradients_equal_autograd() -> None:
    arch = Architecture(5, 3, 7)
    gen = torch.Generator().manual_seed(1)
    x = torch.randn(2, 8, 5, generator=gen, dtype=torch.float64)
    y, w = torch.rand(2, 4, generator=gen, dtype=torch.float64), torch.rand(2, 4, generator=gen, dtype=torch.float64)
    ba, bb = torch.rand(2, 4, generator=gen, dtype=torch.float64), torch.rand(2, 4, generator=gen, dtype=torch.float64)
    members = [init_member(arch, e, torch.float64) for e in range(2)]
    params = [torch.stack([m[i] for m in members]) for i in range(len(members[0]))]
    grads = [torch.zeros_like(p) for p in params]
    stacked_gradients(params, grads, x, y, w, ba, bb)
    for e in range(2):
        leaf = [p.clone().requires_grad_(True) for p in members[e]]
        f = forward_raw(leaf, x[e])
        delta = (f[:4] - ba[e]) - (f[4:] - bb[e])
        (torch.nn.functional.binary_cross_entropy_with_logits(delta, y[e], weight=w[e], reduction="sum")).backward()
        for got, want in zip(grads, leaf, strict=True):
            assert torch.allclose(got[e], want.grad, atol=1e-12)


def test_trainer_equals_torch_adam_with_autograd() -> None:
    """Two epochs of the trainer = nn-free autograd + torch.optim.Adam on the same shuffled batches."""
    rng = np.random.default_rng(4)
    x = rng.normal(size=(12, 3)).astype(np.float32)
    tuples = build_tuples(specs_of([5, 4, 3]), "increasing")
    config = TrainConfig(layers=2, units=8, epochs=2, batch=7)
    trained = train_ensemble(x, [MemberData(11, tuples, np.arange(12))], config)[0]
    params = [p.clone().requires_grad_(True) for p in init_member(Architecture(3, 2, 8), 11)]
    optimiser = torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay)
    shuffles = np.random.default_rng(11)
    states = torch.as_tensor(x)
    torch.set_flush_denormal(True)
    try:
        for _ in range(config.epochs):
            batches = epoch_batches([MemberData(11, tuples, np.arange(12))], [shuffles], config.batch)
            for idx, y, w, on in zip(
                batches["idx"][0], batches["y"][0], batches["w"][0], batches["active"][0], strict=True
            ):
                assert on
                f = forward_raw(params, states[idx])
                delta = f[: config.batch] - f[config.batch :]
                loss = torch.nn.functional.binary_cross_entropy_with_logits(delta, y, weight=w, reduction="sum")
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
    finally:
        torch.set_flush_denormal(False)
    for got, want in zip(trained.params, params, strict=True):
        assert torch.allclose(got, want.detach(), atol=2e-6)


def test_same_seed_same_weights_and_ensemble_members_equal_solo_runs() -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(size=(40, 6)).astype(np.float32)
    big = build_tuples(specs_of([10, 10, 10, 10]), "increasing")
    small = build_tuples(specs_of([10, 10]), "increasing")
    config = TrainConfig(epochs=3, units=16)
    solo = train_ensemble(x, [MemberData(5, small, np.arange(20))], config)[0]
    again = train_ensemble(x, [MemberData(5, small, np.arange(20))], config)[0]
    mixed = train_ensemble(x, [MemberData(1, big, np.arange(40)), MemberData(5, small, np.arange(20))], config)
    for a, b, c in zip(solo.params, again.params, mixed[1].params, strict=True):
        assert torch.equal(a, b)
        assert torch.equal(a, c)
    assert solo.losses == mixed[1].losses


def line_states(tmp_path: Path, traces: list[np.ndarray], labels: list[tuple[float | None, float | None]]) -> Path:
    """A states artefact over a 1-D 'positions' group (x, y, z of one frame) where phi = x."""
    rows, ids, steps = [], [], []
    for k, xs in enumerate(traces):
        rows.append(np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)]))
        ids += [k] * len(xs)
        steps += list(range(len(xs)))
    x = np.concatenate(rows)
    layout = {
        "joints": [],
        "frames": ["ee"],
        "objects": [],
        "ee_frame": "ee",
        "columns": [
            "ee.r00",
            "ee.r01",
            "ee.r02",
            "ee.r10",
            "ee.r11",
            "ee.r12",
            "ee.r20",
            "ee.r21",
            "ee.r22",
            "ee.x",
            "ee.y",
            "ee.z",
        ],
    }
    layout["groups"] = {
        "angles": [],
        "rotations": layout["columns"][:9],
        "ee_rotation": layout["columns"][:9],
        "positions": layout["columns"][9:],
        "ee_position": layout["columns"][9:],
        "objects": [],
    }
    cols = {"trace": pa.array(np.array(ids, np.int32)), "step": pa.array(np.array(steps, np.int32))}
    eye = np.tile(np.eye(3).reshape(1, 9), (len(x), 1))
    for i, c in enumerate(layout["columns"]):
        cols[c] = pa.array(eye[:, i] if i < 9 else x[:, i - 9])
    meta = {
        b"ferlctl.states": json.dumps({"layout": layout, "robot": None}).encode(),
        b"ferlctl.dataset": json.dumps({"order": "increasing"}).encode(),
        b"ferlctl.traces": json.dumps(
            [{"trace": k, "start_label": s, "end_label": e} for k, (s, e) in enumerate(labels)]
        ).encode(),
    }
    path = tmp_path / "line.parquet"
    pq.write_table(pa.table(cols).replace_schema_metadata(meta), path)
    return path


def phi_at(feature_dir: Path, value: float) -> float:
    feature = load_feature(feature_dir)
    with torch.no_grad():
        return float(feature.module(torch.tensor([[value, 0.0, 0.0]])))


def test_end_labels_enter_as_bonus(tmp_path: Path) -> None:
    """A trace that stops half-way and says so (end label 0.5) ends near 0.5, not at the others' 1."""
    full = [np.linspace(0, 1, 12) + 0.01 * k for k in range(4)]
    half = np.linspace(0.02, 0.5, 7)
    out = {}
    for name, label in (("plain", None), ("labelled", 0.5)):
        states = line_states(tmp_path, [*full, half], [(None, None)] * 4 + [(None, label)])
        result = run_cli("learn-feature", states, "--subspace", "positions", "--epochs", "60", "-o", tmp_path / name)
        assert result.code == 0, result.stderr
        out[name] = phi_at(tmp_path / name, 0.5)
    assert out["labelled"] < out["plain"] - 0.15
    assert abs(out["labelled"] - 0.5) < 0.2


def test_a_single_trace_trains_and_selection_refuses_it(tmp_path: Path) -> None:
    states = line_states(tmp_path, [np.linspace(0, 1, 15)], [(None, None)])
    result = run_cli("learn-feature", states, "--subspace", "positions", "-o", tmp_path / "one")
    assert result.code == 0, result.stderr
    assert phi_at(tmp_path / "one", 0.9) > phi_at(tmp_path / "one", 0.1)
    refused = run_cli("learn-feature", states, "-o", tmp_path / "auto")
    assert_user_error(refused, 1, "needs at least two traces", "--subspace")
    assert not (tmp_path / "auto").exists()


def test_bad_inputs(tmp_path: Path) -> None:
    states = line_states(tmp_path, [np.linspace(0, 1, 6), np.linspace(0, 1, 6)], [(None, None), (None, None)])
    assert_user_error(run_cli("learn-feature", states, "--subspace", "elbows", "-o", tmp_path / "f"), 1, "elbows")
    assert_user_error(run_cli("learn-feature", states, "--traces", "9", "-o", tmp_path / "f"), 2, "--traces 9")
    table = pq.read_table(states)
    bad = table.set_column(table.column_names.index("ee.x"), "ee.x", pa.array(np.r_[np.nan, np.zeros(11)]))
    pq.write_table(bad.replace_schema_metadata(table.schema.metadata), tmp_path / "nan.parquet")
    assert_user_error(run_cli("learn-feature", tmp_path / "nan.parquet", "-o", tmp_path / "f"), 1, "non-finite")
    labelled = line_states(tmp_path, [np.linspace(0, 1, 6), np.linspace(0, 1, 6)], [(1.5, None), (None, None)])
    assert_user_error(run_cli("learn-feature", labelled, "-o", tmp_path / "f"), 1, "outside [0, 1]")
    short = line_states(tmp_path, [np.linspace(0, 1, 6), np.array([0.3])], [(None, None), (None, None)])
    assert_user_error(run_cli("learn-feature", short, "-o", tmp_path / "f"), 1, "single state")
    no_cols = table.drop_columns(["ee.y"]).replace_schema_metadata(table.schema.metadata)
    pq.write_table(no_cols, tmp_path / "cols.parquet")
    assert_user_error(run_cli("learn-feature", tmp_path / "cols.parquet", "-o", tmp_path / "f"), 1, "ee.y")
    assert not (tmp_path / "f").exists()


@pytest.fixture(scope="module")
def coffee_states(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from tests.conftest import SHARED

    if not (SHARED / "ros2").is_dir():
        pytest.skip("../shared/data/ferl is not present")
    tmp = tmp_path_factory.mktemp("coffee")
    assert (
        run_cli(
            "ingest",
            SHARED / "ros2" / "coffee",
            "--scene",
            ROOT / "examples/scenes/laptop.yaml",
            "-o",
            tmp / "t.parquet",
        ).code
        == 0
    )
    assert run_cli("states", tmp / "t.parquet", "-o", tmp / "s.parquet").code == 0
    return tmp / "s.parquet"


def test_select_subspace_then_reuse_and_artefacts(coffee_states: Path, tmp_path: Path) -> None:
    sub = tmp_path / "sub.json"
    result = run_cli("select-subspace", coffee_states, "--traces", "8", "--seeds", "0-1", "-o", sub)
    assert result.code == 0, result.stderr
    doc = json.loads(sub.read_text())
    assert doc["choice"]["groups"] == ["ee_rotation"]  # coffee lives in the EE orientation
    assert {s["seed"] for s in doc["per_seed"]} == {0, 1}
    assert all(set(s["held_out_loss"]) == {"positions", "ee_rotation"} for s in doc["per_seed"])
    assert doc["selection_folds"] == 2
    assert all(s["folds"] == 2 for s in doc["per_seed"])
    single = tmp_path / "single.json"
    assert run_cli("select-subspace", coffee_states, "--traces", "8", "--selection-folds", "1", "-o", single).code == 0
    paper = json.loads(single.read_text())
    assert paper["per_seed"][0]["folds"] == 1
    # the first fold is the paper's split: the same halves in both documents
    assert paper["per_seed"][0]["train_traces"] == doc["per_seed"][0]["train_traces"]
    assert paper["per_seed"][0]["held_out_loss"] != doc["per_seed"][0]["held_out_loss"]
    feature = tmp_path / "feat"
    learned = run_cli(
        "learn-feature",
        coffee_states,
        "--subspace-from",
        sub,
        "--traces",
        "3",
        "--epochs",
        "5",
        "--seeds",
        "2,3",
        "-o",
        feature,
    )
    assert learned.code == 0, learned.stderr
    for seed in (2, 3):
        document = json.loads((feature / f"seed-{seed}" / "feature.json").read_text())
        assert document["subspace"]["mode"] == "from-file"
        assert len(document["subspace"]["columns"]) == 9
        assert len(document["loss_curve"]) == 5
        assert len(document["traces"]["ids"]) == 3
        assert document["training"]["threads"] == 1
        assert document["provenance"]["inputs"][0]["sha256"]
    shown = run_cli("show", feature / "seed-2")
    assert shown.code == 0
    assert "ee_rotation" in shown.stdout
    values = tmp_path / "v.parquet"
    applied = run_cli("apply", feature / "seed-2", coffee_states, "-o", values)
    assert applied.code == 0, applied.stderr
    v = pq.read_table(values).column("value").to_numpy()
    assert v.min() >= 0.0
    assert v.max() <= 1.0
    # the module is differentiable: the gradient flows back to the raw state
    loaded = load_feature(feature / "seed-2")
    x = torch.rand(4, 9, requires_grad=True)
    loaded.module(x).sum().backward()
    assert x.grad is not None
    assert torch.any(x.grad != 0)


def test_same_command_same_weights(coffee_states: Path, tmp_path: Path) -> None:
    for name in ("a", "b"):
        assert (
            run_cli(
                "learn-feature",
                coffee_states,
                "--subspace",
                "ee_rotation",
                "--traces",
                "4",
                "--epochs",
                "4",
                "--seeds",
                "7",
                "-o",
                tmp_path / name,
            ).code
            == 0
        )
    assert (tmp_path / "a" / "weights.safetensors").read_bytes() == (
        tmp_path / "b" / "weights.safetensors"
    ).read_bytes()


def quality(states: Path, gt: str, subspace: str | None, seeds: tuple[int, ...]) -> float:
    """Mean MSE_norm (unclipped, like the authors' evaluation) on 10,000 uniform test states."""
    from ferlctl.evaluate.metrics import score_feature
    from ferlctl.evaluate.testset import make_testset
    from ferlctl.groundtruth import evaluate_gt
    from ferlctl.kinematics.model import RobotModel

    data = StatesData.from_states(read_states(states))
    objects = {n: tuple(v) for n, v in data.meta["traces"][0]["objects"].items()}
    test_x, layout = make_testset(RobotModel.load(), objects, 10_000, seed=0)
    truth = evaluate_gt(gt, torch.as_tensor(test_x), layout)
    above = torch.as_tensor(test_x[:, layout.columns.index(f"{layout.ee_frame}.z")] > 0)
    options = LearnOptions(subspace=[subspace] if subspace else None, traces=10, seeds=seeds)
    scores = []
    for feature in learn_features(data, options):
        path = states.parent / f"q-{gt}-{feature.member.seed}"
        write_features(path, [feature], data, options, 1, {"ferlctl_version": "test"})
        loaded = load_feature(path)
        idx = [layout.columns.index(c) for c in loaded.columns]
        scores.append(
            score_feature(loaded, torch.as_tensor(test_x[:, idx]), truth, above, clip=False)["all"]["mse_norm"]
        )
    return float(np.mean(scores))


def test_quality_matches_the_authors_on_real_traces(coffee_states: Path) -> None:
    """Authors' code at 10 traces, 3 seeds: coffee 0.052 (laptop 0.006 checked in the bench)."""
    assert quality(coffee_states, "coffee", None, (0, 1, 2)) < 0.08
