"""Evaluation: test sets, metrics, and the report (report.json + self-contained HTML)."""

from __future__ import annotations

from ferlctl._lazy import lazy

__all__ = ["Report", "evaluate", "make_testset", "score_feature", "testset_states", "write_report"]
__getattr__ = lazy(
    __name__,
    {
        "Report": "report",
        "evaluate": "report",
        "make_testset": "testset",
        "score_feature": "metrics",
        "testset_states": "testset",
        "write_report": "report",
    },
)
