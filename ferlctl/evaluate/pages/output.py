"""Writing pages: one page atomically, or a report folder (report.json beside report.html) as one unit."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from ferlctl.artefacts import atomic_directory, atomic_path

if TYPE_CHECKING:
    from pathlib import Path


def write_page(path: Path, text: str) -> None:
    """One page (or its Markdown twin), written whole or not at all."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_report(directory: Path, document: dict[str, Any], text: str) -> None:
    """``directory``/{report.json, report.html}, replacing any earlier folder only when both are written."""
    with atomic_directory(directory) as tmp:
        (tmp / "report.json").write_text(json.dumps(document, indent=2, sort_keys=True) + "\n")
        (tmp / "report.html").write_text(text)
