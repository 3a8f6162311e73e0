"""report.html: one self-contained page (PNG figures, a canvas 3-D viewer, no network) with every number.

Every figure shows the member with the median MSE of each trace count (or all members), never the
best one, and every score stands next to the constant predictors it has to beat.
"""

from __future__ import annotations

import base64
import html
import io
import json
import platform
from dataclasses import dataclass
from importlib import resources
from importlib.metadata import version
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.evaluate.metrics import best_constant, loses_to_constant, mean_se
from ferlctl.evaluate.scoring import by_traces, constant_warnings, contradiction_notes, projection, training_traces

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.image import AxesImage

    from ferlctl.evaluate.scoring import FeatureResult, Projection
    from ferlctl.kinematics.states import States

GRID = 36  # cells per axis of the projection maps
MARGIN = 0.08  # around the test states' reach and the scene objects, in the plane's units
EMPTY = "#c8c8c8"  # cells no test state falls in
CMAP = "viridis"  # the paper's low-blue-to-high-yellow scale
VIEW_POINTS = 4000  # test states in the 3-D viewer
MEMBER_COLUMNS = 5  # panels per row of the all-members figure
LEARNED, RANDOM, CONSTANT = "tab:orange", "gray", "tab:green"  # the paper's orange and gray, and the constant bar

Extent = tuple[float, float, float, float]


def _png(figure: Figure) -> str:
    """The figure as base64 PNG, closed afterwards."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(figure)
    return base64.b64encode(buffer.getvalue()).decode()


def median_member(members: list[FeatureResult]) -> FeatureResult:
    """The representative member of a group: median MSE on all test states (the lower median for even counts)."""
    return sorted(members, key=lambda r: r.scores["all"]["mse"])[(len(members) - 1) // 2]


def scene_objects(testset: States) -> dict[str, np.ndarray]:
    """xyz of every scene object, as recorded in the test set (constant over its rows)."""
    return {o: np.array([testset.column(f"{o}.{a}")[0] for a in "xyz"]) for o in testset.layout.objects}


def map_extent(points: np.ndarray, plane: Projection, objects: dict[str, np.ndarray]) -> Extent:
    """(x0, x1, y0, y1) covering every test state and, on a position plane, every scene object, with a margin."""
    if plane.position_axes and objects:
        marks = np.array([[xyz["xyz".index(a)] for a in plane.position_axes] for xyz in objects.values()])
        points = np.vstack([points, marks])
    lo, hi = points.min(axis=0) - MARGIN, points.max(axis=0) + MARGIN
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def _grid_mean(points: np.ndarray, values: np.ndarray, extent: Extent) -> np.ndarray:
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


def _label(ax: Axes, text: str, xy: tuple[float, float], offset: tuple[int, int] = (6, 6)) -> None:
    """A landmark's name, white on a dark box so it reads on any colour of the map."""
    ax.annotate(
        text,
        xy,
        xytext=offset,
        textcoords="offset points",
        va="bottom" if offset[1] > 0 else "top",
        color="white",
        fontsize=10,
        fontweight="bold",
        bbox={"boxstyle": "round,pad=0.15", "facecolor": "black", "alpha": 0.55, "linewidth": 0},
    )


@dataclass
class MapScene:
    """What every projection panel shares: the plane, the test states on it, its extent and the landmarks."""

    plane: Projection
    points: np.ndarray
    extent: Extent
    objects: dict[str, np.ndarray]

    @classmethod
    def of(cls, gt: str, testset: States) -> MapScene:
        """The plane of the paper's figure for ``gt``, sized to the test states and the scene."""
        plane = projection(gt, testset.layout)
        points = testset.x[:, plane.columns]
        objects = scene_objects(testset)
        return cls(plane, points, map_extent(points, plane, objects), objects)

    def draw(self, ax: Axes, values: np.ndarray, *, labels: bool = True) -> AxesImage:
        """One map: mean value per cell (grey where empty), objects or the upright arrow, the table line."""
        import matplotlib as mpl

        cmap = mpl.colormaps[CMAP].with_extremes(bad=EMPTY)
        image = ax.imshow(
            _grid_mean(self.points, values, self.extent),
            origin="lower",
            extent=self.extent,
            aspect="equal",
            vmin=0,
            vmax=1,
            cmap=cmap,
            interpolation="nearest",
        )
        x0, x1, y0, y1 = self.extent
        axes = self.plane.position_axes
        if axes is None:  # the coffee plane: the paper's arrow for the cup upright
            ax.annotate("", xy=(0, 0.9), xytext=(0, 0), arrowprops={"arrowstyle": "-|>", "color": "white", "lw": 2})
            if labels:
                _label(ax, "cup upright", (0, 0.5))
        else:
            if "z" in axes:
                vertical = axes.index("z") == 1
                (ax.axhline if vertical else ax.axvline)(0, color="white", linestyle="--", linewidth=1)
                if labels:
                    _label(ax, "table (z = 0)", (x0, 0) if vertical else (0, y0), (4, -8))
            for name, xyz in self.objects.items():
                u, v = (xyz["xyz".index(a)] for a in axes)
                ax.plot(u, v, marker="X", markersize=11, color="white", markeredgecolor="crimson", markeredgewidth=1.5)
                if labels:
                    _label(ax, name, (u, v))
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        return image


def _colourbar(figure: Figure, image: AxesImage, axes: Any) -> None:
    """The one colour scale every map of a figure shares."""
    figure.colorbar(image, ax=axes, shrink=0.9, label="feature value, mean per cell (grey: no test state)")


def projection_figure(scene: MapScene, truth: np.ndarray, gt: str, medians: dict[int, FeatureResult]) -> str:
    """Ground truth beside the median member of each trace count, on the paper's 2-D projection."""
    import matplotlib.pyplot as plt

    panels = [(f"ground truth: {gt}", truth)] + [
        (f"learned, {n} traces: seed {_seed(r)} (median MSE)", r.values) for n, r in medians.items()
    ]
    figure, axes = plt.subplots(1, len(panels), figsize=(4.3 * len(panels) + 1.2, 4.8), constrained_layout=True)
    for ax, (title, values) in zip(axes, panels, strict=True):
        image = scene.draw(ax, values)
        ax.set_title(title, fontsize=11)
        ax.set_xlabel(scene.plane.labels[0])
        ax.set_ylabel(scene.plane.labels[1])
    _colourbar(figure, image, axes)
    return _png(figure)


def members_figure(scene: MapScene, groups: dict[int, list[FeatureResult]]) -> str:
    """Small multiples of every member, by trace count, titled with its MSE (red where a constant does better)."""
    import matplotlib.pyplot as plt

    rows = [(n, ms[i : i + MEMBER_COLUMNS]) for n, ms in groups.items() for i in range(0, len(ms), MEMBER_COLUMNS)]
    columns = min(MEMBER_COLUMNS, max(len(members) for _, members in rows))
    figure, axes = plt.subplots(
        len(rows), columns, figsize=(2.6 * columns + 1.2, 2.75 * len(rows)), constrained_layout=True, squeeze=False
    )
    for (n, members), line in zip(rows, axes, strict=True):
        median = median_member(groups[n])
        for ax, result in zip(line, members, strict=False):
            image = scene.draw(ax, result.values, labels=False)
            m = result.scores["all"]
            loses = loses_to_constant(m)
            mark = " (median)" if result is median else ""
            ax.set_title(
                f"{n} traces, seed {_seed(result)}{mark}\nMSE {m['mse']:.4f}" + (" > constant" if loses else ""),
                fontsize=9,
                color="crimson" if loses else "black",
            )
            ax.tick_params(labelsize=7)
        for ax in line[len(members) :]:
            ax.set_visible(False)
    _colourbar(figure, image, axes)
    return _png(figure)


def curve_figure(summary: dict[str, Any], groups: dict[int, list[FeatureResult]], above_distinct: bool) -> str:
    """The paper's MSE_norm vs traces (mean and standard error, orange; untrained networks, gray) with the
    members as dots and the best constant predictor on the same normalisation."""
    import matplotlib.pyplot as plt

    counts = sorted(int(n) for n in summary)
    figure, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    subsets = [("all", "o-", "learned (mean ± SE)")]
    if above_distinct:
        subsets.append(("above_table", "s--", "learned, EE above the table"))
    for subset, style, label in subsets:
        means = [summary[str(n)][subset]["mse_norm"]["mean"] for n in counts]
        sems = [summary[str(n)][subset]["mse_norm"]["sem"] for n in counts]
        ax.errorbar(counts, means, yerr=sems, fmt=style, color=LEARNED, capsize=4, label=label)
    for n, members in groups.items():
        norms = [r.scores["all"]["mse_norm"] for r in members]
        ax.scatter([n] * len(norms), norms, color=LEARNED, alpha=0.35, s=14, zorder=1)
    constant = [
        np.mean([best_constant(m["mse_zero"], m["mse_mean"])[1] / m["mse_random"] for m in ms])
        for ms in ([r.scores["all"] for r in groups[n]] for n in counts)
    ]
    ax.plot(counts, constant, "v:", color=CONSTANT, label="best constant predictor")
    ax.axhline(1.0, color=RANDOM, linewidth=2, label="random (untrained networks)")
    ax.set_xlabel("number of training traces N")
    ax.set_ylabel("MSE_norm")
    ax.set_xticks(counts)
    ax.set_yscale("log")
    ax.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)  # below: clear of the data
    return _png(figure)


def loss_figure(groups: dict[int, list[FeatureResult]]) -> str:
    """Training loss per trace count: the mean over seeds, the band from the lowest to the highest member."""
    import matplotlib.pyplot as plt

    figure, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    for colour, (n, members) in enumerate(groups.items()):
        curves = [np.asarray(r.feature.document["loss_curve"], dtype=float) for r in members]
        stacked = np.full((len(curves), max(len(c) for c in curves)), np.nan)
        for row, curve in zip(stacked, curves, strict=True):
            row[: len(curve)] = curve
        epochs = np.arange(stacked.shape[1])
        ax.fill_between(epochs, np.nanmin(stacked, 0), np.nanmax(stacked, 0), color=f"C{colour}", alpha=0.2)
        ax.plot(epochs, np.nanmean(stacked, 0), color=f"C{colour}", label=f"{n} traces: mean of {len(members)}")
    ax.set_xlabel("epoch")
    ax.set_ylabel("FERL loss (training set)")
    ax.set_title("band: lowest to highest member", fontsize=9)
    ax.legend(fontsize=9)
    return _png(figure)


def view3d_data(gt: str, truth: np.ndarray, testset: States, medians: dict[int, FeatureResult]) -> dict[str, Any]:
    """The 3-D viewer's data: a fixed sample of EE positions, one colouring per choice, the objects."""
    import matplotlib as mpl

    ee = testset.layout.ee_frame
    xyz = testset.select([f"{ee}.{a}" for a in "xyz"])
    pick = np.sort(np.random.default_rng(0).permutation(len(xyz))[:VIEW_POINTS])

    def colouring(name: str, values: np.ndarray, lines: list[np.ndarray]) -> dict[str, Any]:
        return {
            "name": name,
            "values": np.round(np.clip(values[pick], 0, 1), 3).tolist(),
            "traces": [np.round(line, 3).tolist() for line in lines],
        }

    colourings = [colouring(f"ground truth: {gt}", truth, [])] + [
        colouring(
            f"learned, {n} traces: seed {_seed(m)} (median MSE), with its training traces",
            m.values,
            training_traces(m.feature) or [],
        )
        for n, m in medians.items()
    ]
    return {
        "points": np.round(xyz[pick], 3).tolist(),
        "colourings": colourings,
        "objects": {name: np.round(p, 3).tolist() for name, p in scene_objects(testset).items()},
        "palette": [mpl.colors.to_hex(c) for c in mpl.colormaps[CMAP](np.linspace(0, 1, 64))],
        "total": len(xyz),
    }


def _number(value: float) -> str:
    """A score as the tables print it."""
    return f"{value:.4f}"


def _seed(result: FeatureResult) -> int:
    """The member's training seed."""
    return int(result.feature.document["training"]["seed"])


def _table(head: list[str] | None, rows: list[list[str]], css: str) -> str:
    """An HTML table (no header row for key/value facts); cells are trusted HTML (callers escape)."""
    header = "<tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>" if head else ""
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f'<div class="scroll"><table class="{css}">{header}{body}</table></div>'


def _verdict(mse: float, mse_zero: float, mse_mean: float) -> str:
    """'worse than predicting 0 (0.0031)' in red, or how many times lower than the best constant."""
    name, bar = best_constant(mse_zero, mse_mean)
    if mse > bar:
        return f'<span class="bad">worse than {name} ({_number(bar)})</span>'
    return f'<span class="good">{bar / mse:.1f}&times; lower than {name}</span>' if mse > 0 else "exact"


def summary_table(summary: dict[str, Any], groups: dict[int, list[FeatureResult]], above_distinct: bool) -> str:
    """Per trace count: mean ± standard error over members, the constant predictors, the verdict beside them."""
    head = ["traces", "members", "MSE", "MSE_norm"]
    head += ["MSE_norm, EE above table"] if above_distinct else []
    head += ["MSE predicting 0", "MSE predicting mean", "vs constant (mean MSE)", "members worse than constant"]
    head += ["balanced MSE", "balanced, predicting 0", "balanced, predicting mean"]
    rows = []
    for n, members in groups.items():
        g = summary[str(n)]["all"]
        row = [str(n), str(len(members)), mean_se(g["mse"]), mean_se(g["mse_norm"])]
        row += [mean_se(summary[str(n)]["above_table"]["mse_norm"])] if above_distinct else []
        losers = sum(loses_to_constant(r.scores["all"]) for r in members)
        row += [
            _number(g["mse_zero"]["mean"]),
            _number(g["mse_mean"]["mean"]),
            _verdict(g["mse"]["mean"], g["mse_zero"]["mean"], g["mse_mean"]["mean"]),
            f'<span class="{"bad" if losers else "good"}">{losers} of {len(members)}</span>',
            mean_se(g["mse_balanced"]),
            _number(g["mse_balanced_zero"]["mean"]),
            _number(g["mse_balanced_mean"]["mean"]),
        ]
        rows.append(row)
    return _table(head, rows, "numbers")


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
                str(_seed(result)),
                str(result.traces),
                html.escape("+".join(doc["subspace"]["groups"])),
                _number(m["mse"]),
                _number(m["mse_norm"]),
            ]
            row += [_number(result.scores["above_table"]["mse_norm"])] if above_distinct else []
            row += [_verdict(m["mse"], m["mse_zero"], m["mse_mean"]), _number(m["mse_balanced"])]
            rows.append(row)
    return _table(head, rows, "numbers")


def _code(value: Any) -> str:
    """A path or value in <code>, JSON-spelled unless a string."""
    return f"<code>{html.escape(value if isinstance(value, str) else json.dumps(value))}</code>"


def _hash(sha256: str) -> str:
    """A full SHA-256 in small monospace."""
    return f'<code class="hash">{html.escape(sha256)}</code>'


def _parameters(parameters: dict[str, Any]) -> str:
    """Recorded parameters as name=value, sorted, unset ones left out."""
    return ", ".join(f"{html.escape(k)}={_code(v)}" for k, v in sorted(parameters.items()) if v is not None)


def provenance_tables(report: dict[str, Any], testset: States, results: list[FeatureResult]) -> str:
    """Readable provenance: this evaluation, its inputs with hashes, the test set, each ensemble's training."""
    prov = report["provenance"]
    software = ", ".join(f"{p} {version(p)}" for p in ("numpy", "torch", "matplotlib"))
    facts = [
        ["stage", html.escape(prov["stage"])],
        ["ferlctl version", html.escape(prov["ferlctl_version"])],
        ["parameters", _parameters(prov["parameters"])],
        ["software", html.escape(f"Python {platform.python_version()}, {software}")],
    ]
    inputs = [[_code(i["path"]), _hash(i["sha256"])] for i in prov["inputs"]]
    tests = testset.meta.get("testset", {})
    robot = testset.meta["states"]["robot"]
    objects = "; ".join(f"{html.escape(n)} {_code(np.round(p, 3).tolist())}" for n, p in scene_objects(testset).items())
    test_facts = [
        ["states", str(len(testset.x))],
        ["draw", _parameters(tests)],
        ["robot", f"{html.escape(robot['name'])} ({html.escape(robot['source'])}), EE {_code(robot['ee_frame'])}"],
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
        sources = "<br>".join(f"{_code(i['path'])} {_hash(i['sha256'])}" for i in p.get("inputs", []))
        training_rows.append(
            [
                "<br>".join(
                    f"{_code(str(r.feature.path))}: {', '.join(map(str, r.feature.document['traces']['ids']))}"
                    for r in members
                ),
                sources or "unrecorded",
                _parameters(p.get("parameters", {})),
                html.escape(str(p.get("ferlctl_version", "?"))),
            ]
        )
    return (
        "<h3>This evaluation</h3>"
        + _table(None, facts, "facts")
        + "<h3>Inputs</h3>"
        + _table(["path", "sha256"], inputs, "facts")
        + "<h3>Test set</h3>"
        + _table(None, test_facts, "facts")
        + "<h3>Training of the features</h3>"
        + _table(["features: trace ids", "trained on (sha256)", "parameters", "ferlctl"], training_rows, "facts")
    )


def _img(data: str, alt: str) -> str:
    """An embedded PNG."""
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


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
            f"<figure>{_img(page.figures['curve'], 'MSE_norm vs number of traces')}<figcaption>MSE_norm vs number "
            "of training traces N: mean ± standard error over members; dots: members.</figcaption></figure>"
        )
    (n,) = page.groups
    return (
        f'<p class="note" id="no-curve">No MSE_norm-vs-N figure: every feature here was trained on {n} traces, and a '
        "curve needs at least two trace counts. Evaluate features learned with several values of `traces` together "
        "to draw it.</p>"
    )


def page_shell(title: str, body: str, figures: int) -> str:
    """A self-contained page around ``body``: a strict content security policy (no network), the shared
    style, and error, blocked-resource and figure-load flags on <body> for the browser tests."""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy"
 content="default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'">
<title>{html.escape(title)}</title>
<script>
var errors = 0, blocked = 0;
window.addEventListener("error", function () {{
  errors += 1;
  if (document.body) document.body.setAttribute("data-errors", String(errors));
}}, true);
document.addEventListener("securitypolicyviolation", function () {{
  blocked += 1;
  if (document.body) document.body.setAttribute("data-blocked", String(blocked));
}});
</script>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1.5rem auto; padding: 0 1rem; color: #222; max-width: 1320px; }}
h2 {{ margin-top: 2rem; border-bottom: 1px solid #ddd; }}
.scroll {{ overflow-x: auto; }}
table {{ border-collapse: collapse; font-size: 0.85rem; margin: 0.5rem 0 1rem; }}
td, th {{ border: 1px solid #ccc; padding: 0.25rem 0.5rem; vertical-align: top; }}
table.numbers td {{ text-align: right; white-space: nowrap; }} table.numbers td:first-child {{ text-align: left; }}
table.facts td {{ text-align: left; }} code {{ white-space: nowrap; }} code.hash {{ font-size: 0.75rem; }}
figure {{ margin: 0.5rem 0; }} .row {{ display: flex; flex-wrap: wrap; gap: 1rem; }} .row figure {{ flex: 1 1 600px; }}
img {{ max-width: 100%; }} figcaption, .note {{ font-size: 0.9rem; color: #555; }}
.bad {{ color: #b00020; font-weight: 600; }} .good {{ color: #1b7a1b; }}
.tag {{ font-size: 0.75rem; background: #eef; border-radius: 3px; padding: 0 0.3rem; }}
.warning {{ border: 2px solid #b00020; background: #fff3f3; padding: 0.5rem 1rem; margin: 1rem 0; }}
#view3d {{ width: 100%; height: 760px; border: 1px solid #ccc; cursor: grab; touch-action: none; display: block; }}
.controls {{ display: flex; flex-wrap: wrap; gap: 1rem; align-items: center; margin: 0.5rem 0; font-size: 0.9rem; }}
.bar {{ display: inline-block; width: 220px; height: 14px; vertical-align: middle; border: 1px solid #999; }}
</style></head>
<body data-figures-expected="{figures}">
{body}
<script>
window.addEventListener("load", function () {{
  document.body.setAttribute("data-errors", String(errors));
  document.body.setAttribute("data-blocked", String(blocked));
  var images = Array.prototype.slice.call(document.images);
  var ok = images.filter(function (i) {{ return i.complete && i.naturalWidth > 0; }}).length;
  document.body.setAttribute("data-figures-loaded", String(ok));
}});
</script>
</body></html>
"""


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
    warnings = constant_warnings(report)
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
        f"{n} traces: {_code(str(r.feature.path))} (MSE {_number(r.scores['all']['mse'])}, "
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
<figure id="projection">{_img(page.figures["projection"], "ground truth and median members on the 2-D projection")}
<figcaption>Ground truth and the median member of each trace count, averaged per cell of a {GRID}&times;{GRID} grid
over the test states. Grey cells: no test state falls there. Values outside [0, 1] (the table ground truth
below z = 0, unclipped learned values) take the end colours. {landmarks}</figcaption></figure>
<figure id="members">{_img(page.figures["members"], "every member on the 2-D projection")}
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
<figure>{_img(page.figures["loss"], "training loss")}<figcaption>Training loss per number of traces: mean over members,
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
    return page_shell(f"ferlctl report: {gt}", body, len(page.figures))


def build_page(results: list[FeatureResult], truth: np.ndarray, testset: States, report: dict[str, Any]) -> str:
    """Draw every figure (median members, never the best) and render the page."""
    import matplotlib

    matplotlib.use("Agg")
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
