"""Run one ferlctl command and report its CPU critical path: ``python -m benchmarks.critical_path REPORT ARGS...``.

The critical path is the parent's CPU plus, for every round of forked training workers, the
slowest worker's CPU: what the command's wall time would be with a core per worker and nothing
else running. On a shared machine it is the figure to compare; wall time depends on the others'
load. Writes ``{"wall", "cpu", "critical", "workers"}`` as JSON to REPORT.
"""

from __future__ import annotations

import itertools
import json
import os
import resource
import sys
import time
from pathlib import Path
from typing import Any

_workers: list[float] = []  # CPU seconds of every reaped worker, in order
_rounds: list[int] = []  # where each round of workers starts in _workers


def _waitpid(pid: int, options: int) -> tuple[int, int]:
    """os.waitpid that also keeps the reaped child's CPU seconds."""
    done, status, usage = os.wait4(pid, options)
    if done:
        _workers.append(usage.ru_utime + usage.ru_stime)
    return done, status


def main() -> None:
    """Run the command in this process with the hook installed, then write the report."""
    report, sys.argv = Path(sys.argv[1]), ["ferlctl", *sys.argv[2:]]
    start = time.perf_counter()
    from ferlctl import runtime
    from ferlctl.cli.app import main as ferlctl

    fork = runtime.run_forked

    def rounds(*args: Any, **kwargs: Any) -> list[bytes]:
        _rounds.append(len(_workers))
        return fork(*args, **kwargs)

    runtime.run_forked = rounds
    os.waitpid = _waitpid  # how ferlctl.runtime reaps its workers

    code = 0
    try:
        ferlctl()
    except SystemExit as done:
        code = int(done.code or 0)
    wall = time.perf_counter() - start
    usage = resource.getrusage(resource.RUSAGE_SELF)
    parent = usage.ru_utime + usage.ru_stime
    bounds = [*_rounds, len(_workers)]
    rounds = [_workers[a:b] for a, b in itertools.pairwise(bounds)]
    critical = parent + sum(max(r) for r in rounds if r)
    document = {"wall": wall, "cpu": parent + sum(_workers), "critical": critical, "workers": rounds}
    report.write_text(json.dumps(document))
    sys.exit(code)


main()
