"""report.html: a self-contained page (PNG figures embedded) with the paper's figures and every number."""

from __future__ import annotations

import base64
import html
import io
import json
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.evaluate.scoring import projection, training_traces

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ferlctl.evaluate.scoring import FeatureResult
    from ferlctl.kinematics.states import States

GRID = 32


def _png(figure: Figure) -> str:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(figure)
    return base64.b64encode(buffer.getvalue()).decode()


def _grid_mean(points: np.ndarray, values: np.ndarray, extent: tuple[float, float, float, float]) -> np.ndarray:
    """Mean value per cell of a GRID x GRID binning (NaN where no test state falls)."""
    x0, x1, y0, y1 = extent
    ix = np.clip(((points[:, 0] - x0) / (x1 - x0) * GRID).astype(int), 0, GRID - 1)
    iy = np.clip(((points[:, 1] - y0) / (y1 - y0) * GRID).astype(int), 0, GRID - 1)
    sums = np.zeros((GRID, GRID))
    counts = np.zeros((GRID, GRID))
    np.add.at(sums, (iy, ix), values)
    np.add.at(counts, (iy, ix), 1)
    with np.errstate(invalid="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def projection_figure(result: FeatureResult, truth: np.ndarray, testset: States, gt: str) -> str:
    """Learned feature vs ground truth, averaged on the 2-D projection of the paper's figures."""
    import matplotlib.pyplot as plt

    label_x, label_y, idx = projection(gt, testset.layout)
    points = testset.x[:, idx]
    lo, hi = np.percentile(points, [1, 99], axis=0)
    extent = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    figure, axes = plt.subplots(1, 2, figsize=(9, 3.8), constrained_layout=True)
    for ax, values, title in ((axes[0], truth, f"ground truth: {gt}"), (axes[1], result.values, "learned")):
        image = ax.imshow(
            _grid_mean(points, values, extent),
            origin="lower",
            extent=extent,
            aspect="auto",
            vmin=0,
            vmax=1,
            cmap="viridis",
        )
        ax.set_title(title)
        ax.set_xlabel(label_x)
        ax.set_ylabel(label_y)
    figure.colorbar(image, ax=axes, shrink=0.85, label="feature value (mean per cell)")
    return _png(figure)


def scatter_figure(result: FeatureResult, testset: States) -> str:
    """3-D scatter of test states' EE positions coloured by the learned value, training traces drawn in."""
    import matplotlib.pyplot as plt

    ee = testset.layout.ee_frame
    xyz = np.column_stack([testset.column(f"{ee}.{a}") for a in "xyz"])
    pick = np.random.default_rng(0).permutation(len(xyz))[:3000]
    figure = plt.figure(figsize=(6.5, 5.2))
    ax = figure.add_subplot(projection="3d")
    points = ax.scatter(*xyz[pick].T, c=result.values[pick], cmap="viridis", s=4, alpha=0.55, vmin=0, vmax=1)
    for line in training_traces(result.feature) or []:
        ax.plot(*line.T, color="crimson", linewidth=1.6)
        ax.scatter(*line[0], color="crimson", s=14, marker="o")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("learned feature on the test states (red: training traces, dot = start)")
    figure.colorbar(points, ax=ax, shrink=0.7, label="learned value")
    return _png(figure)


def curve_figure(summary: dict[str, Any]) -> str:
    """MSE_norm against the number of traces, mean and standard error across seeds."""
    import matplotlib.pyplot as plt

    counts = sorted(int(n) for n in summary)
    figure, ax = plt.subplots(figsize=(6, 3.6), constrained_layout=True)
    for subset, style in (("all", "o-"), ("above_table", "s--")):
        means = [summary[str(n)][subset]["mse_norm"]["mean"] for n in counts]
        sems = [summary[str(n)][subset]["mse_norm"]["sem"] for n in counts]
        ax.errorbar(counts, means, yerr=sems, fmt=style, capsize=4, label=f"learned ({subset.replace('_', ' ')})")
    ax.axhline(1.0, color="gray", linestyle=":", label="untrained networks")
    ax.set_xlabel("number of training traces")
    ax.set_ylabel("MSE_norm")
    ax.set_xticks(counts)
    ax.legend()
    return _png(figure)


def loss_figure(results: list[FeatureResult]) -> str:
    """Training loss curves of the evaluated features."""
    import matplotlib.pyplot as plt

    figure, ax = plt.subplots(figsize=(6, 3.2), constrained_layout=True)
    for result in results:
        doc = result.feature.document
        ax.plot(
            doc["loss_curve"], linewidth=1, label=f"seed {doc['training']['seed']}, {len(doc['traces']['ids'])} traces"
        )
    ax.set_xlabel("epoch")
    ax.set_ylabel("FERL loss (training set)")
    if len(results) <= 8:
        ax.legend(fontsize=8)
    return _png(figure)


def _metrics_table(rows: list[dict[str, Any]]) -> str:
    head = (
        "feature",
        "seed",
        "traces",
        "subspace",
        "MSE",
        "MSE_norm",
        "MSE const 0",
        "MSE const mean",
        "MSE_norm above table",
    )
    cells = "".join(f"<th>{h}</th>" for h in head)
    body = []
    for r in rows:
        m, a = r["metrics"]["all"], r["metrics"]["above_table"]
        values = (
            html.escape(r["path"]),
            r["seed"],
            r["traces"],
            html.escape(r["subspace"]),
            f"{m['mse']:.4f}",
            f"{m['mse_norm']:.4f}",
            f"{m['mse_zero']:.4f}",
            f"{m['mse_mean']:.4f}",
            f"{a['mse_norm']:.4f}",
        )
        body.append("<tr>" + "".join(f"<td>{v}</td>" for v in values) + "</tr>")
    return f"<table><tr>{cells}</tr>{''.join(body)}</table>"


def render(report: dict[str, Any], figures: list[tuple[str, str]]) -> str:
    """The HTML page. Its script marks <body data-figures-loaded> once every embedded image decoded."""
    blocks = "".join(
        f'<figure><img alt="{html.escape(title)}" src="data:image/png;base64,{data}"><figcaption>'
        f"{html.escape(title)}</figcaption></figure>"
        for title, data in figures
    )
    clip = "clipped to [0, 1]" if report["clip"] else "not clipped"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>ferlctl report: {html.escape(report["ground_truth"])}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2rem; color: #222; max-width: 1100px; }}
table {{ border-collapse: collapse; font-size: 0.85rem; margin: 1rem 0; }}
td, th {{ border: 1px solid #ccc; padding: 0.25rem 0.5rem; text-align: right; }}
figure {{ display: inline-block; margin: 0.5rem; vertical-align: top; }}
img {{ max-width: 100%; }} figcaption {{ font-size: 0.85rem; color: #555; }}
.note {{ color: #555; font-size: 0.9rem; }}
</style></head>
<body data-figures-expected="{len(figures)}">
<h1>Learned features vs ground truth <code>{html.escape(report["ground_truth"])}</code></h1>
<p class="note">{len(report["features"])} feature(s) on {report["testset"]["states"]} test states
({report["testset"]["above_table"]} with the end effector above the table). Learned values {clip}.
MSE_norm = MSE / mean MSE of 10 untrained networks normalised on the same training states (1 = random).
Compare with the constant predictors: MSE_norm alone flatters features that are mostly zero.</p>
{_metrics_table(report["features"])}
{blocks}
<details><summary>report.json</summary><pre>{html.escape(json.dumps(report["groups"], indent=1))}</pre></details>
<script>
var errors = 0;
window.addEventListener("error", function () {{
  errors += 1;
  document.body.setAttribute("data-errors", String(errors));
}}, true);
window.addEventListener("load", function () {{
  document.body.setAttribute("data-errors", String(errors));
  var images = Array.prototype.slice.call(document.images);
  var ok = images.filter(function (i) {{ return i.complete && i.naturalWidth > 0; }}).length;
  document.body.setAttribute("data-figures-loaded", String(ok));
}});
</script>
</body></html>
"""


def build_figures(
    results: list[FeatureResult], truth: np.ndarray, testset: States, gt: str, summary: dict[str, Any]
) -> list[tuple[str, str]]:
    """The report's figures: projections and 3-D view of the best feature, the curve, the losses."""
    import matplotlib

    matplotlib.use("Agg")
    best = min(results, key=lambda r: r.scores["all"]["mse"])
    label = f"{best.feature.path} (lowest MSE)"
    figures = [
        (
            f"learned vs ground truth, averaged on a 2-D projection: {label}",
            projection_figure(best, truth, testset, gt),
        ),
        (f"3-D view of the test states coloured by the learned value: {label}", scatter_figure(best, testset)),
    ]
    if len(summary) > 1:
        figures.append(("MSE_norm vs number of traces (mean +- standard error over seeds)", curve_figure(summary)))
    figures.append(("training loss", loss_figure(results)))
    return figures
