"""Ground truth, test sets, the simulated teacher, evaluate and its report (in a real browser)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from ferlctl.groundtruth import BUILTIN, evaluate_gt
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from tests.conftest import assert_user_error, load_arrays, run_cli

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "examples" / "scenes" / "laptop.yaml"


def reference(name: str, rows: np.ndarray) -> np.ndarray:
    """The appendix definitions written out directly on the recorded 97-D layout."""
    ee_xy, ee_z = rows[:, 88:90], rows[:, 90]
    o1, o2 = rows[:, 91:93], rows[:, 94:96]  # human, laptop (object1, object2 for between objects)
    if name == "table":
        return ee_z
    if name == "coffee":
        return 1 - rows[:, 7 + 54 + 6]  # R_ee[2, 0]
    if name == "laptop":
        return np.maximum(0, 0.3 - np.linalg.norm(ee_xy - o2, axis=1))
    if name == "human":
        return np.maximum(0, 0.3 - np.linalg.norm(ee_xy - o1, axis=1))
    if name == "proxemics":
        d = ee_xy - o1
        return np.maximum(0, 0.3 - np.hypot(d[:, 0], d[:, 1] / 3))
    d_obj = np.minimum(np.linalg.norm(ee_xy - o1, axis=1), np.linalg.norm(ee_xy - o2, axis=1)) - 0.2
    values = np.empty(len(rows))
    for i, (p, a, b) in enumerate(zip(ee_xy, o1, o2, strict=True)):
        t = np.dot(p - a, b - a) / np.dot(b - a, b - a)
        u, v = b - a, p - a
        perpendicular = abs(u[0] * v[1] - u[1] * v[0]) / np.linalg.norm(u)
        d_between = 0.5 * (perpendicular - 0.2) if 0 <= t <= 1 else 0.0
        values[i] = max(0.0, -min(d_obj[i], d_between))
    return values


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


def test_testset_is_seeded_uniform_and_can_stay_above_the_table(tmp_path: Path) -> None:
    a, b, up = tmp_path / "a.parquet", tmp_path / "b.parquet", tmp_path / "up.parquet"
    for path, extra in ((a, []), (b, []), (up, ["--above-table"])):
        assert run_cli("testset", "--scene", SCENE, "-n", "500", "--seed", "3", *extra, "-o", path).code == 0
    ta, tb = pq.read_table(a).to_pandas(), pq.read_table(b).to_pandas()
    assert ta.equals(tb)
    angles = ta[[f"j2s7s300_joint_{i}" for i in range(1, 8)]].to_numpy()
    assert angles.min() >= 0
    assert angles.max() < 2 * np.pi
    assert (ta["j2s7s300_link_7.z"] < 0).any()
    assert len(pq.read_table(up)) == 500
    assert (pq.read_table(up).column("j2s7s300_link_7.z").to_numpy() > 0).all()
    assert (ta["laptop.x"] == -0.8).all()


@pytest.mark.parametrize("fmt", ["ros1", "ros2", "mcap"])
def test_simulated_teacher_writes_recordings_ingest_reads(tmp_path: Path, fmt: str) -> None:
    out = tmp_path / ("sim.bag" if fmt == "ros1" else "sim" if fmt == "ros2" else "sim.mcap")
    result = run_cli(
        "simulate", "traces", "--gt", "laptop", "--scene", SCENE, "-n", "4", "--format", fmt, "--seed", "5", "-o", out
    )
    assert result.code == 0, result.stderr
    traces = tmp_path / "t.parquet"
    ingested = run_cli("ingest", out, "--scene", SCENE, "-o", traces)
    assert ingested.code == 0, ingested.stderr
    meta = json.loads(pq.read_table(traces).schema.metadata[b"ferlctl.dataset"])
    assert meta["order"] == "decreasing"
    assert meta["order_source"] == "annotations"
    assert meta["trace_count"] == 4
    states = tmp_path / "s.parquet"
    assert run_cli("states", traces, "-o", states).code == 0
    table = pq.read_table(states).to_pandas()
    layout = RawStateBuilder(RobotModel.load(), ["human", "laptop"]).layout
    for _, trace in table.groupby("trace"):
        value = BUILTIN["laptop"](torch.tensor(trace[layout.columns].to_numpy()), layout).numpy()
        assert value[0] > 0.7 * 0.3  # starts where the feature is high (bump height 0.3)
        assert value[-1] < 0.05 * 0.3  # ends near 0
        assert np.mean(np.diff(value) <= 1e-9) > 0.8  # mostly monotonic, with a few human slips


def test_simulation_is_deterministic(tmp_path: Path) -> None:
    for name in ("a.mcap", "b.mcap"):
        assert (
            run_cli("simulate", "traces", "--gt", "coffee", "-n", "3", "--seed", "2", "-o", tmp_path / name).code == 0
        )
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()
    from mcap.reader import make_reader

    with (tmp_path / "a.mcap").open("rb") as handle:
        (record,) = [m for m in make_reader(handle).iter_metadata() if m.name == "ferlctl"]
    assert record.metadata["ground_truth"] == "coffee"
    assert record.metadata["seed"] == "2"


def pipeline(tmp: Path, gt: str, teacher_seed: int, learn: list[str]) -> Path:
    sim, traces, states, feature = (
        tmp / f"{teacher_seed}.mcap",
        tmp / f"{teacher_seed}.t",
        tmp / f"{teacher_seed}.s",
        tmp / f"f{teacher_seed}",
    )
    assert (
        run_cli("simulate", "traces", "--gt", gt, "--scene", SCENE, "-n", "10", "--seed", teacher_seed, "-o", sim).code
        == 0
    )
    assert run_cli("ingest", sim, "-o", traces).code == 0
    assert run_cli("states", traces, "-o", states).code == 0
    result = run_cli("learn-feature", states, *learn, "--seeds", teacher_seed, "-o", feature)
    assert result.code == 0, result.stderr
    return feature


@pytest.fixture(scope="module")
def table_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path], Path]:
    tmp = tmp_path_factory.mktemp("table")
    testset = tmp / "test.parquet"
    assert run_cli("testset", "--scene", SCENE, "--above-table", "-n", "10000", "-o", testset).code == 0
    features = [pipeline(tmp, "table", seed, []) for seed in (0, 1, 2)]
    report = tmp / "report"
    result = run_cli("evaluate", *features, "--gt", "table", "--testset", testset, "-o", report)
    assert result.code == 0, result.stderr
    assert "report.html" in result.stdout
    return report, features, testset


def test_table_learned_from_simulated_traces_reaches_mse_norm_below_005(
    table_run: tuple[Path, list[Path], Path],
) -> None:
    report = json.loads((table_run[0] / "report.json").read_text())
    group = report["groups"]["10"]["all"]
    assert group["mse_norm"]["n"] == 3
    assert group["mse_norm"]["mean"] < 0.05
    assert group["mse"]["mean"] < group["mse_zero"]["mean"] / 10  # far better than predicting 0
    assert group["mse"]["mean"] < group["mse_mean"]["mean"] / 4  # and than predicting the mean


def test_report_json_has_every_number(table_run: tuple[Path, list[Path], Path]) -> None:
    report_dir, features, _ = table_run
    report = json.loads((report_dir / "report.json").read_text())
    assert report["clip"] is True
    assert report["ground_truth"] == "table"
    assert {Path(f["path"]).name for f in report["features"]} == {p.name for p in features}
    for feature in report["features"]:
        for subset in ("all", "above_table"):
            metrics = feature["metrics"][subset]
            assert set(metrics) >= {"mse", "mse_norm", "mse_random", "mse_zero", "mse_mean", "states"}
            assert metrics["mse_norm"] == pytest.approx(metrics["mse"] / metrics["mse_random"])
    assert len(report["provenance"]["inputs"]) == 1 + len(features)


def test_mse_norm_vs_traces_curve_with_several_groups(table_run: tuple[Path, list[Path], Path], tmp_path: Path) -> None:
    _, features, testset = table_run
    states = Path(json.loads((features[0] / "feature.json").read_text())["provenance"]["inputs"][0]["path"])
    few = tmp_path / "few"
    assert (
        run_cli("learn-feature", states, "--traces", "2", "--seeds", "0-1", "--subspace", "positions", "-o", few).code
        == 0
    )
    report = tmp_path / "r"
    result = run_cli(
        "evaluate",
        *features,
        few / "seed-0",
        few / "seed-1",
        "--gt",
        "table",
        "--testset",
        testset,
        "--no-clip",
        "-o",
        report,
    )
    assert result.code == 0, result.stderr
    doc = json.loads((report / "report.json").read_text())
    assert set(doc["groups"]) == {"2", "10"}
    assert doc["clip"] is False
    assert doc["groups"]["2"]["all"]["mse_norm"]["n"] == 2
    page = (report / "report.html").read_text()
    assert page.count("<img") == 4  # projection, 3-D view, curve, losses


@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium is not installed")
def test_report_renders_in_a_headless_browser(table_run: tuple[Path, list[Path], Path], tmp_path: Path) -> None:
    page = table_run[0] / "report.html"
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
    ]
    dom = subprocess.run(
        ["chromium", *flags, "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120, check=False
    )
    body = next(line for line in dom.stdout.splitlines() if "<body" in line)
    expected = int(body.split('data-figures-expected="')[1].split('"')[0])
    assert expected >= 3
    assert f'data-figures-loaded="{expected}"' in body
    assert 'data-errors="0"' in body
    shot = tmp_path / "report.png"
    subprocess.run(
        ["chromium", *flags, "--window-size=1200,2000", f"--screenshot={shot}", page.as_uri()],
        capture_output=True,
        timeout=120,
        check=False,
    )
    assert shot.stat().st_size > 50_000  # a page with figures, not a blank one


def test_evaluate_bad_input(table_run: tuple[Path, list[Path], Path], tmp_path: Path) -> None:
    _, features, testset = table_run
    assert_user_error(
        run_cli("evaluate", features[0], "--gt", "elbow", "--testset", testset, "-o", tmp_path / "r"),
        2,
        "unknown ground truth",
    )
    assert_user_error(
        run_cli("evaluate", tmp_path / "nothing", "--gt", "table", "--testset", testset, "-o", tmp_path / "r"),
        1,
        "no such feature",
    )
    bare = tmp_path / "bare.parquet"
    assert run_cli("testset", "-n", "50", "-o", bare).code == 0  # no scene: no object columns
    assert_user_error(
        run_cli("evaluate", features[0], "--gt", "table", "--testset", bare, "-o", tmp_path / "r"),
        1,
        "lacks the feature's column",
    )
    assert_user_error(
        run_cli("evaluate", features[0], "--gt", "laptop", "--testset", bare, "-o", tmp_path / "r"),
        2,
        "no object 'laptop'",
    )
    assert not (tmp_path / "r").exists()


def test_users_register_their_own_ground_truth(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ferlctl.errors import UsageError
    from ferlctl.groundtruth import resolve

    (tmp_path / "lab_features.py").write_text(
        "def shelf(states, layout):\n    return (states[:, layout.columns.index(layout.ee_frame + '.z')] - 0.4).abs()\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    layout = RawStateBuilder(RobotModel.load(), []).layout
    states = RawStateBuilder(RobotModel.load(), [])(torch.zeros(3, 7, dtype=torch.float64))
    values = evaluate_gt("lab_features:shelf", states, layout)
    assert torch.allclose(values, torch.ones(3, dtype=torch.float64))
    with pytest.raises(UsageError, match="cannot import"):
        resolve("lab_features:nope")
