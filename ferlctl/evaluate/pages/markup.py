"""Tables and inline markup: the one HTML table writer, code and hash spans, recorded parameters."""

from __future__ import annotations

import html
import json
from typing import Any


def table(head: list[str] | None, rows: list[list[str]], css: str = "numbers") -> str:
    """An HTML table in a horizontally scrolling box; ``head`` is plain text (escaped here), None for key/value
    facts without a header row; cells are trusted HTML (callers escape). ``css``: ``numbers`` (right-aligned
    after the first column) or ``facts`` (left-aligned)."""
    header = "<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>" if head else ""
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f'<div class="scroll"><table class="{css}">{header}{body}</table></div>'


def code(value: Any) -> str:
    """A path or value in <code>, JSON-spelled unless a string."""
    return f"<code>{html.escape(value if isinstance(value, str) else json.dumps(value))}</code>"


def sha(sha256: str) -> str:
    """A full SHA-256 in small monospace."""
    return f'<code class="hash">{html.escape(sha256)}</code>'


def parameters(recorded: dict[str, Any]) -> str:
    """Recorded parameters as name=value, sorted, unset ones left out."""
    return ", ".join(f"{html.escape(k)}={code(v)}" for k, v in sorted(recorded.items()) if v is not None)


def bullets(items: list[str]) -> str:
    """A <ul> of trusted HTML items."""
    return "<ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul>"


def stage_facts(record: dict[str, Any]) -> list[list[str]]:
    """A provenance record's stage, version and parameters as key/value rows of a facts table."""
    return [
        ["stage", html.escape(record["stage"])],
        ["ferlctl version", html.escape(record["ferlctl_version"])],
        ["parameters", parameters(record["parameters"])],
    ]


def input_rows(record: dict[str, Any]) -> list[list[str]]:
    """A provenance record's inputs as (path, sha256) rows."""
    return [[code(i["path"]), sha(i["sha256"])] for i in record["inputs"]]
