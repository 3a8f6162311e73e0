"""The rows every suite returns, and the one table `make bench` prints (rich, or Markdown for the README)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

from rich.console import Console
from rich.table import Table

if TYPE_CHECKING:
    from collections.abc import Sequence


@dataclass(frozen=True)
class Row:
    """One figure: ferlctl's value beside a baseline measured in the same run (or a reported one, said so)."""

    suite: str
    figure: str
    value: float
    unit: str
    baseline: str = ""
    baseline_value: float | None = None
    note: str = ""
    higher_is_better: bool | None = None  # None: rates (unit ending in /s) are, times and errors are not

    @property
    def better_high(self) -> bool:
        """Whether a larger value is the better one."""
        return self.unit.endswith("/s") if self.higher_is_better is None else self.higher_is_better

    @property
    def factor(self) -> float | None:
        """How many times better ferlctl's value is than the baseline's (above 1: ferlctl is better)."""
        if self.baseline_value is None or not self.value or not self.baseline_value:
            return None
        return self.value / self.baseline_value if self.better_high else self.baseline_value / self.value


def number(value: float, unit: str) -> str:
    """A value with three significant digits (thousands separated) and its unit."""
    if not math.isfinite(value):
        return f"{value} {unit}".strip()
    if abs(value) >= 1000:
        text = f"{value:,.0f}"
    elif abs(value) >= 100:
        text = f"{value:.0f}"
    elif abs(value) >= 10:
        text = f"{value:.1f}"
    elif abs(value) >= 1:
        text = f"{value:.2f}"
    else:
        text = f"{value:.3g}"
    return f"{text} {unit}".strip()


def _cells(row: Row) -> list[str]:
    factor = row.factor
    return [
        row.suite,
        row.figure,
        number(row.value, row.unit),
        row.baseline,
        "" if row.baseline_value is None else number(row.baseline_value, row.unit),
        "" if factor is None else f"{factor:.1f}x",
        row.note,
    ]


TITLE = (
    "make bench: every figure beside its baseline, measured in this run; times and rates from CPU seconds "
    "(whole processes: the CPU critical path), wall times in the notes"
)
HEADER = ["suite", "figure", "ferlctl", "baseline", "baseline value", "ferlctl better by", "note"]


def print_table(rows: Sequence[Row], *, markdown: bool = False) -> None:
    """Print every row: an aligned rich table, or a Markdown table."""
    if markdown:
        print(f"{TITLE}.\n")
        print("| " + " | ".join(HEADER) + " |")
        print("|" + "---|" * len(HEADER))
        for row in rows:
            print("| " + " | ".join(c.replace("|", "/") for c in _cells(row)) + " |")
        return
    table = Table(title=TITLE)
    for name in HEADER:
        table.add_column(
            name, justify="right" if name in ("ferlctl", "baseline value", "ferlctl better by") else "left"
        )
    for row in rows:
        table.add_row(*_cells(row))
    Console(width=200).print(table)


def machine() -> str:
    """Cores, load and library versions: what the figures depend on."""
    import numpy as np
    import torch

    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    return f"{os.cpu_count()} cores, load average {load}; torch {torch.__version__}, numpy {np.__version__}"
