"""Signals end a run as the shell expects: SIGTERM 143, SIGINT 130, nothing written, no worker left; an ignored
signal stays so, in the workers too; a SIGKILLed run takes its workers with it."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.cli.conftest import BAG, SCENE
from tests.conftest import as_a_terminal_job, run_cli

#: Long enough that the run is still training when the signal arrives (it is never waited out).
LONG = ("--subspace", "positions", "--epochs", "100000")


def _start(args: list[str], *, ignore_term: bool = False, ignore_int: bool = False) -> subprocess.Popen[str]:
    """ferlctl in its own process group (so a signal can go to it and its workers, as a terminal's Ctrl-C does)."""
    ignored = [s for s, on in ((signal.SIGTERM, ignore_term), (signal.SIGINT, ignore_int)) if on]
    return subprocess.Popen(
        [sys.executable, "-m", "ferlctl", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=as_a_terminal_job(*ignored),  # noqa: PLW1509 - the child only sets dispositions
    )


def _mask(pid: int, field: str) -> int:
    """A signal mask of a process from /proc (``SigCgt``: caught, ``SigIgn``: ignored); 0 once it is gone."""
    try:
        lines = Path(f"/proc/{pid}/status").read_text().splitlines()
    except (FileNotFoundError, ProcessLookupError):
        return 0
    return next((int(line.split()[1], 16) for line in lines if line.startswith(f"{field}:")), 0)


def _alive(pid: int) -> bool:
    """Whether ``pid`` still runs (a zombie waiting for its reaper has ended)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


def _children(pid: int) -> list[int]:
    """The live processes whose parent is ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (FileNotFoundError, ProcessLookupError, IndexError):
                continue
            if ppid == pid and _alive(int(entry.name)):
                found.append(int(entry.name))
    return found


def _wait_for_workers(proc: subprocess.Popen[str], count: int) -> list[int]:
    """The run's worker processes, once ``count`` of them train (polled within a bound)."""
    deadline = time.monotonic() + 120
    while len(workers := _children(proc.pid)) < count:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run never started its workers"
    return workers


def _wait_gone(pids: list[int]) -> list[int]:
    """The pids still running after they were given a bound to end in (killed processes end at once)."""
    deadline = time.monotonic() + 60
    while (left := [p for p in pids if _alive(p)]) and time.monotonic() < deadline:
        pass
    return left


def _catches(pid: int, signum: int) -> bool:
    """Whether the process has installed a handler for ``signum`` (its caught-signals mask in /proc)."""
    return bool(_mask(pid, "SigCgt") >> (signum - 1) & 1)


def _loaded(pid: int, library: str) -> bool:
    """Whether the process has mapped ``library`` (a command imports torch only once it runs)."""
    try:
        return library in Path(f"/proc/{pid}/maps").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False


def _wait_until_training(proc: subprocess.Popen[str]) -> None:
    """Until the command runs (its handler installed, torch loaded): a signal then lands inside it."""
    deadline = time.monotonic() + 120
    while not (_catches(proc.pid, signal.SIGTERM) and _loaded(proc.pid, "libtorch_cpu")):  # polled within a bound
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run never started training"


@pytest.mark.parametrize(
    ("signum", "code", "word"), [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")]
)
def test_a_signal_mid_training_exits_as_the_shell_expects_and_writes_nothing(
    chain: dict[str, Path], tmp_path: Path, signum: int, code: int, word: str
) -> None:
    output = tmp_path / "feature"
    proc = _start(["learn-feature", str(chain["states"]), *LONG, "-o", str(output)])
    _wait_until_training(proc)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert err.strip() == f"error: {word}; nothing was written"  # one line, also when typer had it first
    assert sorted(os.listdir(tmp_path)) == []  # no output, no temporary left behind


def test_an_ignored_sigterm_stays_ignored(chain: dict[str, Path], tmp_path: Path) -> None:
    output = tmp_path / "feature"
    args = ["learn-feature", str(chain["states"]), "--subspace", "positions", "--epochs", "2", "-o", str(output)]
    proc = _start(args, ignore_term=True)
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline:  # ignored all along, as for a shell's background job
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=0.05)
        except subprocess.TimeoutExpired:
            continue
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert (output / "feature.json").is_file()


ENSEMBLE = ("--seeds", "0-1", "--jobs", "2")


def test_a_killed_run_takes_its_workers_with_it_and_leaves_nothing(chain: dict[str, Path], tmp_path: Path) -> None:
    output = tmp_path / "ens"
    proc = _start(["learn-feature", str(chain["states"]), *LONG, *ENSEMBLE, "-o", str(output)])
    workers = _wait_for_workers(proc, 2)
    os.kill(proc.pid, signal.SIGKILL)  # no handler runs: only the kernel can end the workers now
    proc.communicate(timeout=120)
    assert _wait_gone(workers) == []
    assert sorted(os.listdir(tmp_path)) == []  # the workers never write: nothing to finish, nothing half-made
    again = run_cli("learn-feature", chain["states"], "--subspace", "positions", "--epochs", "1", "-o", output)
    assert again.code == 0, again.stderr
    assert sorted(os.listdir(tmp_path)) == ["ens"]


@pytest.mark.slow
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_to_an_ensemble_ends_its_workers_too(
    chain: dict[str, Path], tmp_path: Path, signum: int, code: int
) -> None:
    output = tmp_path / "ens"
    proc = _start(["learn-feature", str(chain["states"]), *LONG, *ENSEMBLE, "-o", str(output)])
    workers = _wait_for_workers(proc, 2)
    os.killpg(proc.pid, signum)  # the whole group, as a terminal's Ctrl-C or `kill -- -PGID`
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "Traceback" not in err  # the workers end silently; the parent says it in one line
    assert len(err.strip().splitlines()) == 1, err
    assert _wait_gone(workers) == []
    assert sorted(os.listdir(tmp_path)) == []


@pytest.mark.slow
def test_signals_a_background_job_ignores_stay_ignored_in_its_workers(chain: dict[str, Path], tmp_path: Path) -> None:
    output = tmp_path / "ens"
    args = ["learn-feature", str(chain["states"]), "--subspace", "positions", "--epochs", "300", *ENSEMBLE]
    proc = _start([*args, "-o", str(output)], ignore_term=True, ignore_int=True)
    workers = _wait_for_workers(proc, 2)
    both = 1 << (signal.SIGINT - 1) | 1 << (signal.SIGTERM - 1)
    assert all(_mask(pid, "SigIgn") & both == both for pid in workers)  # inherited, not reset to the default
    os.killpg(proc.pid, signal.SIGINT)
    os.killpg(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    assert sorted(p.name for p in output.iterdir()) == ["seed-0", "seed-1"]


@pytest.fixture(scope="module")
def stages(chain: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Inputs of the planning, IRL and evaluation stages: a reward, start-goal pairs (two, and 300 to plan
    for a minute), two simulated demonstrations, a test set and an ensemble of 60 copies of one feature."""
    tmp = tmp_path_factory.mktemp("stages")
    made = {"reward": tmp / "r.json", "pairs": tmp / "p.parquet", "demos": tmp / "d.parquet", "scene": SCENE}
    made |= {"many_pairs": tmp / "many.parquet", "testset": tmp / "test.parquet", "ensemble": tmp / "ens"}
    runs = [
        ("reward", "init", "--term", "table=1", "-o", made["reward"]),
        ("pairs", "-n", "2", "-o", made["pairs"]),
        ("pairs", "-n", "300", "-o", made["many_pairs"]),
        ("testset", "-n", "20000", "--scene", SCENE, "-o", made["testset"]),
        ("simulate", "demos", "--task", "1", "--scene", SCENE, "-n", "2", "-o", tmp / "d.mcap"),
        ("ingest", tmp / "d.mcap", "--kind", "demos", "-o", made["demos"]),
    ]
    for args in runs:
        done = run_cli(*args)
        assert done.code == 0, (args, done.stderr)
    for seed in range(60):  # evaluated member by member: about a minute of work
        shutil.copytree(chain["ensemble"] / "seed-0", made["ensemble"] / f"seed-{seed}")
    return made


#: Stages that run long on these inputs (iterations never waited out): each is signalled once running.
STAGES = {
    "plan": ("plan", "{reward}", "--pairs", "{pairs}", "--iterations", "10000000"),
    "irl": ("irl", "{demos}", "--known", "table", "--scene", "{scene}", "--iterations", "10000000"),
    "learn-reward": ("learn-reward", "{demos}", "--feature", "table", "--scene", "{scene}", "--iterations", "10000000"),
    "evaluate": ("evaluate", "{ensemble}", "--gt", "table", "--testset", "{testset}"),
    "evaluate-reward": (
        "evaluate-reward",
        "{reward}",
        "--gt-reward",
        "{reward}",
        "--testset",
        "{testset}",
        "--pairs",
        "{many_pairs}",
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("stage", sorted(STAGES))
@pytest.mark.parametrize(
    ("signum", "code", "word"), [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")]
)
def test_every_long_stage_ends_on_a_signal_with_nothing_written(
    stages: dict[str, Path], tmp_path: Path, stage: str, signum: int, code: int, word: str
) -> None:
    output = tmp_path / "out"
    proc = _start([a.format(**stages) for a in STAGES[stage]] + ["-o", str(output)])
    _wait_until_training(proc)
    os.killpg(proc.pid, signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert err.strip() == f"error: {word}; nothing was written"
    assert sorted(os.listdir(tmp_path)) == []


def _wait_until_reading(proc: subprocess.Popen[str], folder: Path) -> None:
    """Until the process has one of the files in ``folder`` open: a signal then lands in the middle of its work."""
    deadline = time.monotonic() + 120
    while True:  # polled within a bound
        with contextlib.suppress(FileNotFoundError, ProcessLookupError):
            if any(os.readlink(fd).startswith(f"{folder}/") for fd in Path(f"/proc/{proc.pid}/fd").iterdir()):
                return
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run never read its inputs"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("signum", "code", "word"), [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")]
)
def test_ingest_ends_on_a_signal_mid_read_with_nothing_written(
    tmp_path: Path, signum: int, code: int, word: str
) -> None:
    recordings = tmp_path / "recordings"  # a folder of 1,000 recordings, one trace each: ingest reads for seconds
    recordings.mkdir()
    for i in range(1000):
        shutil.copy(BAG, recordings / f"trace-{i:04d}.bag")
    output = tmp_path / "out" / "traces.parquet"
    output.parent.mkdir()
    proc = _start(["ingest", str(recordings), "--scene", str(SCENE), "-o", str(output)])
    _wait_until_reading(proc, recordings)
    os.killpg(proc.pid, signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert err.strip() == f"error: {word}; nothing was written"
    assert sorted(os.listdir(output.parent)) == []
    assert len(os.listdir(recordings)) == 1000  # the inputs untouched


@pytest.mark.parametrize(
    ("stop", "code", "word"), [("KeyboardInterrupt", 130, "interrupted"), ("cli.Terminated", 143, "terminated")]
)
def test_a_signal_inside_generated_code_still_ends_with_the_shells_status(
    tmp_path: Path, stop: str, code: int, word: str
) -> None:
    """A Ctrl-C that lands in an exec() of source text (dataclasses and rosbags' type store generate code so)
    made CPython 3.11 kill a ``python -m`` process by SIGINT at exit, after our one line and whatever status
    it exited with (seen in CI: -2 instead of 130). The command here is one such exec, run as ``-m ferlctl`` is."""
    (tmp_path / "interrupted_run.py").write_text(
        f"import ferlctl.cli.app as cli\ncli.app = lambda: exec('raise {stop}', {{'cli': cli}})\ncli.main()\n"
    )
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    done = subprocess.run(
        [sys.executable, "-m", "interrupted_run"], capture_output=True, text=True, check=False, timeout=120, env=env
    )
    assert done.returncode == code, done.stderr
    assert done.stderr.strip() == f"error: {word}; nothing was written"
