"""The paper's Bayesian belief over (theta, beta) for a push, beside the authors' beta-hat, and its report.

For one push the robot asks whether its features explain tau_H (the executed plan deformed by the push's
first torque sample, as beta-hat uses). The belief b(theta, beta) propto P(tau_H | theta, beta) on a grid:
beta in the paper's {0.01, ..., 100}, theta on a simplex grid over the reward's state features, and the
partition function over sample trajectories: one plan per grid theta (the same start and goal, weights
scaled to the reward's total so they trade off against efficiency like the robot's own plan), planned
together in one batch, the executed plan tau, and tau_H itself (as the authors' ``demo_learner``).
E[beta] below the threshold says what beta-hat below it says: the features cannot explain the push.
"""

from __future__ import annotations

import base64
import html
import io
import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.planning.optimizer import Solver
from ferlctl.reward.confidence import BETAS, Belief, belief, simplex_grid
from ferlctl.reward.corrections import FeatureSums, deform

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.planning.optimizer import Planner
    from ferlctl.reward.confidence import Confidence
    from ferlctl.reward.correct import Step

REPORT_SCHEMA = "ferlctl.corrections-report"


@dataclass(frozen=True)
class BeliefGrid:
    """The belief's grid: beta values, theta on the simplex in steps of 1 / ``divisions``, the samples' solver."""

    betas: tuple[float, ...] = BETAS
    divisions: int = 4
    solver: Solver = field(default_factory=Solver)


@dataclass
class PushBelief:
    """The belief after one push over the features ``names`` (the reward's state terms) and beta-hat beside it."""

    names: list[str]
    belief: Belief
    beta_hat: np.ndarray  # per feature, reward term order restricted to ``names``
    threshold: float
    human: np.ndarray  # Phi(tau_H) (k,)
    samples: np.ndarray  # Phi of the samples (T + 1, k): the plans of the grid, then the executed plan
    scale: float

    @property
    def explained(self) -> bool:
        """The belief's verdict: E[beta] at or above the threshold."""
        return self.belief.beta_mean >= self.threshold

    def document(self) -> dict[str, Any]:
        """The JSON form of the comparison."""
        b = self.belief
        return {
            "features": self.names,
            "beta_hat": dict(zip(self.names, map(float, self.beta_hat), strict=True)),
            "beta_hat_explained": bool((self.beta_hat >= self.threshold).any()),
            "belief_explained": self.explained,
            "threshold": self.threshold,
            "betas": b.betas.tolist(),
            "beta_marginal": b.beta_marginal.tolist(),
            "beta_mean": b.beta_mean,
            "beta_map": float(b.betas[int(b.beta_marginal.argmax())]),
            "thetas": b.thetas.tolist(),
            "theta_marginal": b.theta_marginal.tolist(),
            "theta_mean": dict(zip(self.names, map(float, b.theta_mean), strict=True)),
            "samples": len(self.samples),
            "sample_scale": self.scale,
            "phi_human": dict(zip(self.names, map(float, self.human), strict=True)),
        }


def push_belief(
    planner: Planner,
    waypoints: torch.Tensor,
    row: torch.Tensor,
    torque: torch.Tensor,
    verdict: Confidence,
    grid: BeliefGrid,
) -> PushBelief:
    """The belief over ``planner``'s reward features for the deformation of ``waypoints`` (N, J) by one torque
    sample (J,) along ``row`` (N,); the grid's samples are planned in one batch between the plan's ends."""
    sums = FeatureSums(planner)
    names = [n for n in sums.names if n in planner.cost.state_names]
    columns = [sums.names.index(n) for n in names]
    order = [planner.cost.state_names.index(n) for n in names]
    thetas = simplex_grid(len(names), grid.divisions)
    weights = {t.name: abs(t.weight) for t in planner.reward.terms}
    scale = sum(weights[n] for n in names) or 1.0
    planned = np.zeros((len(thetas), len(planner.cost.state_names)))
    planned[:, order] = scale * thetas
    ends = waypoints.numpy()[[0, -1]]
    starts, goals = np.repeat(ends[:1], len(thetas), 0), np.repeat(ends[1:], len(thetas), 0)
    samples = planner.plan(starts, goals, grid.solver, weights=planned).waypoints
    with torch.no_grad():
        human = sums(deform(waypoints, row.unsqueeze(0), torque.unsqueeze(0))[0]).numpy()[columns]
        trajectories = torch.cat([torch.as_tensor(samples, dtype=waypoints.dtype), waypoints.unsqueeze(0)])
        phi = sums(trajectories).numpy()[:, columns]
    posterior = belief(human, phi, thetas, grid.betas)
    hat = verdict.beta[[verdict.names.index(n) for n in names]]
    return PushBelief(names, posterior, hat, verdict.threshold, human, phi, float(scale))


# ---- the report (--report DIR): report.json and report.html ---- #


def report_document(steps: list[Step], record: dict[str, Any]) -> dict[str, Any]:
    """Per push: the features judged, beta-hat and the belief (and both again after an expansion)."""
    pushes = []
    for i, step in enumerate(steps):
        entry: dict[str, Any] = {"push": i, "expanded": step.expanded, "weights_after": step.after}
        entry["judged"] = [b.document() for b in step.beliefs]
        pushes.append(entry)
    return {"schema": REPORT_SCHEMA, "schema_version": 1, "pushes": pushes, "provenance": record}


def _png(figure: Any) -> str:
    """A matplotlib figure as base64 PNG, closed afterwards."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100, bbox_inches="tight")
    plt.close(figure)
    return base64.b64encode(buffer.getvalue()).decode()


def belief_figure(judged: PushBelief, title: str) -> str:
    """Left: beta-hat per feature against the threshold and E[beta]; right: the belief's P(beta), log axes."""
    import matplotlib as mpl

    mpl.use("Agg")
    import matplotlib.pyplot as plt

    figure, (left, right) = plt.subplots(1, 2, figsize=(9.0, 3.0))
    floor = 1e-3
    left.bar(judged.names, np.clip(judged.beta_hat, floor, 1e4), color="tab:orange")
    left.axhline(judged.threshold, color="black", lw=1, ls="--", label=f"threshold {judged.threshold:g}")
    left.axhline(
        judged.belief.beta_mean, color="tab:blue", lw=1.5, label=f"belief E[beta] {judged.belief.beta_mean:.3g}"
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
    return _png(figure)


def _table(head: list[str], rows: list[list[str]]) -> str:
    cells = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><tr>{cells}</tr>{body}</table>"


def report_html(steps: list[Step], document: dict[str, Any]) -> str:
    """One self-contained page: per push a figure and the numbers of both estimates."""
    sections = []
    for i, step in enumerate(steps):
        for judged in step.beliefs:
            stage = "with the learned feature" if len(judged.names) > len(step.beliefs[0].names) else "robot's features"
            mean = judged.belief.theta_mean
            rows = [
                [n, f"{b:.3g}", f"{m:.2f}", f"{h:.3g}"]
                for n, b, m, h in zip(judged.names, judged.beta_hat, mean, judged.human, strict=True)
            ]
            verdicts = (
                f"beta-hat: {'explained' if (judged.beta_hat >= judged.threshold).any() else 'unexplained'}; "
                f"belief: E[beta] = {judged.belief.beta_mean:.3g}, "
                f"{'explained' if judged.explained else 'unexplained'} ({len(judged.samples)} samples)"
            )
            figure = belief_figure(judged, f"push {i}, {stage}")
            sections.append(
                f"<h2>Push {i}: {html.escape(stage)}</h2><p>{html.escape(verdicts)}</p>"
                f'<img alt="beta-hat and P(beta) of push {i}" src="data:image/png;base64,{figure}">'
                + _table(["feature", "beta-hat", "E[theta] (simplex)", "Phi(tau_H)"], rows)
            )
    style = "body{font-family:sans-serif;max-width:60em;margin:auto}td,th{padding:2px 8px;text-align:right}"
    data = html.escape(json.dumps(document, sort_keys=True))
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>Corrections: beta-hat and the belief</title>"
        f"<style>{style}</style></head><body><h1>Corrections: beta-hat and the belief over (theta, beta)</h1>"
        "<p>beta-hat per feature is the authors' closed form (the cheapest push changing that feature as much); "
        "the belief is the paper's Bayesian update on a (beta, theta) grid, its partition function over one "
        "planned trajectory per grid theta and the pushed one.</p>"
        + "".join(sections)
        + f"<details><summary>report.json</summary><pre>{data}</pre></details></body></html>"
    )


def write_report(directory: Path, steps: list[Step], record: dict[str, Any]) -> None:
    """report.json and report.html in ``directory``, written atomically as one folder."""
    from ferlctl.artefacts import atomic_directory, write_json

    document = report_document(steps, record)
    page = report_html(steps, document)
    with atomic_directory(directory) as target:
        write_json(target / "report.json", document)
        (target / "report.html").write_text(page)
