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
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args()
    runs = Path(a.runs)
    head = (
        "| study | ground truth | recording | start/end labels | MSE_norm by N (mean ± s.e.) "
        "| selection chose truth | note |"
    )
    rows, md = [], ["# FERL feature study", "", head, "| --- | --- | --- | --- | --- | --- | --- |"]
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
        rows.append(
            f"<tr><td><a href='{html.escape(name)}/report/report.html'>{html.escape(name)}</a></td>"
            f"<td>{html.escape(gt)}</td><td>{html.escape(recording)}</td><td>{html.escape(labels)}</td>"
            f"<td>{html.escape(curve)}</td>"
            f"<td>{html.escape(sel)}</td><td>{html.escape(note)}</td></tr>"
        )
        md.append(f"| [{name}]({name}/report/report.html) | {gt} | {recording} | {labels} | {curve} | {sel} | {note} |")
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
        "<th>MSE_norm by N</th><th>selection chose truth</th><th>note</th></tr>" + "".join(rows) + "</table>\n"
    )
    from ferlctl.artefacts import atomic_path  # the index is an output like any other: written whole or not at all

    for path, text in ((Path(a.output), page), (Path(a.output).with_suffix(".md"), "\n".join(md) + "\n")):
        with atomic_path(path) as tmp:
            tmp.write_text(text)
    print(f"index: {a.output}")


if __name__ == "__main__":
    main()
