"""Never destroy, round 2: indirect inputs, aliases, the user's files in artefact folders, special files,
streams as outputs, paths the OS refuses, two writers of different kinds, and the small cases."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from ferlctl.artefacts import read_table, write_table
from tests.cli.conftest import BAG
from tests.cli.test_outputs import digest
from tests.conftest import Result, assert_user_error, run_cli

LEARN = ("--subspace", "positions", "--epochs", "1")


def run_bounded(*args: object) -> Result:
    """ferlctl with a deadline: a run that would block on a FIFO fails the test instead of hanging it."""
    proc = subprocess.run(
        [sys.executable, "-m", "ferlctl", *map(str, args)], capture_output=True, text=True, timeout=120, check=False
    )
    return Result(proc.returncode, proc.stdout, proc.stderr)


@pytest.fixture
def reward(chain: dict[str, Path], tmp_path: Path) -> Path:
    """A reward whose term is a copy of the chain's first ensemble member."""
    feature = tmp_path / "feat"
    shutil.copytree(chain["ensemble"] / "seed-0", feature)
    path = tmp_path / "r.json"
    assert run_cli("reward", "init", "--term", f"{feature}=1", "-o", path).code == 0
    return path


def test_what_a_reward_names_is_protected(reward: Path, tmp_path: Path) -> None:
    feature = tmp_path / "feat"
    before = digest(feature)
    pairs = tmp_path / "pairs.parquet"
    assert run_cli("pairs", "-n", "1", "-o", pairs).code == 0
    plan = ("plan", reward, "--pairs", pairs, "--iterations", "1")
    assert_user_error(run_cli(*plan, "-o", feature / "plans.parquet"), 1, "input")
    assert_user_error(run_cli(*plan, "-o", tmp_path / "p.parquet", "--recording", feature / "x.mcap"), 1, "input")
    assert_user_error(run_cli(*plan, "--force", "-o", feature), 1, "input")
    assert digest(feature) == before
    assert sorted(p.name for p in feature.iterdir()) == ["feature.json", "weights.safetensors"]


def test_a_features_training_states_are_protected_even_with_force(chain: dict[str, Path], tmp_path: Path) -> None:
    states = tmp_path / "s.parquet"
    shutil.copy(chain["states"], states)
    learned = tmp_path / "f"
    assert run_cli("learn-feature", states, *LEARN, "-o", learned).code == 0
    testset = chain["states"]
    before = states.read_bytes()
    evaluate = ("evaluate", learned, "--gt", "laptop", "--testset", testset, "--force", "-o", states)
    assert_user_error(run_cli(*evaluate), 1, "input", str(states))
    assert states.read_bytes() == before


def test_an_alias_of_an_input_folder_is_the_input(reward: Path, tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    bags.mkdir()
    shutil.copy(BAG, bags / "a.bag")
    alias = tmp_path / "alias"
    alias.symlink_to(bags)
    assert_user_error(run_cli("ingest", bags, "-o", alias / "out.parquet"), 1, "input")
    assert sorted(p.name for p in bags.iterdir()) == ["a.bag"]
    feature_alias = tmp_path / "feature-alias"
    feature_alias.symlink_to(tmp_path / "feat")
    init = ("reward", "init", "--term", f"{tmp_path / 'feat'}=1", "-o", feature_alias / "r.json")
    assert_user_error(run_cli(*init), 1, "input")
    assert not (tmp_path / "feat" / "r.json").exists()


def test_a_users_file_inside_an_artefact_folder_is_never_deleted(chain: dict[str, Path], tmp_path: Path) -> None:
    feature = tmp_path / "feat"
    shutil.copytree(chain["ensemble"] / "seed-0", feature)
    (feature / "notes.txt").write_text("my notes")
    result = run_cli("learn-feature", chain["states"], *LEARN, "-o", feature)
    assert_user_error(result, 1, "notes.txt", "did not write")
    ensemble = tmp_path / "ens"
    shutil.copytree(chain["ensemble"], ensemble)
    (ensemble / "seed-1" / "plot.png").write_bytes(b"png")
    result = run_cli("learn-feature", chain["states"], *LEARN, "--seeds", "0-1", "-o", ensemble)
    assert_user_error(result, 1, "seed-1/plot.png")
    report = tmp_path / "report"
    evaluate = ("evaluate", chain["ensemble"], "--gt", "table", "--testset", chain["states"], "-o", report)
    assert run_cli(*evaluate).code == 0
    (report / "figure.pdf").write_bytes(b"pdf")
    assert_user_error(run_cli(*evaluate), 1, "figure.pdf")
    assert (feature / "notes.txt").read_text() == "my notes"
    assert (ensemble / "seed-1" / "plot.png").read_bytes() == b"png"
    assert (report / "figure.pdf").read_bytes() == b"pdf"


def test_special_files_among_inputs_are_named_never_read(reward: Path, tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    bags.mkdir()
    shutil.copy(BAG, bags / "a.bag")
    os.mkfifo(bags / "b.bag")
    assert_user_error(run_bounded("ingest", bags, "-o", tmp_path / "t.parquet"), 1, "b.bag", "FIFO")
    (bags / "b.bag").unlink()
    (bags / "z.bag").symlink_to("/dev/zero")
    assert_user_error(run_bounded("ingest", bags, "-o", tmp_path / "t.parquet"), 1, "z.bag", "device")
    assert_user_error(run_bounded("ingest", bags / "z.bag", "-o", tmp_path / "t.parquet"), 1, "z.bag", "device")
    os.mkfifo(tmp_path / "feat" / "pipe")
    init = ("reward", "init", "--term", f"{tmp_path / 'feat'}=1", "-o", tmp_path / "r2.json")
    assert_user_error(run_bounded(*init), 1, "pipe", "FIFO")
    assert not (tmp_path / "t.parquet").exists()


def test_streams_are_refused_as_outputs_at_once(chain: dict[str, Path], tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.parquet"
    os.mkfifo(fifo)
    for output in ("/dev/stdout", "/proc/self/fd/1", "/dev/null", fifo):
        assert_user_error(run_bounded("states", chain["traces"], "-o", output), 1, str(output))


def test_paths_the_os_refuses_are_one_line(chain: dict[str, Path], tmp_path: Path) -> None:
    assert_user_error(run_cli("states", chain["traces"], "-o", tmp_path / ("a" * 256)), 1, "too long")
    deep = tmp_path.joinpath(*["abcd"] * 1000, "s.parquet")
    assert_user_error(run_cli("states", chain["traces"], "-o", deep), 1, "too long")
    assert_user_error(run_cli("states", deep, "-o", tmp_path / "s.parquet"), 1, "too long")


def test_two_writers_of_different_kinds_never_both_succeed(chain: dict[str, Path], tmp_path: Path) -> None:
    target = tmp_path / "out"
    commands = [
        ("learn-feature", chain["states"], *LEARN, "-o", target),
        ("ingest", chain["bag"], "-o", target),
    ]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "ferlctl", *map(str, c)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for c in commands
    ]
    outcomes = [(p.wait(timeout=300), p.communicate()[1]) for p in procs]
    winners = [i for i, (code, _) in enumerate(outcomes) if code == 0]
    assert len(winners) == 1, outcomes
    loser = outcomes[1 - winners[0]][1]
    assert "needs --force" in loser, loser
    assert len(loser.strip().splitlines()) == 1, loser
    if winners[0] == 0:
        assert (target / "feature.json").is_file()
        assert (target / "weights.safetensors").is_file()
    else:
        read_table(target, "traces", "traces")
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary or lock file left


def test_small_cases_are_one_line(chain: dict[str, Path], tmp_path: Path) -> None:
    for command in (("testset",), ("pairs",), ("simulate", "traces", "--gt", "table", "-n", "1")):
        assert_user_error(run_cli(*command, "--seed", "-1", "-o", tmp_path / "x"), 2, "--seed -1")
    check = ("kinematics", "check", "--against", chain["states"], "--tolerance", "nan")
    assert_user_error(run_cli(*check), 2, "--tolerance nan")
    ratings = tmp_path / "r.csv"
    ratings.write_text('trace,start_rating,end_rating\n0,"1\n2",3\n')
    assert_user_error(run_cli("learn-feature", chain["states"], "--ratings", ratings, *LEARN, "-o", tmp_path / "f"), 1)
    table, meta = read_table(chain["traces"], "traces", "traces")
    empty = tmp_path / "empty.parquet"
    write_table(empty, table.slice(0, 0), meta)
    assert_user_error(run_cli("states", empty, "-o", tmp_path / "s.parquet"), 1, "no rows")
    assert not (tmp_path / "s.parquet").exists()
    assert pq.read_metadata(empty).num_rows == 0


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["feature", "traces"])
def test_two_writers_of_the_same_output_leave_one_whole(chain: dict[str, Path], tmp_path: Path, kind: str) -> None:
    target = tmp_path / "out"
    if kind == "feature":  # two seeds: different weights, so a mix of the two would not match its digest
        commands = [("learn-feature", chain["states"], *LEARN, "--seeds", str(s), "-o", target) for s in (0, 1)]
    else:  # different options: different traces
        commands = [("ingest", chain["bag"], "--order", order, "-o", target) for order in ("increasing", "decreasing")]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "ferlctl", *map(str, c)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for c in commands
    ]
    outcomes = [(p.wait(timeout=300), p.communicate()[1]) for p in procs]
    assert any(code == 0 for code, _ in outcomes), outcomes
    for code, err in outcomes:  # a loser says why in one line
        assert code == 0 or len(err.strip().splitlines()) == 1, err
        assert "Traceback" not in err
    if kind == "feature":
        shown = run_cli("show", target)  # checks the weights against the digest feature.json records
        assert shown.code == 0, shown.stderr
        assert sorted(p.name for p in target.iterdir()) == ["feature.json", "weights.safetensors"]
    else:
        table, _ = read_table(target, "traces", "traces")
        assert table.num_rows == 79
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary or set-aside output left
