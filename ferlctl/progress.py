"""The one progress protocol of long stages: ``start(label, total)`` then ``advance(n)`` calls.

Library code reports through it and never prints; the CLI passes a rich progress bar.
"""

from __future__ import annotations

from typing import Protocol


class Progress(Protocol):
    """A sink for progress of a stage that runs in phases of known size."""

    def start(self, label: str, total: int) -> None:
        """A new phase of ``total`` units begins."""

    def advance(self, count: int = 1) -> None:
        """``count`` more units of the current phase are done."""


class Silent:
    """Progress that goes nowhere (library use without a display)."""

    def start(self, label: str, total: int) -> None:
        """Ignore the phase."""

    def advance(self, count: int = 1) -> None:
        """Ignore the step."""


SILENT = Silent()
