"""Shared fixtures: the real FERL recordings (skipped when absent) and a CLI runner."""

from __future__ import annotations

import atexit
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import jsonschema
import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from tests.zygote import Zygote

# One torch thread in-process, as the CLI chooses for single networks: with two, batched kernels of
# different ensemble sizes round differently on some CPUs, and tiny ops run slower.
torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "ferl"
SCHEMAS = ROOT / "schemas"


@pytest.fixture
def shared() -> Path:
    """The real recordings of ../shared/data/ferl; the test is skipped when they are absent."""
    if not (SHARED / "arrays").is_dir():
        pytest.skip("../shared/data/ferl is not present")
    return SHARED


def load_arrays(name: str) -> list[np.ndarray]:
    """The published arrays of one set, in trace order."""
    with np.load(SHARED / "arrays" / f"{name}.npz", allow_pickle=False) as archive:
        return [archive[key] for key in sorted(archive.files)]


@dataclass
class Result:
    """Outcome of one ferlctl invocation."""

    code: int
    stdout: str
    stderr: str


#: What every call sees: a wide terminal for one-line messages, nothing of the developer's environment.
CLI_ENV = {"COLUMNS": "200", "PATH": "/usr/bin:/bin", "HOME": str(Path.home())}
_warm: list[Zygote] = []  # this test process's warm process, started on first use


def run_cli(*args: object, cwd: Path | None = None) -> Result:
    """Run ``python -m ferlctl`` in a process of its own, exactly as a user would (forked from a warm
    process that has the libraries imported; a fresh interpreter with ``FERLCTL_TEST_FRESH=1``)."""
    argv = list(map(str, args))
    if os.environ.get("FERLCTL_TEST_FRESH"):
        proc = subprocess.run(
            [sys.executable, "-m", "ferlctl", *argv], capture_output=True, text=True, cwd=cwd, check=False, env=CLI_ENV
        )
        return Result(proc.returncode, proc.stdout, proc.stderr)
    if not _warm:
        directory = Path(tempfile.mkdtemp(prefix="ferlctl-zygote-"))
        _warm.append(Zygote(directory, CLI_ENV, ROOT))
        atexit.register(_warm[0].close)
        atexit.register(shutil.rmtree, directory, ignore_errors=True)
    code, stdout, stderr = _warm[0].run(argv, Path(cwd or Path.cwd()).resolve(), CLI_ENV)
    return Result(code, stdout, stderr)


def as_a_terminal_job(*ignored: signal.Signals) -> Callable[[], None]:
    """A ``preexec_fn``: the child gets SIGINT and SIGTERM as a terminal's foreground job has them (default
    actions), whatever this test run inherited (started as a shell's background job, it ignores SIGINT);
    then ``ignored`` ones are ignored, as a background job's are."""

    def reset() -> None:
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, signal.SIG_IGN if signum in ignored else signal.SIG_DFL)

    return reset


def assert_user_error(result: Result, code: int, *fragments: str) -> None:
    """A one-line error naming the problem, the given exit code, no traceback."""
    assert result.code == code, (result.code, result.stderr)
    lines = [line for line in result.stderr.strip().splitlines() if line.strip()]
    assert "Traceback" not in result.stderr
    assert len(lines) == 1 or code == 2, result.stderr
    for fragment in fragments:
        assert fragment in result.stderr, (fragment, result.stderr)


def validate_artefact(path: Path, schema_name: str) -> dict[str, object]:
    """Validate a Parquet artefact's columns and ferlctl.* metadata against schemas/<name>."""
    table = pq.read_table(path)
    doc: dict[str, object] = {"columns": {f.name: str(f.type) for f in table.schema}}
    for key, value in (table.schema.metadata or {}).items():
        if key.startswith(b"ferlctl."):
            doc[key.decode()[len("ferlctl.") :]] = json.loads(value)
    schema = json.loads((SCHEMAS / schema_name).read_text())
    registry = {json.loads(p.read_text())["$id"]: json.loads(p.read_text()) for p in SCHEMAS.glob("*.schema.json")}
    from referencing import Registry, Resource

    reg = Registry().with_resources((uri, Resource.from_contents(contents)) for uri, contents in registry.items())
    jsonschema.Draft202012Validator(schema, registry=reg).validate(doc)
    return doc


# Slow tests (batches through make and Slurm, whole simulated teaching sessions, the longer bad-input sweeps of
# commands that load torch for every case) run in `make test-slow`; CI runs both tiers.
def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: takes tens of seconds (run with -m slow or FERLCTL_SLOW_TESTS=1)")
    config.addinivalue_line("markers", "slurm: brings up a one-node Slurm cluster (root, apt)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if os.environ.get("FERLCTL_SLOW_TESTS") or "slow" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="slow: run with -m slow or FERLCTL_SLOW_TESTS=1")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


def pytest_report_header() -> str:
    """The artefact properties' Hypothesis profile and seed, so a run can be reproduced."""
    from tests.properties.profiles import header

    return header()
