"""Run all benchmarks, or the ones named (``python -m benchmarks ingest``); ``--markdown`` for the README table.

Each suite's ``run()`` returns its rows; one table of all of them is printed at the end.
"""

from __future__ import annotations

import importlib
import sys
import time

from benchmarks.table import Row, machine, print_table
from ferlctl.runtime import keep_freed_memory

SUITES = ["ingest", "kinematics", "learning", "evaluate", "planning", "irl"]


def main() -> None:
    """Import and run each requested suite, then print every row in one table."""
    names = [a for a in sys.argv[1:] if not a.startswith("--")] or SUITES
    unknown = [n for n in names if n not in SUITES]
    if unknown:
        sys.exit(f"unknown suite(s) {', '.join(unknown)}; choose from {', '.join(SUITES)}")
    keep_freed_memory()  # as the CLI does: every figure and its baseline under the same allocator
    print(f"before: {machine()}", flush=True)
    rows: list[Row] = []
    for name in names:
        start = time.perf_counter()
        print(f"=== {name} ...", flush=True)
        rows += importlib.import_module(f"benchmarks.bench_{name}").run()
        print(f"=== {name}: {time.perf_counter() - start:.0f} s", flush=True)
    print(f"after: {machine()}\n", flush=True)
    print_table(rows, markdown="--markdown" in sys.argv)


main()
