"""Run all benchmarks, or the ones named on the command line (``python -m benchmarks ingest``)."""

from __future__ import annotations

import importlib
import sys

SUITES = ["ingest", "kinematics", "learning", "planning", "irl"]


def main() -> None:
    """Import and run each requested suite's ``run()``; a suite not written yet is skipped."""
    for name in sys.argv[1:] or SUITES:
        try:
            module = importlib.import_module(f"benchmarks.bench_{name}")
        except ModuleNotFoundError as err:
            if err.name != f"benchmarks.bench_{name}":
                raise
            continue
        print(f"\n=== {name}")
        module.run()


main()
