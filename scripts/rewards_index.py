"""The index page of the reward comparison: one row per task, linking its report, with the reward MSE
by N per method (mean +- s.e. over seeds), the regrets and the paper's H4/H5 as they came out."""

from __future__ import annotations

import argparse
import html
import json
from pathlib import Path


def _curve(methods: dict, method: str) -> str:
    entry = methods.get(method)
    if not entry:
        return "-"
    points = sorted(entry["mse"].items(), key=lambda kv: int(kv[0]) if kv[0].isdigit() else -1)
    return "; ".join(f"{n}: {m['mean']:.3f} ± {m['sem']:.3f}" for n, m in points)


def _regret(methods: dict, method: str) -> str:
    entry = methods.get(method) or {}
    b = entry.get("behaviour")
    return f"{b['regret']['mean']:.3f} ± {b['regret']['sem']:.3f}" if b else "-"


def _verdicts(found: dict) -> str:
    if not found:
        return "-"
    h4, h5 = found["H4_reward_mse"], found["H5_standard_error"]
    h4_text = "holds" if h4["holds"] else "fails at N = " + ", ".join(map(str, h4["fails_at"]))
    h5_text = "holds" if h5["holds"] else "does not hold"
    words = [f"H4 (MSE): {h4_text}", f"H5 (SE at N = {h5['amount']}): {h5_text}"]
    if "H4_behaviour" in found:
        words.append(f"H4 (behaviour): {'holds' if found['H4_behaviour']['holds'] else 'does not hold'}")
    return "; ".join(words)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", required=True, help="the reward study's folder (runs/rewards)")
    ap.add_argument("--task", action="append", default=[], help="task|known|unknown|demonstrations")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args()
    runs = Path(a.runs)
    head = [
        "task",
        "known",
        "unknown",
        "demonstrations",
        "FERL reward MSE by N",
        "ME-IRL reward MSE by N",
        "regret FERL",
        "regret ME-IRL",
        "paper's hypotheses",
    ]
    rows, md = [], ["# FERL reward comparison", "", "| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for spec in a.task:
        task, known, unknown, demos = [*spec.split("|", 3), "", "", ""][:4]
        report = json.loads((runs / f"task{task}" / "report" / "report.json").read_text())
        methods = report["methods"]
        cells = [
            f"task {task}",
            known,
            unknown,
            demos,
            _curve(methods, "FERL"),
            _curve(methods, "ME-IRL"),
            _regret(methods, "FERL"),
            _regret(methods, "ME-IRL"),
            _verdicts(report["hypotheses"]),
        ]
        link = f"task{task}/report/report.html"
        rows.append(
            "<tr>"
            + f"<td><a href='{link}'>{html.escape(cells[0])}</a></td>"
            + "".join(f"<td>{html.escape(c)}</td>" for c in cells[1:])
            + "</tr>"
        )
        md.append("| " + " | ".join([f"[{cells[0]}]({link})", *cells[1:]]) + " |")
    page = (
        "<!doctype html><meta charset='utf-8'><title>FERL reward comparison</title>"
        "<style>body{font-family:sans-serif}td,th{border:1px solid #ccc;padding:4px;vertical-align:top}"
        "table{border-collapse:collapse}</style><h1>FERL vs ME-IRL rewards</h1>"
        "<p>Reward MSE between min-max normalised learned and true costs on uniform test states, by number of "
        "traces (FERL) or demonstrations (ME-IRL), mean ± standard error over seeds; regret of the plans under "
        "the rewards with the most data (0 = best plan known, 1 = straight line). The hypotheses are checked "
        "on these numbers and reported whichever way they come out.</p>"
        "<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>" + "".join(rows) + "</table>\n"
    )
    from ferlctl.artefacts import atomic_path  # the index is an output like any other: written whole or not at all

    for path, text in ((Path(a.output), page), (Path(a.output).with_suffix(".md"), "\n".join(md) + "\n")):
        with atomic_path(path) as tmp:
            tmp.write_text(text)
    print(f"index: {a.output}")


if __name__ == "__main__":
    main()
