"""The index page of the reward comparison: one row per task, linking its report, with the reward MSE
by N per method (mean +- s.e. over seeds), the regrets and the paper's H4/H5 as they came out."""

from __future__ import annotations

import argparse
import html
import json
from pathlib import Path

from ferlctl.evaluate.pages import shell
from ferlctl.evaluate.pages.markup import table
from ferlctl.evaluate.pages.numbers import mean_se
from ferlctl.evaluate.pages.output import write_page


def _curve(methods: dict, method: str) -> str:
    entry = methods.get(method)
    if not entry:
        return "-"
    points = sorted(entry["mse"].items(), key=lambda kv: int(kv[0]) if kv[0].isdigit() else -1)
    return "; ".join(f"{n}: {mean_se(m)}" for n, m in points)


def _regret(methods: dict, method: str) -> str:
    entry = methods.get(method) or {}
    b = entry.get("behaviour")
    return mean_se(b["regret"]) if b else "-"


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
        rows.append([f'<a href="{link}">{html.escape(cells[0])}</a>', *(html.escape(c) for c in cells[1:])])
        md.append("| " + " | ".join([f"[{cells[0]}]({link})", *cells[1:]]) + " |")
    body = (
        "<h1>FERL vs ME-IRL rewards</h1>"
        "<p>Reward MSE between min-max normalised learned and true costs on uniform test states, by number of "
        "traces (FERL) or demonstrations (ME-IRL), mean ± standard error over seeds; regret of the plans under "
        "the rewards with the most data (0 = best plan known, 1 = straight line). The hypotheses are checked "
        "on these numbers and reported whichever way they come out.</p>" + table(head, rows, "facts")
    )
    # the index is an output like any other: written whole or not at all
    write_page(Path(a.output), shell.page("FERL reward comparison", body, figures=0))
    write_page(Path(a.output).with_suffix(".md"), "\n".join(md) + "\n")
    print(f"index: {a.output}")


if __name__ == "__main__":
    main()
