"""experiments/suggest_study.py, reduced (issue 14): asked-for starts teach laptop better than random candidates."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.slow

REDUCED = ("--gts", "laptop", "--seeds", "0-2", "--total", "5", "--members", "3", "--epochs", "50")
REDUCED += ("--candidates", "500", "--test", "4000", "--arms", "own,weighted,random")


def _study(out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    script = ROOT / "experiments" / "suggest_study.py"
    command = [sys.executable, str(script), "-o", str(out), *REDUCED, *extra]
    env = {"PYTHONPATH": str(ROOT), "HOME": str(Path.home()), "PATH": "/usr/bin:/bin"}
    return subprocess.run(command, capture_output=True, text=True, check=False, cwd=ROOT, env=env)


def test_reduced_study(tmp_path: Path) -> None:
    run = _study(tmp_path)
    assert run.returncode == 0, run.stderr
    document = json.loads((tmp_path / "study.json").read_text())
    laptop = document["summary"]["laptop"]
    assert laptop["seeds"] == 3
    assert laptop["counts"] == [2, 3, 4, 5]
    mean = {arm: {int(n): m for n, (m, _se) in curve.items()} for arm, curve in laptop["arms"].items()}
    assert mean["own"][2] == mean["weighted"][2] == mean["random"][2]  # the same first traces
    # random candidates are nearly all where laptop is 0: rated-0 traces that lift the learned feature off 0
    assert all(mean["weighted"][n] < mean["random"][n] for n in (3, 4, 5)), mean
    assert "data:image/png;base64," in (tmp_path / "study.html").read_text()
    again = _study(tmp_path, "--report-only")  # from the cache, nothing recomputed
    assert again.returncode == 0, again.stderr
    assert json.loads((tmp_path / "study.json").read_text())["summary"] == document["summary"]


def test_an_unknown_subspace_is_refused_before_any_work(tmp_path: Path) -> None:
    run = _study(tmp_path / "out", "--subspace", "ee_nowhere")
    assert run.returncode == 2
    assert "--subspace ee_nowhere: unknown column group(s) ee_nowhere" in run.stderr.splitlines()[-1]
    assert "Traceback" not in run.stderr
    assert not (tmp_path / "out").exists()


def test_members_on_derived_columns_are_scored(tmp_path: Path) -> None:
    """`ee_distances` is computed from the test states, not stored in them (selection may choose it)."""
    run = _study(tmp_path, "--seeds", "0", "--total", "3", "--arms", "own,weighted", "--subspace", "ee_xy+ee_distances")
    assert run.returncode == 0, run.stderr
    laptop = json.loads((tmp_path / "study.json").read_text())["summary"]["laptop"]
    mse = [m for arm in ("own", "weighted") for m, _se in laptop["arms"][arm].values()]
    assert len(mse) == 4
    assert all(0 <= m < laptop["mse_zero"] for m in mse)


def test_per_ground_truth_subspaces_are_checked_and_share_the_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    """`--subspace table=ee_position,laptop=ee_xy`: each ground truth's runs are keyed as if asked alone."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("suggest_study", ROOT / "experiments" / "suggest_study.py")
    assert spec is not None
    assert spec.loader is not None
    study = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "suggest_study", study)  # its dataclasses look their module up
    spec.loader.exec_module(study)
    named = study.Config(subspace="table=ee_position,laptop=ee_xy")
    assert named.subspace_of("laptop") == "ee_xy"
    assert named.subspace_of("proxemics") == "positions"
    assert named.key("laptop", 3, "weighted") == study.Config(subspace="ee_xy").key("laptop", 3, "weighted")
    assert named.key("table", 3, "own") == study.Config(subspace="ee_position").key("table", 3, "own")
    assert named.key("laptop", 3, "own") != study.Config(subspace="ee_position").key("laptop", 3, "own")
    with pytest.raises(ValueError, match="'laptop' is not GROUND_TRUTH=SUBSPACE"):
        study.named_subspaces("table=ee_position,laptop")


@pytest.mark.parametrize(
    ("subspace", "message"),
    [
        ("laptop=ee_nowhere", "--subspace ee_nowhere: unknown column group(s) ee_nowhere"),
        ("table=ee_position", "--subspace names ground truths the study does not run: table"),
    ],
)
def test_a_bad_per_ground_truth_subspace_is_refused(tmp_path: Path, subspace: str, message: str) -> None:
    run = _study(tmp_path / "out", "--subspace", subspace)
    assert run.returncode == 2
    assert message in run.stderr.splitlines()[-1]
    assert not (tmp_path / "out").exists()
