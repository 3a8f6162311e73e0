"""Sizes that cannot fit are refused before anything is allocated, with the size they would need; files a user
hands over (segments, ratings) that are devices, FIFOs, folders, too large or not UTF-8 are one line, at once."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ferlctl.cli.display import MAX_ROWS
from ferlctl.recordings.segment import MAX_SEGMENTS
from ferlctl.recordings.writers import Session, write_mcap
from tests.conftest import assert_user_error, run_cli

LEARN = ("--subspace", "positions", "--epochs", "1")
#: Peak memory of a refused run: the interpreter, typer and the command's imports (torch), never the data.
MAX_REFUSED_RSS_KB = 1_500_000


def _peak_rss_kb(*args: object) -> tuple[int, str, int]:
    """(exit code, stderr, peak RSS in kB) of one ferlctl run, measured by a parent that runs nothing else."""
    measure = (
        "import resource, subprocess, sys\n"
        "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
        "sys.stdout.write(f'{p.returncode} {resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}\\n' + p.stderr)\n"
    )
    run = [sys.executable, "-c", measure, sys.executable, "-m", "ferlctl", *map(str, args)]
    out = subprocess.run(run, capture_output=True, text=True, check=True).stdout
    head, _, err = out.partition("\n")
    code, rss = map(int, head.split())
    return code, err, rss


@pytest.mark.parametrize(
    ("command", "what"),
    [
        (("testset", "-n", 10**9), "1,000,000,000 test states need"),
        pytest.param(("pairs", "-n", 10**8), "100,000,000 start-goal pairs need", marks=pytest.mark.slow),
        pytest.param(
            ("simulate", "traces", "--gt", "table", "-n", 10**8),
            "100,000,000 simulated traces need",
            marks=pytest.mark.slow,
        ),
    ],
)
def test_sizes_that_cannot_fit_are_refused_before_any_allocation(
    tmp_path: Path, command: tuple[object, ...], what: str
) -> None:
    code, err, rss = _peak_rss_kb(*command, "-o", tmp_path / "out")
    assert code == 2, err
    assert err.startswith(f"error: -n {command[-1]}: {what} ")
    assert " GB; at most " in err
    assert "fit in the memory this machine has" in err
    assert len(err.strip().splitlines()) == 1, err
    assert rss < MAX_REFUSED_RSS_KB  # the draw was never started
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_absurd_ensembles_are_refused_before_the_seeds_are_listed(chain: dict[str, Path], tmp_path: Path) -> None:
    code, err, rss = _peak_rss_kb("learn-feature", chain["states"], *LEARN, "--seeds", "0-4000000000", "-o", tmp_path)
    assert code == 2, err
    assert err.strip() == "error: --seeds 0-4000000000: at most 10000 seeds (members) in one run"
    assert rss < MAX_REFUSED_RSS_KB


@pytest.mark.parametrize(
    ("option", "value", "refusal"),
    [
        ("--epochs", 10**6 + 1, "must be at most 1,000,000"),  # its loss curve would outgrow feature.json's reader
        ("--layers", 65, "must be at most 64"),  # feature.json's schema allows no deeper network
        ("--check-epochs", 10**9, "must be between 1 and 1,000,000"),
    ],
)
def test_training_past_what_feature_json_may_hold_is_refused(
    chain: dict[str, Path], tmp_path: Path, option: str, value: int, refusal: str
) -> None:
    out = tmp_path / "f"
    result = run_cli("learn-feature", chain["states"], "--subspace", "positions", option, value, "-o", out)
    assert_user_error(result, 2, f"{option} {value}: {refusal}")
    assert not out.exists()


def test_networks_that_cannot_fit_are_refused_before_training(chain: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "f"
    code, err, rss = _peak_rss_kb("learn-feature", chain["states"], *LEARN, "--units", 65536, "--layers", 64, "-o", out)
    assert code == 2, err
    assert err.startswith("error: --units 65536: 4 networks of 64 x 65536 units need ")  # check and final
    assert " GB; at most 0 fit in the memory this machine has" in err
    assert rss < MAX_REFUSED_RSS_KB
    assert not out.exists()


def _tiny_traces(path: Path, count: int) -> Path:
    """A recording of ``count`` annotated traces of two states each, no stationary hold around them."""
    rng = np.random.default_rng(count)
    joints = [f"j2s7s300_joint_{j}" for j in range(1, 8)]
    write_mcap(path, Session([rng.uniform(-1, 1, (2, 7)) for _ in range(count)], joints, rate_hz=100.0, hold=0))
    return path


def test_a_result_table_shows_its_first_rows_and_counts_the_others(tmp_path: Path) -> None:
    recording = _tiny_traces(tmp_path / "many.mcap", MAX_ROWS + 7)
    result = run_cli("ingest", recording, "-o", tmp_path / "t.parquet")
    assert result.code == 0, result.stderr
    assert f"many.mcap#{MAX_ROWS - 1} " in result.stdout
    assert f"many.mcap#{MAX_ROWS} " not in result.stdout
    assert "... and 7 more row(s), not shown" in result.stdout


@pytest.mark.slow
def test_a_recording_annotating_more_traces_than_one_may_hold_is_refused(tmp_path: Path) -> None:
    recording = _tiny_traces(tmp_path / "many.mcap", MAX_SEGMENTS + 1)
    out = tmp_path / "t.parquet"
    result = run_cli("ingest", recording, "-o", out)
    assert_user_error(result, 1, f"many.mcap: more than {MAX_SEGMENTS:,} traces in its annotations")
    assert not out.exists()


@pytest.mark.slow
def test_a_segments_csv_listing_more_traces_than_a_recording_can_hold_is_refused(
    chain: dict[str, Path], tmp_path: Path
) -> None:
    segments = tmp_path / "segments.csv"
    rows = "".join(f"{i},{i},{i}\n" for i in range(MAX_SEGMENTS + 1))
    segments.write_text("trace,start_ns,end_ns\n" + rows)
    out = tmp_path / "t.parquet"
    assert_user_error(run_cli("ingest", chain["bag"], "--segments", segments, "-o", out), 1, "segments, more than")
    assert not out.exists()


@pytest.mark.slow
def test_user_csvs_that_are_no_text_file_are_one_line_at_once(chain: dict[str, Path], tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)  # opened, it would block forever
    folder = tmp_path / "folder.csv"
    folder.mkdir()
    latin = tmp_path / "latin.csv"
    latin.write_bytes("trace,start_rating,end_rating\n0,1,2 \xe9t\xe9\n".encode("latin-1"))
    big = tmp_path / "big.csv"
    with big.open("wb") as handle:
        handle.truncate(64 * 1024 * 1024)  # sparse: 64 MB of nothing, costs no disk
    out = tmp_path / "out"
    for path, words in [
        (Path("/dev/zero"), "not a regular file"),
        (Path("/dev/urandom"), "not a regular file"),
        (fifo, "FIFO"),
        (folder, "folder"),
        (latin, "not UTF-8"),
        (big, "bytes"),
    ]:
        ingest = run_cli("ingest", chain["bag"], "--segments", path, "-o", out)
        assert_user_error(ingest, 1, str(path), words)
        learn = run_cli("learn-feature", chain["states"], *LEARN, "--ratings", path, "-o", out)
        assert_user_error(learn, 1, str(path), words)
    assert not out.exists()
