"""The reward comparison's report.html (the paper's Sec. 4 figures): reward MSE against the amount of data
per method (mean and standard error over seeds), reward maps of the ground truth and of each method's
median reward on the test states, and the behaviour regret of the induced plans; then every number.

Colours follow the paper: FERL orange, ME-IRL gray.
"""

from __future__ import annotations

import html
import json
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.evaluate.maps import MapScene
from ferlctl.evaluate.pages import shell
from ferlctl.evaluate.pages.figures import LEARNED, img, png, pyplot
from ferlctl.evaluate.pages.markup import code, input_rows, stage_facts, table
from ferlctl.evaluate.pages.numbers import mean_se, number
from ferlctl.evaluate.rewards import FERL, MEIRL

if TYPE_CHECKING:
    from ferlctl.evaluate.rewards import RewardStudy, Scored
    from ferlctl.kinematics.states import States

COLOURS = {FERL: LEARNED, MEIRL: "dimgray"}
OTHER_COLOURS = ("tab:blue", "tab:purple", "tab:green", "tab:brown")


def _colour(method: str, order: list[str]) -> str:
    return COLOURS.get(method) or OTHER_COLOURS[[m for m in order if m not in COLOURS].index(method) % 4]


def _methods(study: RewardStudy) -> list[str]:
    return list(dict.fromkeys(s.described.method for s in study.scored))


def median_rewards(study: RewardStudy) -> dict[str, Scored]:
    """Per method, the reward with the median MSE among those with the most data (the one the maps show)."""
    chosen = {}
    for method in _methods(study):
        mine = [s for s in study.scored if s.described.method == method]
        most = max(s.described.amount or 0 for s in mine)
        top = sorted((s for s in mine if (s.described.amount or 0) == most), key=lambda s: s.mse)
        chosen[method] = top[(len(top) - 1) // 2]
    return chosen


def mse_figure(study: RewardStudy) -> str:
    """Reward MSE against the number of traces (FERL) or demonstrations (ME-IRL): mean ± SE, seeds as dots."""
    plt = pyplot()
    figure, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    order = _methods(study)
    for method in order:
        summary = study.document["methods"][method]["mse"]
        amounts = sorted(int(n) for n in summary if n.isdigit())
        if not amounts:
            continue
        colour = _colour(method, order)
        means = [summary[str(n)]["mean"] for n in amounts]
        sems = [summary[str(n)]["sem"] for n in amounts]
        ax.errorbar(amounts, means, yerr=sems, fmt="o-", color=colour, capsize=4, label=f"{method} (mean ± SE)")
        dots = np.array([(r.described.amount or 0, r.mse) for r in study.scored if r.described.method == method])
        ax.scatter(dots[:, 0], dots[:, 1], color=colour, alpha=0.3, s=12, zorder=1)
    ax.set_xticks(sorted({s.described.amount for s in study.scored if s.described.amount is not None}))
    ax.set_xlabel("number of traces (FERL) or demonstrations (ME-IRL), N")
    ax.set_ylabel("reward MSE to ground truth")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=9)
    return png(figure)


def _title(method: str, scored: Scored) -> str:
    """'FERL, N = 10, seed 3 (median MSE 0.021)', leaving out what the reward does not record."""
    d = scored.described
    facts = (
        [method]
        + ([f"N = {d.amount}"] if d.amount is not None else [])
        + ([f"seed {d.seed}"] if d.seed is not None else [])
    )
    return f"{', '.join(facts)} (MSE {number(scored.mse)})"


def maps_figure(scene: MapScene, study: RewardStudy, medians: dict[str, Scored]) -> str:
    """Ground truth and each method's median reward, min-max normalised cost averaged per cell."""
    plt = pyplot()
    panels = [("ground truth", study.truth)] + [(_title(method, s), s.costs) for method, s in medians.items()]
    figure, axes = plt.subplots(1, len(panels), figsize=(4.3 * len(panels) + 1.2, 4.8), constrained_layout=True)
    axes = np.atleast_1d(axes)
    for ax, (title, values) in zip(axes, panels, strict=True):
        image = scene.draw(ax, values)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(scene.plane.labels[0])
        ax.set_ylabel(scene.plane.labels[1])
    figure.colorbar(image, ax=axes, shrink=0.9, label="cost, min-max normalised; mean per cell (grey: no test state)")
    return png(figure)


def behaviour_figure(study: RewardStudy) -> str:
    """Mean regret of the induced plans per method (± SE over rewards), each reward as a dot."""
    plt = pyplot()
    order = [m for m in _methods(study) if study.document["methods"][m]["behaviour"]]
    figure, ax = plt.subplots(figsize=(5.2, 4.0), constrained_layout=True)
    for i, method in enumerate(order):
        regret = study.document["methods"][method]["behaviour"]["regret"]
        colour = _colour(method, _methods(study))
        ax.bar(i, regret["mean"], yerr=regret["sem"], color=colour, alpha=0.75, capsize=6)
        dots = [
            s.behaviour.summary()["regret_mean"]
            for s in study.scored
            if s.described.method == method and s.behaviour is not None
        ]
        ax.scatter([i] * len(dots), dots, color="black", s=12, zorder=3)
    if study.ground_truth_behaviour is not None:
        own = study.ground_truth_behaviour.summary()["regret_mean"]
        if own is not None:
            ax.axhline(own, color="tab:green", linestyle="--", label="ground truth's own plans")
            ax.legend(fontsize=9)
    ax.set_xticks(range(len(order)), order)
    ax.set_ylabel("regret (0 = best plan known, 1 = straight line)")
    ax.set_ylim(bottom=0)
    return png(figure)


def _verdicts(document: dict[str, Any]) -> str:
    """The paper's hypotheses checked on these numbers, said plainly whichever way they come out."""
    found = document["hypotheses"]
    if not found:
        return '<p class="note">H4/H5 need both FERL and ME-IRL rewards at a common amount of data.</p>'
    h4, h5 = found["H4_reward_mse"], found["H5_standard_error"]
    items = [
        "<b>H4, reward accuracy:</b> FERL's mean reward MSE is below ME-IRL's at "
        + (
            f'<span class="good">every N compared ({", ".join(map(str, h4["amounts"]))})</span>.'
            if h4["holds"]
            else f'<span class="bad">not every N: it is not at N = {", ".join(map(str, h4["fails_at"]))}</span>.'
        ),
        f"<b>H5, sensitivity to the input:</b> at N = {h5['amount']} the standard error over seeds is "
        f"{number(h5['ferl_sem'])} for FERL and {number(h5['meirl_sem'])} for ME-IRL: "
        + ('<span class="good">holds</span>.' if h5["holds"] else '<span class="bad">does not hold</span>.'),
    ]
    if "H4_behaviour" in found:
        b = found["H4_behaviour"]
        items.append(
            f"<b>H4, behaviour:</b> mean regret {number(b['ferl_regret'])} (FERL) vs "
            f"{number(b['meirl_regret'])} (ME-IRL): "
            + ('<span class="good">holds</span>.' if b["holds"] else '<span class="bad">does not hold</span>.')
        )
    return "<ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul>"


def _summarytable(document: dict[str, Any]) -> str:
    rows = []
    for method, entry in document["methods"].items():
        for amount, mse in entry["mse"].items():
            rows.append([html.escape(method), html.escape(amount), str(mse["n"]), mean_se(mse)])
    return table(["method", "N", "rewards (seeds)", "reward MSE"], rows, "numbers")


def _behaviourtable(document: dict[str, Any]) -> str:
    rows = []
    for method, entry in document["methods"].items():
        if entry["behaviour"]:
            b = entry["behaviour"]
            amounts = ", ".join(map(str, b["amounts"]))
            rows.append([html.escape(method), amounts, str(b["regret"]["n"]), mean_se(b["regret"])])
    own = document["ground_truth_behaviour"]
    if own and own["regret_mean"] is not None:
        rows.append(["ground truth (its own plans)", "-", "1", number(own["regret_mean"])])
    return table(["method", "N", "rewards", "mean regret"], rows, "numbers")


def _rewardstable(document: dict[str, Any]) -> str:
    rows = []
    for r in document["rewards"]:
        b = r["behaviour"]
        rows.append(
            [
                code(r["path"]),
                html.escape(r["method"]),
                str(r["amount"]) if r["amount"] is not None else "-",
                str(r["seed"]) if r["seed"] is not None else "-",
                number(r["reward_mse"]),
                number(b["regret_mean"]) if b and b["regret_mean"] is not None else "-",
                f"{b['pairs_counted']}/{b['pairs']}" if b else "-",
                f"{b['table_held']}/{b['pairs']}" if b else "-",
            ]
        )
    head = ["reward", "method", "N", "seed", "reward MSE", "mean regret", "pairs counted", "table held"]
    return table(head, rows, "numbers")


def _provenance(document: dict[str, Any]) -> str:
    prov = document["provenance"]
    return table(None, stage_facts(prov), "facts") + table(["input", "sha256"], input_rows(prov), "facts")


def build_reward_page(study: RewardStudy, testset: States, plane_of: str) -> str:
    """Draw the figures and render the page."""
    document = study.document
    medians = median_rewards(study)
    figures = {
        "mse": mse_figure(study),
        "maps": maps_figure(MapScene.of(plane_of, testset), study, medians),
    }
    if any(entry["behaviour"] for entry in document["methods"].values()):
        figures["behaviour"] = behaviour_figure(study)
    behaviour = (
        f"""<h2>Behaviour: plans under each reward, scored by the ground truth</h2>
<figure id="behaviour">{img(figures["behaviour"], "regret of the induced plans per method")}
<figcaption>Mean regret over the pairs per reward (dots) and per method (bars, ± SE). The paper's ratio of rewards
to the ground truth's flips sign when costs are negative (the table feature is the EE height), so regret measures
the plan against the straight line and the best plan known for the pair instead.</figcaption></figure>
{_behaviourtable(document)}"""
        if "behaviour" in figures
        else ""
    )
    body = f"""<h1>Rewards vs ground truth: {len(study.scored)} reward(s) on {len(testset.x)} test states</h1>
<h2>The paper's hypotheses on these numbers</h2>
{_verdicts(document)}
<h2>Reward accuracy against the amount of data</h2>
<figure id="mse">{img(figures["mse"], "reward MSE against the number of traces or demonstrations")}
<figcaption>{html.escape(document["reward_mse"])}; mean and standard error over seeds, each seed a dot.
</figcaption></figure>
{_summarytable(document)}
<h2>Reward maps (the paper's visual comparison)</h2>
<figure id="maps">{img(figures["maps"], "ground truth and median rewards on a 2-D projection")}
<figcaption>Per method, the reward with the median MSE among those with the most data; projection of the
<code>{html.escape(plane_of)}</code> feature's figure. Low (blue) is cheap, high (yellow) costly.</figcaption></figure>
{behaviour}
<h2>Every reward</h2>
{_rewardstable(document)}
<h2>Provenance</h2>
{_provenance(document)}
<details><summary>report.json</summary><pre>{html.escape(json.dumps(document, indent=1))}</pre></details>
"""
    return shell.page("ferlctl reward report", body, figures=len(figures))
