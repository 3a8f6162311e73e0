"""The presentation layer: numbers to significant digits, the shell's kind and policy, tables, the report writer,
and the summary tables' width at 1400 px in a real browser."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from ferlctl.evaluate.metrics import aggregate
from ferlctl.evaluate.pages import shell
from ferlctl.evaluate.pages.markup import table
from ferlctl.evaluate.pages.numbers import mean_se, number
from ferlctl.evaluate.pages.output import write_report
from ferlctl.evaluate.report import summary_table
from ferlctl.outputs import artefact_kind
from tests.evaluate.test_report import CHROMIUM_FLAGS


@pytest.mark.parametrize(
    ("value", "shown"),
    [
        (3e-05, "3.00e-5"),
        (3.1234e-05, "3.12e-5"),
        (-4.5e-7, "-4.50e-7"),
        (0.00314, "0.00314"),
        (0.0116, "0.0116"),
        (0.35, "0.350"),
        (0.09996, "0.100"),  # rounding carries into the next digit: still three significant digits
        (74.4444, "74.4"),
        (1234.5, "1234"),  # fixed point up to 9999: no digit is dropped before the point
        (12345.0, "1.23e4"),
        (0.0, "0"),
        (float("nan"), "nan"),
        (float("inf"), "inf"),
    ],
)
def test_numbers_are_shown_to_three_significant_digits(value: float, shown: str) -> None:
    assert number(value) == shown


def test_a_mean_and_its_standard_error_keep_their_own_digits() -> None:
    assert mean_se(aggregate([3e-5, 4e-5, 5e-5])) == "4.00e-5 ± 5.77e-6"  # was "0.0000 ± 0.0000"
    assert mean_se({"mean": 0.0782, "sem": 0.0}) == "0.0782 ± 0"
    assert number(2.0, digits=2) == "2.0"


def test_the_shell_names_its_kind_and_forbids_fetching(tmp_path: Path) -> None:
    text = shell.page("t <&>", "<p>body</p>", figures=2, kind="ferlctl.starts-figure")
    assert "<title>t &lt;&amp;&gt;</title>" in text
    assert "default-src 'none'" in text
    assert 'data-figures-expected="2"' in text
    (tmp_path / "p.html").write_text(text)
    assert artefact_kind(tmp_path / "p.html") == "ferlctl.starts-figure"  # within the head's first 4096 bytes
    (tmp_path / "q.html").write_text(shell.page("t", "", figures=0))
    assert artefact_kind(tmp_path / "q.html") is None


def test_tables_escape_their_header_and_trust_their_cells() -> None:
    html = table(["a<b", "c"], [["<b>1</b>", "2"]])
    assert "<th>a&lt;b</th>" in html
    assert "<td><b>1</b></td>" in html
    assert "<tr><th>" not in table(None, [["k", "v"]], "facts")


def test_the_report_folder_holds_both_files_or_neither(tmp_path: Path) -> None:
    document = {"schema": "ferlctl.report", "x": [1.5e-5]}
    write_report(tmp_path / "r", document, "<p>page</p>")
    assert json.loads((tmp_path / "r" / "report.json").read_text()) == document
    assert (tmp_path / "r" / "report.json").read_text().endswith("\n")
    assert (tmp_path / "r" / "report.html").read_text() == "<p>page</p>"
    with pytest.raises(TypeError):
        write_report(tmp_path / "s", {"x": object()}, "<p>page</p>")  # not JSON: nothing is left behind
    assert not (tmp_path / "s").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def _member(mse: float, zero: float, mean: float) -> SimpleNamespace:
    return SimpleNamespace(scores={"all": {"mse": mse, "mse_zero": zero, "mse_mean": mean}})


def _widest_summary() -> str:
    """The summary of three trace counts with every column (above-table scores too) and the longest verdict."""
    summary: dict[str, Any] = {}
    groups = {}
    for n in (1, 10, 100):
        group = {
            m: {"mean": -1.23456e-5 * n, "sem": 9.87654e-6 * n, "n": 10}
            for m in ("mse", "mse_norm", "mse_balanced", "mse_zero", "mse_mean", "mse_balanced_zero")
        }
        group["mse_balanced_mean"] = {"mean": 1.23456e-7, "sem": 0.0, "n": 10}
        group["mse"] = {"mean": 0.123456, "sem": 0.0123456, "n": 10}  # worse than both constants
        summary[str(n)] = {"all": group, "above_table": group}
        groups[n] = [_member(0.123, 1e-5, 2e-5) for _ in range(10)]
    return summary_table(summary, groups, above_distinct=True)  # type: ignore[arg-type]


def _wide_tables(page: Path, profile: Path) -> str:
    """What the page's load script measured at 1400 px: the tables wider than their box."""
    dom = subprocess.run(
        [
            "chromium",
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            "--window-size=1400,1000",
            "--dump-dom",
            page.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    ).stdout
    found = re.search(r'<body[^>]*data-wide-tables="([^"]*)"', dom)
    assert found, dom[:2000]
    return found.group(1)


@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium is not installed")
def test_the_widest_summary_fits_1400_px_and_a_wider_table_is_caught(tmp_path: Path) -> None:
    summary = tmp_path / "summary.html"
    summary.write_text(shell.page("summary", _widest_summary(), figures=0))
    assert "worse than predicting 0" in summary.read_text()
    assert _wide_tables(summary, tmp_path / "a") == ""
    # the measurement can fail: one row of 30 numbers does not fit, and the page says which box overflows
    wide = tmp_path / "wide.html"
    wide.write_text(
        shell.page(
            "wide", table([f"c{i}" for i in range(30)], [[number(1.23456e-5 * i) for i in range(30)]]), figures=0
        )
    )
    assert re.fullmatch(r"0:\d+&gt;\d+", _wide_tables(wide, tmp_path / "b"))
