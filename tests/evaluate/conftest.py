"""The evaluation tests' shared fixture: the simulated table pipeline and its report."""

from __future__ import annotations

from tests.evaluate.helpers import table_run

__all__ = ["table_run"]
