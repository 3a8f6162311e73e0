"""The feature report's figures: ground truth beside the median members on the paper's projection, every
member, MSE_norm against the number of traces, the training loss, and the 3-D viewer's data."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.evaluate.maps import COLOURBAR_LABEL, MapScene, colourbar, scene_objects
from ferlctl.evaluate.metrics import best_constant, loses_to_constant
from ferlctl.evaluate.pages.figures import CONSTANT, LEARNED, RANDOM, palette, png, pyplot
from ferlctl.evaluate.pages.numbers import number
from ferlctl.evaluate.scoring import median_member
from ferlctl.features.traces import training_traces

if TYPE_CHECKING:
    from ferlctl.evaluate.scoring import FeatureResult
    from ferlctl.kinematics.states import States

VIEW_POINTS = 4000  # test states in the 3-D viewer
MEMBER_COLUMNS = 5  # panels per row of the all-members figure


def projection_figure(scene: MapScene, truth: np.ndarray, gt: str, medians: dict[int, FeatureResult]) -> str:
    """Ground truth beside the median member of each trace count, on the paper's 2-D projection."""
    plt = pyplot()
    panels = [(f"ground truth: {gt}", truth)] + [
        (f"learned, {n} traces: seed {r.seed} (median MSE)", r.values) for n, r in medians.items()
    ]
    figure, axes = plt.subplots(1, len(panels), figsize=(4.3 * len(panels) + 1.2, 4.8), constrained_layout=True)
    for ax, (title, values) in zip(axes, panels, strict=True):
        image = scene.draw(ax, values)
        ax.set_title(title, fontsize=11)
        ax.set_xlabel(scene.plane.labels[0])
        ax.set_ylabel(scene.plane.labels[1])
    colourbar(figure, image, axes)
    return png(figure)


def members_figure(scene: MapScene, groups: dict[int, list[FeatureResult]]) -> str:
    """Small multiples of every member, by trace count, titled with its MSE (red where a constant does better).

    The panels share one extent, so only the outer ones carry ticks, and the grid is laid out once in inches
    (no constrained layout, no tight bounding box): a 100-member figure drew in 14 s, most of it laying out
    and measuring 2,000 tick labels, now in about 4 s."""
    plt = pyplot()
    rows = [(n, ms[i : i + MEMBER_COLUMNS]) for n, ms in groups.items() for i in range(0, len(ms), MEMBER_COLUMNS)]
    columns = min(MEMBER_COLUMNS, max(len(members) for _, members in rows))
    panel, gap, title, left, right, bottom = 2.1, 0.25, 0.5, 0.45, 1.25, 0.35  # inches
    width = left + columns * panel + (columns - 1) * gap + right
    height = bottom + len(rows) * (panel + title)
    figure, axes = plt.subplots(
        len(rows),
        columns,
        figsize=(width, height),
        squeeze=False,
        gridspec_kw={
            "left": left / width,
            "right": (width - right) / width,
            "bottom": bottom / height,
            "top": 1 - title / height,
            "wspace": gap / panel,
            "hspace": title / panel,
        },
    )
    for r, ((n, members), line) in enumerate(zip(rows, axes, strict=True)):
        median = median_member(groups[n])
        for c, (ax, result) in enumerate(zip(line, members, strict=False)):
            image = scene.draw(ax, result.values, labels=False)
            m = result.scores["all"]
            loses = loses_to_constant(m)
            mark = " (median)" if result is median else ""
            ax.set_title(
                f"{n} traces, seed {result.seed}{mark}\nMSE {number(m['mse'])}" + (" > constant" if loses else ""),
                fontsize=9,
                color="crimson" if loses else "black",
            )
            last = r == len(rows) - 1 or c >= len(rows[r + 1][1])  # nothing drawn below this panel
            ax.tick_params(labelsize=7, labelleft=c == 0, left=c == 0, labelbottom=last, bottom=last)
        for ax in line[len(members) :]:
            ax.set_visible(False)
    right_edge = (width - right) / width
    bar = figure.add_axes((right_edge + 0.2 / width, bottom / height, 0.18 / width, 1 - (bottom + title) / height))
    figure.colorbar(image, cax=bar, label=COLOURBAR_LABEL)
    return png(figure, tight=False)


def curve_figure(summary: dict[str, Any], groups: dict[int, list[FeatureResult]], above_distinct: bool) -> str:
    """The paper's MSE_norm vs traces (mean and standard error, orange; untrained networks, gray) with the
    members as dots and the best constant predictor on the same normalisation."""
    plt = pyplot()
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
    return png(figure)


def loss_figure(groups: dict[int, list[FeatureResult]]) -> str:
    """Training loss per trace count: the mean over seeds, the band from the lowest to the highest member."""
    plt = pyplot()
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
    return png(figure)


def view3d_data(gt: str, truth: np.ndarray, testset: States, medians: dict[int, FeatureResult]) -> dict[str, Any]:
    """The 3-D viewer's data: a fixed sample of EE positions, one colouring per choice, the objects."""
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
            f"learned, {n} traces: seed {m.seed} (median MSE), with its training traces",
            m.values,
            training_traces(m.feature) or [],
        )
        for n, m in medians.items()
    ]
    return {
        "points": np.round(xyz[pick], 3).tolist(),
        "colourings": colourings,
        "objects": {name: np.round(p, 3).tolist() for name, p in scene_objects(testset).items()},
        "palette": palette(64),
        "total": len(xyz),
    }
