"""A batch stopped mid-stage, by SIGTERM or Ctrl-C to its process group (a terminal, ``kill -- -PGID``, a batch
scheduler's cancel), leaves no ferlctl process, no partial
output and no temporary; the stages done before stay whole."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from ferlctl.artefacts import read_table
from tests.cli.test_signals import _alive, _children, _wait_until_training
from tests.conftest import as_a_terminal_job

from .helpers import DATA, REPO, env, tools

pytestmark = [pytest.mark.slow, pytest.mark.shared]


def _descendants(pid: int) -> list[int]:
    found, pending = [], [pid]
    while pending:
        children = _children(pending.pop())
        found += children
        pending += children
    return found


def _stage(make: subprocess.Popen[str], name: str) -> int:
    """The ferlctl process running stage ``name`` under ``make`` (polled within a bound)."""
    deadline = time.monotonic() + 600
    while True:
        for pid in _descendants(make.pid):
            try:
                words = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            except (FileNotFoundError, ProcessLookupError):  # it ended between the listing and the read
                continue
            if b"ferlctl" in words and name.encode() in words:
                return pid
        assert make.poll() is None, make.communicate()
        assert time.monotonic() < deadline, f"make never started {name}"


@pytest.mark.skipif(not (DATA / "ros2" / "laptop").is_dir(), reason="needs ../shared/data/ferl")
@pytest.mark.parametrize(("signum", "word"), [(signal.SIGTERM, "terminated"), (signal.SIGINT, "interrupted")])
def test_a_stopped_batch_leaves_no_process_and_no_partial_output(tmp_path: Path, signum: int, word: str) -> None:
    runs = tmp_path / "runs"
    args = ["-f", "examples/experiments.mk", f"RUNS={runs}", "GT=laptop", "TRACES=2", "EPOCHS=1000000"]
    args += ["SUBSPACE=positions", "TESTSET_N=200", f"RECORDING={DATA}/ros2/laptop", "SEEDS=0"]
    make = subprocess.Popen(
        ["make", "--no-print-directory", *args, *tools()],
        cwd=REPO,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=as_a_terminal_job(),  # noqa: PLW1509 - the child only sets dispositions
    )
    learn = None
    try:
        learn = _stage(make, "learn-feature")
        _wait_until_training(_Proc(learn))  # type: ignore[arg-type]  # the pid alone is what it watches
        os.killpg(make.pid, signum)  # to make alone, a SIGTERM stops at the shell of the recipe: signal the group
        _, err = make.communicate(timeout=300)
    finally:  # never leave a stage training on a failure (a million epochs ran on for 25 minutes once)
        for pid in [*([learn] if learn else []), *_descendants(make.pid)]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if make.poll() is None:
            os.killpg(make.pid, signal.SIGKILL)
            make.wait()
    assert make.returncode != 0, err
    assert "Traceback" not in err
    assert f"error: {word}; nothing was written" in err
    deadline = time.monotonic() + 60
    while _alive(learn):
        assert time.monotonic() < deadline, "the stage outlived make"
    assert not list(runs.rglob("feature.json"))  # the stopped stage wrote nothing
    assert not [p for p in runs.rglob("*") if ".ferlctl-" in p.name]  # and left no temporary
    for name in ("traces", "states"):  # what was done before stays whole
        read_table(runs / "laptop" / f"{name}.parquet", name, name)  # validated against its schema


class _Proc:
    """A running process known by its pid, as much of ``Popen`` as the waiting helpers use."""

    def __init__(self, pid: int) -> None:
        self.pid = pid

    def poll(self) -> int | None:
        return None if _alive(self.pid) else 0

    def communicate(self) -> tuple[str, str]:
        return "", ""
