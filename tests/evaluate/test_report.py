"""Evaluate end to end on simulated table traces: the numbers, the curve, the page in a browser, bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.conftest import assert_user_error, run_cli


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
        2,  # a missing input is a usage error in every command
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
