"""The index page of a batch: one row per study, linking its report, with MSE_norm by number of
traces (mean +- s.e. over seeds, from report.json) and the subspace-selection tally."""

from __future__ import annotations

import argparse
import html
import json
from pathlib import Path

from ferlctl.evaluate.pages import shell
from ferlctl.evaluate.pages.markup import table
from ferlctl.evaluate.pages.numbers import number
from ferlctl.evaluate.pages.output import write_page

HEAD = ["study", "ground truth", "recording", "start/end labels", "MSE_norm by N", "selection chose truth", "note"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", required=True)
    ap.add_argument("--study", action="append", default=[], help="name|gt|recording|note")
    ap.add_argument("--link", action="append", default=[], help="text|href: a related page, listed under the table")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args()
    if any("|" not in link for link in a.link):  # refused before any study is read
        ap.error("--link takes text|href (INDEX_LINKS: words text_with_underscores|href)")
    runs = Path(a.runs)
    head = (
        "| study | ground truth | recording | start/end labels | MSE_norm by N (mean ± s.e.) "
        "| selection chose truth | note |"
    )
    rows, md = [], ["# FERL feature study", "", head, "| --- | --- | --- | --- | --- | --- | --- |"]
    picked = {"correct": 0, "selected": 0}
    for spec in a.study:
        name, gt, recording, note = [*spec.split("|", 3), "", "", ""][:4]
        rep = json.loads((runs / name / "report" / "report.json").read_text())
        groups = rep.get("groups", {})
        curve = "; ".join(
            f"{n}: {number(g['all']['mse_norm']['mean'])} ± {number(g['all']['mse_norm']['sem'])} "
            f"({g['all']['mse_norm']['n']})"
            for n, g in sorted(groups.items(), key=lambda kv: int(kv[0]))
        )
        members = rep.get("features", [])
        rated = sum(bool(f.get("labelled_traces")) for f in members)
        labels = "none" if not rated else f"{rated} of {len(members)} members"
        tally_file = runs / name / "subspace-tally.json"
        sel = "-"
        if tally_file.exists():
            t = json.loads(tally_file.read_text())
            if t["selected"]:
                sel = f"{t['correct']} of {t['selected']} (holding {t['truth_subspace']})"
                picked = {k: picked[k] + t[k] for k in picked}
        link = f'<a href="{html.escape(name)}/report/report.html">{html.escape(name)}</a>'
        rows.append([link, *(html.escape(c) for c in (gt, recording, labels, curve, sel, note))])
        md.append(f"| [{name}]({name}/report/report.html) | {gt} | {recording} | {labels} | {curve} | {sel} | {note} |")
    after = []
    if picked["selected"]:
        share = 100 * picked["correct"] / picked["selected"]
        after.append(f"Selection over all studies: {picked['correct']} of {picked['selected']} runs ({share:.0f} %).")
    links = [link.split("|", 1) for link in a.link]
    md += ["", *after, *(f"- [{text}]({href})" for text, href in links)]
    body = (
        "<h1>FERL feature study</h1>"
        "<p>MSE_norm on the uniform test set by number of traces N (mean ± standard error over seeds, "
        "number of seeds in parentheses); read the constant-predictor columns in each report beside it. "
        "Selection: runs with N ≥ 2 where automatic subspace selection chose a subspace holding every column "
        "the ground truth reads "
        "(runs with one trace reuse a selection made on all traces).</p>"
        + table(HEAD, rows, "facts")
        + "".join(f"<p>{html.escape(line)}</p>" for line in after)
        + "".join(f'<p><a href="{html.escape(href)}">{html.escape(text)}</a></p>' for text, href in links)
    )
    # the index is an output like any other: written whole or not at all
    write_page(Path(a.output), shell.page("FERL feature study", body, figures=0))
    write_page(Path(a.output).with_suffix(".md"), "\n".join(md) + "\n")
    print(f"index: {a.output}")


if __name__ == "__main__":
    main()
