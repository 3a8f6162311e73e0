"""Outputs never destroy what the user has: inputs, foreign files and folders; leftovers are cleared."""

from __future__ import annotations

import os
import shlex
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from tests.cli.conftest import BAG
from tests.conftest import assert_user_error, run_cli


def digest(path: Path) -> bytes:
    return (
        b"".join(p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()) if path.is_dir() else path.read_bytes()
    )


@pytest.mark.parametrize(
    ("command", "output"),
    [
        (("ingest", "{bag}"), "{bag}"),
        (("states", "{traces}"), "{traces}"),
        (("learn-feature", "{states}", "--subspace", "positions"), "{states}"),
        (
            ("evaluate", "{ensemble}/seed-0", "{ensemble}/seed-1", "--gt", "laptop", "--testset", "{states}"),
            "{ensemble}",
        ),
        (("evaluate", "{ensemble}/seed-0", "--gt", "laptop", "--testset", "{states}"), "{ensemble}/seed-0"),
        (("apply", "{ensemble}/seed-0", "{states}"), "{ensemble}/seed-0/feature.json"),
    ],
)
def test_an_input_is_never_the_output(chain: dict[str, Path], command: tuple[str, ...], output: str) -> None:
    args = [a.format(**chain) for a in command]
    target = Path(output.format(**chain))
    before = digest(target)
    assert_user_error(run_cli(*args, "-o", target), 1, str(target), "input")
    assert digest(target) == before


def test_an_output_inside_an_input_folder_is_refused(tmp_path: Path) -> None:
    folder = tmp_path / "bags"
    folder.mkdir()
    shutil.copy(BAG, folder / "a.bag")
    assert_user_error(run_cli("ingest", folder, "-o", folder / "out.parquet"), 1, "input")
    assert sorted(p.name for p in folder.iterdir()) == ["a.bag"]


def test_the_users_own_files_are_never_replaced(chain: dict[str, Path], tmp_path: Path) -> None:
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "chapter1.tex").write_text("years of work")
    learn = ("--subspace", "positions", "--epochs", "1")
    assert_user_error(run_cli("learn-feature", chain["states"], *learn, "-o", mine), 1, "did not write")
    assert (mine / "chapter1.tex").read_text() == "years of work"
    notes = tmp_path / "notes.parquet"
    notes.write_bytes(b"not ours")
    assert_user_error(run_cli("states", chain["traces"], "-o", notes), 1, "did not write")
    assert notes.read_bytes() == b"not ours"


def test_replacing_another_shape_needs_force_and_is_reported(chain: dict[str, Path], tmp_path: Path) -> None:
    target = tmp_path / "ens"
    shutil.copytree(chain["ensemble"], target)
    learn = ("learn-feature", chain["states"], "--subspace", "positions", "--epochs", "1")
    assert_user_error(run_cli(*learn, "-o", target), 1, "ensemble", "--force")
    assert (target / "seed-1").is_dir()
    forced = run_cli(*learn, "--force", "-o", target)
    assert forced.code == 0, forced.stderr
    assert "replaced the existing ensemble" in forced.stderr
    assert (target / "feature.json").is_file()
    assert not (target / "seed-1").exists()
    again = run_cli(*learn, "-o", target)  # same kind: the -o convention, said in the summary
    assert again.code == 0
    assert "replaced the existing feature" in again.stderr


def test_unwritable_places_give_one_line(chain: dict[str, Path], tmp_path: Path) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert_user_error(run_cli("states", chain["traces"], "-o", afile / "s.parquet"), 1, "is a file")
    folder = tmp_path / "empty"
    folder.mkdir()
    assert_user_error(run_cli("states", chain["traces"], "-o", folder), 1, "is a folder")
    assert_user_error(run_cli("states", chain["traces"], "-o", "/proc/x.parquet"), 1, "/proc/x.parquet")
    if os.geteuid() != 0:  # root writes anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        assert_user_error(run_cli("states", chain["traces"], "-o", locked / "s.parquet"), 1, "permission")


def test_leftovers_of_killed_runs_are_cleared_and_umask_is_respected(chain: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "s.parquet"
    dead = tmp_path / ".s.parquet.ferlctl-999999999-abc.tmp"
    dead.write_bytes(b"half a file")
    live = tmp_path / f".s.parquet.ferlctl-{os.getpid()}-abc.tmp"
    live.write_bytes(b"another run, still going")
    assert run_cli("states", chain["traces"], "-o", out).code == 0
    assert not dead.exists()
    assert live.exists()
    mode = stat.S_IMODE(out.stat().st_mode)
    mask = os.umask(0)
    os.umask(mask)
    assert mode == 0o666 & ~mask


@pytest.mark.slow
def test_every_kind_of_artefact_can_be_rebuilt_in_place(chain: dict[str, Path], tmp_path: Path) -> None:
    runs = [
        ("ingest", chain["bag"], "-o", tmp_path / "t.parquet"),
        ("reward", "init", "--term", "table=1", "-o", tmp_path / "r.json"),
        ("simulate", "traces", "--gt", "table", "-n", "1", "--format", "ros1", "-o", tmp_path / "sim"),
        ("evaluate", chain["ensemble"], "--gt", "table", "--testset", chain["states"], "-o", tmp_path / "report"),
    ]
    for args in runs:
        for attempt in range(2):
            result = run_cli(*args)
            assert result.code == 0, (args, result.stderr)
            assert ("replaced the existing" in result.stderr) == (attempt == 1), (args, result.stderr)


def test_results_on_a_full_or_closed_stdout_are_one_line(chain: dict[str, Path]) -> None:
    show = f"{shlex.quote(sys.executable)} -m ferlctl show {shlex.quote(str(chain['ensemble']))}"
    for redirect, words in [("> /dev/full", "cannot write to standard output (No space left"), (">&-", "is closed")]:
        done = subprocess.run(["bash", "-c", f"{show} {redirect}"], capture_output=True, text=True, check=False)
        assert done.returncode == 1, done.stderr
        assert done.stderr.startswith("error: "), done.stderr
        assert words in done.stderr
        assert len(done.stderr.strip().splitlines()) == 1, done.stderr


@pytest.mark.slow  # five runs: the quick tier keeps its budget
def test_an_output_that_is_a_link_is_judged_by_what_it_points_at(chain: dict[str, Path], tmp_path: Path) -> None:
    mine = tmp_path / "mine.parquet"
    mine.write_bytes(b"the user's")
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "notes.txt").write_text("kept")
    links = {
        "to-input.parquet": (chain["traces"], "input"),  # the states would overwrite the traces they read
        "to-mine.parquet": (mine, "did not write"),
        "to-folder": (theirs, "did not write"),
        "dangling.parquet": (tmp_path / "nothing", "broken link"),
    }
    before = {target: digest(target) for target, _ in links.values() if target.exists()}
    for name, (target, words) in links.items():
        (tmp_path / name).symlink_to(target)
        assert_user_error(run_cli("states", chain["traces"], "-o", tmp_path / name), 1, name, words)
        assert (tmp_path / name).is_symlink()
    inside = tmp_path / "via"  # a link in the parent chain leads into the input's folder
    inside.symlink_to(chain["traces"].parent)
    assert_user_error(run_cli("states", chain["traces"], "-o", inside / "t.parquet"), 1, "input")
    assert {target: digest(target) for target in before} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*links, "mine.parquet", "theirs", "via"])
