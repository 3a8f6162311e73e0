"""Evaluate end to end on simulated table traces: the numbers, the page's content, the page in a browser, bad input."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from ferlctl.artefacts import validate
from ferlctl.evaluate.maps import MapScene, scene_objects
from ferlctl.evaluate.metrics import best_constant
from ferlctl.evaluate.pages.numbers import mean_se, number
from ferlctl.kinematics.states import read_states
from tests.conftest import assert_user_error, run_cli

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="module")
def losing_run(table_run: tuple[Path, list[Path], Path], tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The table features judged against the laptop ground truth: zero almost everywhere, so predicting 0 wins."""
    _, features, testset = table_run
    report = tmp_path_factory.mktemp("losing") / "report"
    result = run_cli("evaluate", *features, "--gt", "laptop", "--testset", testset, "-o", report)
    assert result.code == 0, result.stderr
    return report, result.stderr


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
    validate(report, "report", "report.json")  # the writer and its schema agree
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
    assert page.count("<img") == 4  # projection, all members, curve, losses (the 3-D view is a canvas)
    assert 'id="no-curve"' not in page


def _median_path(doc: dict[str, Any], traces: int) -> str:
    members = sorted((f["metrics"]["all"]["mse"], f["path"]) for f in doc["features"] if f["traces"] == traces)
    return str(members[(len(members) - 1) // 2][1])


def test_page_shows_the_median_member_and_says_so(table_run: tuple[Path, list[Path], Path]) -> None:
    doc = json.loads((table_run[0] / "report.json").read_text())
    page = (table_run[0] / "report.html").read_text()
    median = _median_path(doc, 10)
    best = min(doc["features"], key=lambda f: f["metrics"]["all"]["mse"])["path"]
    assert best != median  # three members: showing the median is not showing the best
    assert f"10 traces: <code>{median}</code>" in page
    assert page.count("median, shown in the figures") == 1
    assert "lowest MSE" not in page


def test_one_trace_count_and_an_above_table_test_set_are_explained(table_run: tuple[Path, list[Path], Path]) -> None:
    page = (table_run[0] / "report.html").read_text()
    assert 'id="no-curve"' in page
    assert "every feature here was trained on 10 traces" in page
    assert "MSE_norm, EE above table" not in page  # the test set is above the table: the column would repeat
    assert "so no separate above-table scores" in page
    assert 'id="constant-warning"' not in page  # the table features beat both constants by far
    for heading in ("Summary per number of traces", "Provenance", "Compared with the paper's figures"):
        assert heading in page
    doc = json.loads((table_run[0] / "report.json").read_text())
    for source in doc["provenance"]["inputs"]:
        assert source["sha256"] in page  # hashes readable outside the raw JSON block too
    assert page.count(doc["provenance"]["inputs"][0]["sha256"]) >= 2


@pytest.mark.parametrize("gt", ["laptop", "table", "proxemics", "coffee"])
def test_maps_cover_every_test_state_and_the_scene_objects(table_run: tuple[Path, list[Path], Path], gt: str) -> None:
    testset = read_states(table_run[2])
    scene = MapScene.of(gt, testset)
    x0, x1, y0, y1 = scene.extent
    assert (scene.points >= [x0, y0]).all()
    assert (scene.points <= [x1, y1]).all()
    if gt == "coffee":
        assert scene.plane.position_axes is None  # an orientation plane: no objects to place
        return
    axes = scene.plane.position_axes
    assert axes == (("y", "z") if gt == "table" else ("x", "y"))
    for name, xyz in scene_objects(testset).items():
        u, v = (xyz["xyz".index(a)] for a in axes)
        assert x0 < u < x1, name
        assert y0 < v < y1, name
    if gt == "laptop":
        assert x0 < -0.8  # the laptop sits at the edge of the arm's reach


def test_constant_predictor_warning_when_a_feature_loses(losing_run: tuple[Path, str]) -> None:
    report, stderr = losing_run
    doc = json.loads((report / "report.json").read_text())
    group = doc["groups"]["10"]["all"]
    name, bar = best_constant(group["mse_zero"]["mean"], group["mse_mean"]["mean"])
    assert group["mse"]["mean"] > bar
    page = (report / "report.html").read_text()
    assert 'id="constant-warning"' in page
    assert f"10 traces: the learned feature is worse than a constant. Mean MSE {mean_se(group['mse'])}" in page
    assert f"{number(bar)} for {name}" in page
    assert f"worse than {name} ({number(bar)})" in page  # beside the number in the summary table
    said = " ".join(stderr.split())
    assert "warning: 10 traces: the learned feature is worse than a constant" in said
    assert f"Mean MSE {mean_se(group['mse'])}" in said  # significant digits, as on the page


def test_terminal_table_fits_80_columns_with_both_constants(
    table_run: tuple[Path, list[Path], Path], tmp_path: Path
) -> None:
    _, features, testset = table_run
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "ferlctl",
            "evaluate",
            *features,
            "--gt",
            "table",
            "--testset",
            testset,
            "-o",
            tmp_path / "r",
        ],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "COLUMNS": "80"},
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert max(len(line) for line in lines) <= 80
    row = next(line for line in lines if line.startswith("│") and "±" in line)
    cells = [c.strip() for c in row.strip("│").split("│")]
    assert len(cells) == 6  # traces, n, MSE, MSE_norm, const 0, const mean; no above-table column here
    mse = json.loads((tmp_path / "r" / "report.json").read_text())["groups"][cells[0]]["all"]["mse"]
    assert cells[2] == f"{number(mse['mean'])}±{number(mse['sem'])}"  # significant digits, never 0.0000
    assert "const mean" in proc.stdout


def _browse(page: Path, profile: Path, shot: Path) -> str:
    """The page's DOM after its scripts ran in a 1400 px wide window, and a screenshot of it."""
    flags = [*CHROMIUM_FLAGS, f"--user-data-dir={profile}"]
    dom = subprocess.run(
        ["chromium", *flags, "--window-size=1400,3000", "--dump-dom", page.as_uri()],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    subprocess.run(
        ["chromium", *flags, "--window-size=1400,3000", f"--screenshot={shot}", page.as_uri()],
        capture_output=True,
        timeout=120,
        check=False,
    )
    return dom.stdout


def _attribute(tag: str, name: str) -> str:
    found = re.search(f'{name}="([^"]*)"', tag)
    assert found, (name, tag)
    return found.group(1)


@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium is not installed")
@pytest.mark.parametrize("which", ["table", "losing"])
def test_report_renders_in_a_headless_browser(
    table_run: tuple[Path, list[Path], Path], losing_run: tuple[Path, str], tmp_path: Path, which: str
) -> None:
    page = (table_run[0] if which == "table" else losing_run[0]) / "report.html"
    text = page.read_text()
    assert not re.findall(r'(?:src|href)="(?!data:)', text)  # nothing to fetch: every figure is embedded
    assert "Content-Security-Policy" in text  # and the page forbids fetching anything else
    dom = _browse(page, tmp_path / "profile", tmp_path / "report.png")
    body = next(line for line in dom.splitlines() if "<body" in line)
    expected = int(_attribute(body, "data-figures-expected"))
    assert expected >= 3
    assert _attribute(body, "data-figures-loaded") == str(expected)
    assert _attribute(body, "data-errors") == "0"
    assert _attribute(body, "data-blocked") == "0"  # no request the policy had to stop
    assert _attribute(body, "data-wide-tables") == ""  # no table scrolls sideways at 1400 px
    assert int(_attribute(body, "data-view3d-points")) > 1000  # the 3-D view drew the test states
    assert (tmp_path / "report.png").stat().st_size > 100_000  # a page with figures, not a blank one
    assert ('id="constant-warning"' in dom) == (which == "losing")


def test_evaluate_bad_input(table_run: tuple[Path, list[Path], Path], tmp_path: Path) -> None:
    _, features, testset = table_run
    assert_user_error(
        run_cli("evaluate", features[0], "--gt", "elbow", "--testset", testset, "-o", tmp_path / "r"),
        2,
        "unknown ground truth",
    )
    assert_user_error(
        run_cli("evaluate", tmp_path / "nothing", "--gt", "table", "--testset", testset, "-o", tmp_path / "r"),
        2,  # a missing input is a usage error in every command
        "no such feature",
    )
    bare = tmp_path / "bare.parquet"
    assert run_cli("testset", "-n", "50", "-o", bare).code == 0  # no scene: no object columns
    read = json.loads((features[0] / "feature.json").read_text())["subspace"]["columns"][0]
    lacking = tmp_path / "lacking.parquet"
    pq.write_table(pq.read_table(bare).drop_columns([read]), lacking)
    assert_user_error(
        run_cli("evaluate", features[0], "--gt", "table", "--testset", lacking, "-o", tmp_path / "r"),
        1,
        f"test set without column(s) {read}",
    )
    assert_user_error(
        run_cli("evaluate", features[0], "--gt", "laptop", "--testset", bare, "-o", tmp_path / "r"),
        2,
        "no object 'laptop'",
    )
    assert not (tmp_path / "r").exists()
