"""The belief report (the folder ``correct`` writes on request): per push, beta-hat per feature beside the
paper's belief over (theta, beta), as report.json and a self-contained report.html, drawn from the steps
``correct`` returns."""

from __future__ import annotations

import html
import json
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.evaluate.pages import output, shell
from ferlctl.evaluate.pages.figures import img, png, pyplot
from ferlctl.evaluate.pages.markup import table
from ferlctl.evaluate.pages.numbers import number

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.reward.steps import PushBelief, Step

REPORT_SCHEMA = "ferlctl.corrections-report"


def report_document(steps: list[Step], record: dict[str, Any]) -> dict[str, Any]:
    """Per push: the features judged, beta-hat and the belief (and both again after an expansion)."""
    pushes = []
    for i, step in enumerate(steps):
        entry: dict[str, Any] = {"push": i, "expanded": step.expanded, "weights_after": step.after}
        entry["judged"] = [b.document() for b in step.beliefs]
        pushes.append(entry)
    return {"schema": REPORT_SCHEMA, "schema_version": 1, "pushes": pushes, "provenance": record}


def belief_figure(judged: PushBelief, title: str) -> str:
    """Left: beta-hat per feature against the threshold and E[beta]; right: the belief's P(beta), log axes."""
    figure, (left, right) = pyplot().subplots(1, 2, figsize=(9.0, 3.0))
    floor = 1e-3
    left.bar(judged.names, np.clip(judged.beta_hat, floor, 1e4), color="tab:orange")
    left.axhline(judged.threshold, color="black", lw=1, ls="--", label=f"threshold {number(judged.threshold)}")
    left.axhline(
        judged.belief.beta_mean, color="tab:blue", lw=1.5, label=f"belief E[beta] {number(judged.belief.beta_mean)}"
    )
    left.set_yscale("log")
    left.set_ylabel("beta-hat (authors' closed form)")
    left.legend(fontsize=8, loc="upper right")
    right.plot(judged.belief.betas, judged.belief.beta_marginal, "o-", color="tab:blue")
    right.axvline(judged.threshold, color="black", lw=1, ls="--")
    right.set_xscale("log")
    right.set_xlabel("beta")
    right.set_ylabel("P(beta | push)")
    right.set_ylim(0, 1)
    figure.suptitle(title, fontsize=10)
    return png(figure)


def _judgement(push: int, step: Step, judged: PushBelief) -> str:
    """One judgement of a push: the verdicts, the figure, the numbers of both estimates per feature."""
    stage = "with the learned feature" if len(judged.names) > len(step.beliefs[0].names) else "robot's features"
    rows = [
        [html.escape(n), number(b), number(m), number(h)]
        for n, b, m, h in zip(judged.names, judged.beta_hat, judged.belief.theta_mean, judged.human, strict=True)
    ]
    verdicts = (
        f"beta-hat: {'explained' if (judged.beta_hat >= judged.threshold).any() else 'unexplained'}; "
        f"belief: E[beta] = {number(judged.belief.beta_mean)}, "
        f"{'explained' if judged.explained else 'unexplained'} ({len(judged.samples)} samples)"
    )
    figure = belief_figure(judged, f"push {push}, {stage}")
    return (
        f"<h2>Push {push}: {html.escape(stage)}</h2><p>{html.escape(verdicts)}</p>"
        + img(figure, f"beta-hat and P(beta) of push {push}")
        + table(["feature", "beta-hat", "E[theta] (simplex)", "Phi(tau_H)"], rows)
    )


def report_html(steps: list[Step], document: dict[str, Any]) -> str:
    """One self-contained page: per push a figure and the numbers of both estimates."""
    sections = [_judgement(i, step, judged) for i, step in enumerate(steps) for judged in step.beliefs]
    data = html.escape(json.dumps(document, sort_keys=True))
    body = (
        "<h1>Corrections: beta-hat and the belief over (theta, beta)</h1>"
        "<p>beta-hat per feature is the authors' closed form (the cheapest push changing that feature as much); "
        "the belief is the paper's Bayesian update on a (beta, theta) grid, its partition function over one "
        "planned trajectory per grid theta and the pushed one.</p>"
        + "".join(sections)
        + f"<details><summary>report.json</summary><pre>{data}</pre></details>"
    )
    return shell.page("Corrections: beta-hat and the belief", body, figures=len(sections))


def write_report(directory: Path, steps: list[Step], record: dict[str, Any]) -> None:
    """report.json and report.html in ``directory``, written atomically as one folder."""
    document = report_document(steps, record)
    output.write_report(directory, document, report_html(steps, document))
