"""The feature report (``evaluate``): report.html, one self-contained page (PNG figures, a canvas 3-D viewer, no
network) with every number of report.json, rendered from :func:`ferlctl.evaluate.scoring.score`.

Every figure shows the member with the median MSE of each trace count (or all members), never the
best one, and every score stands next to the constant predictors it has to beat.
"""

from __future__ import annotations

import html
import json
import platform
from dataclasses import dataclass
from importlib import resources
from importlib.metadata import version
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.evaluate.feature_figures import curve_figure, loss_figure, members_figure, projection_figure, view3d_data
from ferlctl.evaluate.maps import GRID, MapScene, scene_objects
from ferlctl.evaluate.metrics import best_constant, loses_to_constant
from ferlctl.evaluate.pages import shell
from ferlctl.evaluate.pages.figures import img
from ferlctl.evaluate.pages.markup import code, input_rows, parameters, sha, stage_facts, table
from ferlctl.evaluate.pages.numbers import mean_se, number, times
from ferlctl.evaluate.pages.output import write_report as write_pair
from ferlctl.evaluate.scoring import by_traces, constant_warnings, contradiction_notes, median_member, score
from ferlctl.progress import SILENT

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.evaluate.scoring import FeatureResult, Projection, Scored
    from ferlctl.kinematics.states import States
    from ferlctl.progress import Progress


def _verdict(mse: float, mse_zero: float, mse_mean: float) -> str:
    """'worse than predicting 0 (0.0031)' in red, or how many times lower than the best constant."""
    name, bar = best_constant(mse_zero, mse_mean)
    if mse > bar:
        return f'<span class="bad">worse than {name} ({number(bar)})</span>'
    return f'<span class="good">{times(bar / mse)} lower than {name}</span>' if mse > 0 else "exact"


def summary_table(summary: dict[str, Any], groups: dict[int, list[FeatureResult]], above_distinct: bool) -> str:
    """Per trace count: mean ± standard error over members, the constant predictors, the verdict beside them; then
    the balanced MSE and its constants in a second table, so that each fits a 1400 px window."""
    head = ["traces", "members", "MSE", "MSE_norm"]
    head += ["MSE_norm, EE above table"] if above_distinct else []
    head += ["MSE predicting 0", "MSE predicting mean", "vs constant (mean MSE)", "members worse than constant"]
    rows, balanced = [], []
    for n, members in groups.items():
        g = summary[str(n)]["all"]
        row = [str(n), str(len(members)), mean_se(g["mse"]), mean_se(g["mse_norm"])]
        row += [mean_se(summary[str(n)]["above_table"]["mse_norm"])] if above_distinct else []
        losers = sum(loses_to_constant(r.scores["all"]) for r in members)
        row += [
            number(g["mse_zero"]["mean"]),
            number(g["mse_mean"]["mean"]),
            _verdict(g["mse"]["mean"], g["mse_zero"]["mean"], g["mse_mean"]["mean"]),
            f'<span class="{"bad" if losers else "good"}">{losers} of {len(members)}</span>',
        ]
        rows.append(row)
        balanced.append(
            [
                str(n),
                str(len(members)),
                mean_se(g["mse_balanced"]),
                number(g["mse_balanced_zero"]["mean"]),
                number(g["mse_balanced_mean"]["mean"]),
            ]
        )
    balanced_head = ["traces", "members", "balanced MSE", "balanced, predicting 0", "balanced, predicting mean"]
    return table(head, rows) + table(balanced_head, balanced)


def features_table(
    groups: dict[int, list[FeatureResult]], medians: dict[int, FeatureResult], above_distinct: bool
) -> str:
    """Every member: its scores and how it compares with the constant predictors."""
    head = ["feature", "seed", "traces", "subspace", "MSE", "MSE_norm"]
    head += ["MSE_norm, EE above table"] if above_distinct else []
    head += ["vs constant", "balanced MSE"]
    shown = {id(r) for r in medians.values()}
    rows = []
    for members in groups.values():
        for result in members:
            m, doc = result.scores["all"], result.feature.document
            mark = ' <span class="tag">median, shown in the figures</span>' if id(result) in shown else ""
            row = [
                f"<code>{html.escape(str(result.feature.path))}</code>{mark}",
                str(result.seed),
                str(result.traces),
                html.escape("+".join(doc["subspace"]["groups"])),
                number(m["mse"]),
                number(m["mse_norm"]),
            ]
            row += [number(result.scores["above_table"]["mse_norm"])] if above_distinct else []
            row += [_verdict(m["mse"], m["mse_zero"], m["mse_mean"]), number(m["mse_balanced"])]
            rows.append(row)
    return table(head, rows, "numbers")


def provenance_tables(report: dict[str, Any], testset: States, results: list[FeatureResult]) -> str:
    """Readable provenance: this evaluation, its inputs with hashes, the test set, each ensemble's training."""
    prov = report["provenance"]
    software = ", ".join(f"{p} {version(p)}" for p in ("numpy", "torch", "matplotlib"))
    facts = [*stage_facts(prov), ["software", html.escape(f"Python {platform.python_version()}, {software}")]]
    tests = testset.meta.get("testset", {})
    robot = testset.meta["states"]["robot"]
    objects = "; ".join(f"{html.escape(n)} {code(np.round(p, 3).tolist())}" for n, p in scene_objects(testset).items())
    test_facts = [
        ["states", str(len(testset.x))],
        ["draw", parameters(tests)],
        ["robot", f"{html.escape(robot['name'])} ({html.escape(robot['source'])}), EE {code(robot['ee_frame'])}"],
        ["scene objects (m)", objects or "none"],
        ["made by", f"ferlctl {html.escape(str(testset.meta.get('provenance', {}).get('ferlctl_version', '?')))}"],
    ]
    trainings: dict[str, list[FeatureResult]] = {}
    for result in results:
        key = json.dumps(result.feature.document.get("provenance", {}), sort_keys=True)
        trainings.setdefault(key, []).append(result)
    training_rows = []
    for key, members in trainings.items():
        p = json.loads(key)
        sources = "<br>".join(f"{code(i['path'])} {sha(i['sha256'])}" for i in p.get("inputs", []))
        training_rows.append(
            [
                "<br>".join(
                    f"{code(str(r.feature.path))}: {', '.join(map(str, r.feature.document['traces']['ids']))}"
                    for r in members
                ),
                sources or "unrecorded",
                parameters(p.get("parameters", {})),
                html.escape(str(p.get("ferlctl_version", "?"))),
            ]
        )
    return (
        "<h3>This evaluation</h3>"
        + table(None, facts, "facts")
        + "<h3>Inputs</h3>"
        + table(["path", "sha256"], input_rows(prov), "facts")
        + "<h3>Test set</h3>"
        + table(None, test_facts, "facts")
        + "<h3>Training of the features</h3>"
        + table(["features: trace ids", "trained on (sha256)", "parameters", "ferlctl"], training_rows, "facts")
    )


@dataclass
class Page:
    """Everything the page shows besides report.json's numbers."""

    report: dict[str, Any]
    testset: States
    results: list[FeatureResult]
    groups: dict[int, list[FeatureResult]]
    medians: dict[int, FeatureResult]
    above_distinct: bool
    figures: dict[str, str]
    view3d: dict[str, Any]
    plane: Projection


def _paper_comparison(page: Page) -> str:
    """How these figures relate to the paper's Fig. 3-5, and where they differ on purpose."""
    gt = page.report["ground_truth"]
    plane = {"table": "yz plane", "coffee": "EE x-axis on the xz plane"}.get(gt, "xy plane")
    seeds = ", ".join(f"{len(m)} at N = {n}" for n, m in page.groups.items())
    items = [
        f"<b>Projections (paper Fig. 4).</b> Same plane ({plane}), same averaging per grid cell, same blue-to-yellow "
        "scale, fixed to [0, 1] for ground truth and learned alike so colours compare across panels. Differences: "
        "the extent covers every test state and the scene objects, which are marked (the paper leaves them out); "
        "empty cells are grey, not white (the paper's 'artifact of sampling'); equal axis scales in metres; and "
        "the learned panel is the member with the median MSE, with all members shown below it, where the paper "
        "does not say which of its runs it shows.",
        "<b>3-D view (paper Fig. 3).</b> The paper colours all 10,000 test states by the learned value with the "
        f"training traces drawn in; here a fixed sample of {len(page.view3d['points'])} of "
        f"{page.view3d['total']} states is drawn so the view can rotate, with ground truth as a colouring to "
        "compare against and low values faint so that high values are not hidden.",
        f"<b>MSE_norm vs N (paper Fig. 5).</b> Same measure: mean and standard error of MSE_norm across seeds (orange) "
        f"against random (gray, 1 by definition). Seeds: {seeds}, where the paper uses 10. Differences: a log "
        "MSE_norm axis (the paper's is linear), so that good features and the constant predictor, all squeezed "
        "against 0 on a linear axis, can be told apart; each member as a dot; and the best constant predictor on "
        "the same normalisation, since a low MSE_norm does not imply a useful feature.",
    ]
    return "<ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul>"


def _curve_section(page: Page) -> str:
    """The MSE_norm-vs-N figure, or why there is none."""
    if "curve" in page.figures:
        return (
            f"<figure>{img(page.figures['curve'], 'MSE_norm vs number of traces')}<figcaption>MSE_norm vs number "
            "of training traces N: mean ± standard error over members; dots: members.</figcaption></figure>"
        )
    (n,) = page.groups
    return (
        f'<p class="note" id="no-curve">No MSE_norm-vs-N figure: every feature here was trained on {n} traces, and a '
        "curve needs at least two trace counts. Evaluate features learned with several values of `traces` together "
        "to draw it.</p>"
    )


def render(page: Page) -> str:
    """The HTML page: a strict content security policy (no network), error and load flags on <body> for tests."""
    report = page.report
    gt = html.escape(report["ground_truth"])
    clip = "clipped to [0, 1]" if report["clip"] else "not clipped"
    t = report["testset"]
    above = (
        f"{t['above_table']} with the end effector above the table"
        if page.above_distinct
        else "all with the end effector above the table, so no separate above-table scores"
    )
    warnings = constant_warnings(report, number)
    warning_block = (
        '<div class="warning" id="constant-warning"><b>Loses to a constant predictor.</b><ul>'
        + "".join(f"<li>{html.escape(w)}</li>" for w in warnings)
        + "</ul></div>"
        if warnings
        else ""
    )
    notes = contradiction_notes(report)
    notes_block = (
        '<div class="note" id="contradictions"><b>Imperfect traces.</b> Each member\'s traces were checked against '
        "each other by networks trained without them (k-fold): a trace whose start scores above the others' ends, "
        "whose end scores below their starts, or that runs the wrong way contradicts them.<ul>"
        + "".join(f"<li>{html.escape(n)}</li>" for n in notes)
        + "</ul></div>"
        if notes
        else ""
    )
    shown = "; ".join(
        f"{n} traces: {code(str(r.feature.path))} (MSE {number(r.scores['all']['mse'])}, "
        f"median of {len(page.groups[n])})"
        for n, r in page.medians.items()
    )
    if page.plane.position_axes:
        landmarks = "Crosses: the scene objects; dashed line: the table (z = 0) where the plane shows z."
        orientation = ""
    else:
        landmarks = "Arrow: the cup upright, as in the paper."
        orientation = (
            " This feature depends on the EE orientation, not its position, so colours mix here: the 2-D "
            "projection above is the informative view."
        )
    view = json.dumps(page.view3d, separators=(",", ":")).replace("</", "<\\/")
    script = resources.files("ferlctl.evaluate").joinpath("view3d.js").read_text()
    body = f"""<h1>Learned features vs ground truth <code>{gt}</code></h1>
<p class="note">{len(report["features"])} feature(s) on {t["states"]} test states ({above}). Learned values {clip}.
MSE_norm = MSE / mean MSE of 10 untrained networks normalised on the same training states (1 = random, as in the
paper). A feature must also beat the constant predictors (always 0, always the test-set mean): MSE_norm alone
flatters features that are mostly zero. Balanced MSE = mean of the MSE where the ground truth is &gt; 0 and where
it is not, so the few states where a sparse feature matters count as much as the many where it is 0.</p>
{warning_block}
{notes_block}
<h2>Summary per number of traces</h2>
{summary_table(report["groups"], page.groups, page.above_distinct)}

<h2>Feature values on a 2-D projection</h2>
<p class="note">Figures show, for each number of traces, the member with the median MSE (not the best one): {shown}.</p>
<figure id="projection">{img(page.figures["projection"], "ground truth and median members on the 2-D projection")}
<figcaption>Ground truth and the median member of each trace count, averaged per cell of a {GRID}&times;{GRID} grid
over the test states. Grey cells: no test state falls there. Values outside [0, 1] (the table ground truth
below z = 0, unclipped learned values) take the end colours. {landmarks}</figcaption></figure>
<figure id="members">{img(page.figures["members"], "every member on the 2-D projection")}
<figcaption>Every member, same plane and scale; red titles: a constant predictor has a lower MSE.</figcaption></figure>

<h2>3-D view of the test states</h2>
<div class="controls">
<label>colour by <select id="view3d-colour"></select></label>
<label>hide states below <input id="view3d-threshold" type="range" min="0" max="0.95" step="0.05" value="0">
<span id="view3d-threshold-value">0.00</span></label>
<span>views: <button data-view="top">top (xy)</button> <button data-view="front">front (xz)</button>
<button data-view="side">side (yz)</button> <button data-view="reset">reset</button></span>
<span>0 <span class="bar" id="view3d-bar"></span> 1 (feature value)</span>
</div>
<canvas id="view3d" aria-label="rotatable 3-D view of the test states"></canvas>
<p class="note">Drag to rotate, scroll to zoom. End-effector positions of {len(page.view3d["points"])} of
{page.view3d["total"]} test states; low values are drawn small and faint. Red: the member's training traces (dot at
the start). Grey plane: the table (z = 0).{orientation}</p>

<h2>MSE_norm vs number of traces, and training</h2>
<div class="row">
{_curve_section(page)}
<figure>{img(page.figures["loss"], "training loss")}<figcaption>Training loss per number of traces: mean over members,
band from the lowest to the highest.</figcaption></figure>
</div>

<h2>Every feature</h2>
{features_table(page.groups, page.medians, page.above_distinct)}

<h2>Compared with the paper's figures</h2>
{_paper_comparison(page)}

<h2>Provenance</h2>
{provenance_tables(report, page.testset, page.results)}
<details><summary>report.json</summary><pre>{html.escape(json.dumps(report, indent=1))}</pre></details>
<script type="application/json" id="view3d-data">{view}</script>
<script>
{script}
</script>
"""
    return shell.page(f"ferlctl report: {gt}", body, figures=len(page.figures))


def report_page(scored: Scored) -> str:
    """Draw every figure (median members, never the best) and render the page."""
    report, results, truth, testset = scored.document, scored.results, scored.truth, scored.testset
    gt = report["ground_truth"]
    groups = by_traces(results)
    medians = {n: median_member(members) for n, members in groups.items()}
    above_distinct = report["testset"]["above_table"] < report["testset"]["states"]
    scene = MapScene.of(gt, testset)
    figures = {
        "projection": projection_figure(scene, truth, gt, medians),
        "members": members_figure(scene, groups),
        "loss": loss_figure(groups),
    }
    if len(groups) > 1:
        figures["curve"] = curve_figure(report["groups"], groups, above_distinct)
    view = view3d_data(gt, truth, testset, medians)
    return render(Page(report, testset, results, groups, medians, above_distinct, figures, view, scene.plane))


@dataclass
class Report:
    """An evaluation: report.json's document and the HTML page."""

    document: dict[str, Any]
    html: str


def evaluate(
    feature_paths: list[Path],
    gt: str,
    testset_path: Path,
    *,
    clip: bool,
    parameters: dict[str, Any],
    progress: Progress = SILENT,
) -> Report:
    """Score FEATURE_DIRs and ensembles against a ground truth on a test set, with the paper's figures."""
    progress.start("evaluating", 1)
    scored = score(feature_paths, gt, testset_path, clip=clip, parameters=parameters)
    page = report_page(scored)
    progress.advance(1)
    return Report(scored.document, page)


def write_report(output: Path, report: Report) -> None:
    """REPORT_DIR/{report.json, report.html}, atomically."""
    write_pair(output, report.document, report.html)
