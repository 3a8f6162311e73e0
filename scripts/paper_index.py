"""The index page of a batch: one row per study, linking its report, with MSE_norm by number of
traces (mean +- s.e. over seeds, from report.json) and the subspace-selection tally."""

from __future__ import annotations

import argparse
import html
import json
from pathlib import Path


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
            f"{n}: {g['all']['mse_norm']['mean']:.3f} ± {g['all']['mse_norm']['sem']:.3f} ({g['all']['mse_norm']['n']})"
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
        rows.append(
            f"<tr><td><a href='{html.escape(name)}/report/report.html'>{html.escape(name)}</a></td>"
            f"<td>{html.escape(gt)}</td><td>{html.escape(recording)}</td><td>{html.escape(labels)}</td>"
            f"<td>{html.escape(curve)}</td>"
            f"<td>{html.escape(sel)}</td><td>{html.escape(note)}</td></tr>"
        )
        md.append(f"| [{name}]({name}/report/report.html) | {gt} | {recording} | {labels} | {curve} | {sel} | {note} |")
    after = []
    if picked["selected"]:
        share = 100 * picked["correct"] / picked["selected"]
        after.append(f"Selection over all studies: {picked['correct']} of {picked['selected']} runs ({share:.0f} %).")
    links = [link.split("|", 1) for link in a.link]
    md += ["", *after, *(f"- [{text}]({href})" for text, href in links)]
    page = (
        "<!doctype html><meta charset='utf-8'><title>FERL feature study</title>"
        "<style>body{font-family:sans-serif}td,th{border:1px solid #ccc;padding:4px;vertical-align:top}"
        "table{border-collapse:collapse}</style><h1>FERL feature study</h1>"
        "<p>MSE_norm on the uniform test set by number of traces N (mean ± standard error over seeds, "
        "number of seeds in parentheses); read the constant-predictor columns in each report beside it. "
        "Selection: runs with N ≥ 2 where automatic subspace selection chose a subspace holding every column "
        "the ground truth reads "
        "(runs with one trace reuse a selection made on all traces).</p>"
        "<table><tr><th>study</th><th>ground truth</th><th>recording</th><th>start/end labels</th>"
        "<th>MSE_norm by N</th><th>selection chose truth</th><th>note</th></tr>"
        + "".join(rows)
        + "</table>\n"
        + "".join(f"<p>{html.escape(line)}</p>" for line in after)
        + "".join(f"<p><a href='{html.escape(href)}'>{html.escape(text)}</a></p>" for text, href in links)
    )
    from ferlctl.artefacts import atomic_path  # the index is an output like any other: written whole or not at all

    for path, text in ((Path(a.output), page), (Path(a.output).with_suffix(".md"), "\n".join(md) + "\n")):
        with atomic_path(path) as tmp:
            tmp.write_text(text)
    print(f"index: {a.output}")


if __name__ == "__main__":
    main()
