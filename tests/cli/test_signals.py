"""Signals end a run as the shell expects: SIGTERM 143, SIGINT 130, nothing written; an ignored SIGTERM stays so."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

#: Long enough that the run is still training when the signal arrives (it is never waited out).
LONG = ("--subspace", "positions", "--epochs", "100000")


def _start(args: list[str], *, ignore_term: bool = False) -> subprocess.Popen[str]:
    def ignore() -> None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)

    return subprocess.Popen(
        [sys.executable, "-m", "ferlctl", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=ignore if ignore_term else None,  # noqa: PLW1509 - the child only sets a disposition
    )


def _catches(pid: int, signum: int) -> bool:
    """Whether the process has installed a handler for ``signum`` (its caught-signals mask in /proc)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (signum - 1) & 1)
    return False


def _wait_until_catching(proc: subprocess.Popen[str], signum: int) -> None:
    deadline = time.monotonic() + 120
    while not _catches(proc.pid, signum):  # an observable condition, polled within a bound
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run never installed its handler"


@pytest.mark.parametrize(
    ("signum", "code", "word"), [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")]
)
def test_a_signal_mid_training_exits_as_the_shell_expects_and_writes_nothing(
    chain: dict[str, Path], tmp_path: Path, signum: int, code: int, word: str
) -> None:
    output = tmp_path / "feature"
    proc = _start(["learn-feature", str(chain["states"]), *LONG, "-o", str(output)])
    _wait_until_catching(proc, signal.SIGTERM)  # main is running: its handler is what ferlctl installs
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert word in err
    assert "Traceback" not in err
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
