"""The batch through a real one-node Slurm cluster (scripts/slurm-up.sh): an srun launcher inside
an allocation and an sbatch job array give the same numbers as a local run, and went through Slurm.
Skips where Slurm cannot be installed or started; always stops the daemons it started."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .helpers import DATA, REPO, env, ferl_commands, make

pytestmark = [pytest.mark.slow, pytest.mark.slurm, pytest.mark.shared]
PREPARED = [
    "traces.parquet",
    "states.parquet",
    "testset.parquet",
    "ingest.params",
    "testset.params",
    "select.params",
    "learn.params",
    "report.params",
]


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    if os.geteuid() != 0:
        pytest.skip("Slurm test needs root")
    if not shutil.which("slurmctld") and not shutil.which("apt-get"):
        pytest.skip("no Slurm and no apt-get")
    d = tmp_path_factory.mktemp("slurm")
    e = env() | {"SLURM_DIR": str(d), "SLURM_CTLD_PORT": "16917", "SLURM_SLURMD_PORT": "16918"}
    try:
        up = subprocess.run(
            ["bash", str(REPO / "scripts" / "slurm-up.sh")],
            env=e,
            capture_output=True,
            text=True,
            check=False,
            timeout=600,
        )
        if up.returncode:
            pytest.skip(f"Slurm could not be started: {up.stderr.strip()[-500:]}")
        yield d, {"SLURM_CONF": str(d / "slurm.conf")}
    finally:
        subprocess.run(["bash", str(REPO / "scripts" / "slurm-down.sh")], env=e, timeout=60, check=False)


def numbers(runs: Path) -> tuple[dict[str, bytes], list]:
    files = sorted(runs.glob("laptop/traces-*/seed-*/weights.safetensors"))
    weights = {str(p.relative_to(runs)): p.read_bytes() for p in files}
    report = json.loads((runs / "laptop" / "report" / "report.json").read_text())
    return weights, [report["groups"], [f["metrics"] for f in report["features"]]]


@pytest.mark.skipif(not (DATA / "ros2" / "laptop").is_dir(), reason="needs ../shared/data/ferl")
def test_srun_and_array_equal_local(slurm, tmp_path):
    sdir, senv = slurm
    common = [
        "-f",
        "experiments/paper.mk",
        "STUDIES=laptop",
        "TRACES=2",
        "SEEDS=0-1",
        "EPOCHS=2",
        "SUBSPACE=positions",
        "TESTSET_N=200",
        "THREADS=1",
        "GRAIN=seed",
    ]
    local = tmp_path / "local"
    make(*common, f"RUNS={local}", "laptop")
    want = numbers(local)
    assert len(want[0]) == 2

    def prepared(runs: Path) -> None:  # the shared inputs of the runs, copied with their times
        (runs / "laptop").mkdir(parents=True)
        for name in PREPARED:
            shutil.copy2(local / "laptop" / name, runs / "laptop" / name)

    # 1. srun launcher inside an allocation: two trainings side by side on the two CPUs
    steps = tmp_path / "steps.log"
    logger = tmp_path / "step.sh"
    logger.write_text(f'#!/bin/sh\necho "$SLURM_JOB_ID.$SLURM_STEP_ID $1 $2" >> {steps}\nexec "$@"\n')
    logger.chmod(0o755)
    srun_runs = tmp_path / "srun"
    prepared(srun_runs)
    t = time.monotonic()
    p = subprocess.run(
        [
            "salloc",
            "-n2",
            "-c1",
            "--job-name=ferl-srun",
            "make",
            "--no-print-directory",
            "-j2",
            *common,
            f"RUNS={srun_runs}",
            f"LAUNCH=srun -n1 -c1 --exclusive {logger}",
            "laptop",
            f"FERLCTL={sys.executable} -m ferlctl",
            f"PYTHON={sys.executable}",
        ],
        cwd=REPO,
        env=env() | senv,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    srun_time = time.monotonic() - t
    assert sorted(ferl_commands(p.stdout)) == [
        "evaluate laptop/report",
        "learn-feature traces-2/seed-0",
        "learn-feature traces-2/seed-1",
    ]
    assert numbers(srun_runs) == want
    lines = steps.read_text().split("\n")[:-1]
    jobs = {line.split(".")[0] for line in lines}
    assert len(lines) == 3, lines  # 3 steps of one allocation
    assert len(jobs) == 1, lines
    assert jobs != {""}, lines

    # 2. a generated job array: prepare -> array task i = target i -> final report
    array_runs = tmp_path / "array"
    prepared(array_runs)
    out = tmp_path / "sbatch"
    t = time.monotonic()
    sub = subprocess.run(
        [
            "bash",
            "scripts/slurm-array.sh",
            "-f",
            "experiments/paper.mk",
            "-o",
            str(out),
            "--final",
            "laptop",
            "--submit",
            *common[2:],
            f"RUNS={array_runs}",
            f"FERLCTL={sys.executable} -m ferlctl",
            f"PYTHON={sys.executable}",
        ],
        cwd=REPO,
        env=env() | senv,
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert sub.returncode == 0, sub.stderr
    ids = dict(line.split() for line in (out / "jobs.txt").read_text().splitlines())
    while time.monotonic() - t < 240:
        q = subprocess.run(["squeue", "-h", "-o", "%i"], env=env() | senv, capture_output=True, text=True, check=False)
        if not q.stdout.strip():
            break
        time.sleep(1)
    array_time = time.monotonic() - t
    assert (out / "targets.txt").read_text().split() == [
        str(array_runs / "laptop" / "traces-2" / f"seed-{s}" / "feature.json") for s in (0, 1)
    ]
    assert numbers(array_runs) == want, (out / "logs").iterdir()
    tasks = (out / "tasks.log").read_text().splitlines()
    assert sorted(t.split()[0] for t in tasks) == [f"{ids['array']}_0", f"{ids['array']}_1"]
    comp = (sdir / "log" / "jobcomp.txt").read_text()
    for name in ("prepare", "array", "final"):
        assert f"JobId={ids[name]} " in comp
    assert "JobState=COMPLETED" in comp
    print(f"srun: {srun_time:.1f} s, array: {array_time:.1f} s")
