"""The suggested starts' figure page (written beside the starts Parquet): the candidates coloured by score
from above and from the side, the picks numbered by rank, the scene objects and the ensemble's training traces;
drawn from the numbers :func:`ferlctl.features.suggest.suggest_starts` returns."""

from __future__ import annotations

import html
from typing import TYPE_CHECKING

from ferlctl.evaluate.maps import scene_objects
from ferlctl.evaluate.pages import shell
from ferlctl.evaluate.pages.figures import CMAP, img, png, pyplot
from ferlctl.evaluate.pages.markup import input_rows, parameters, table
from ferlctl.evaluate.pages.numbers import number
from ferlctl.features.traces import ensemble_traces

if TYPE_CHECKING:
    import numpy as np

    from ferlctl.features.suggest import Suggestion

#: How the figure page names its kind, for replacing it on a rerun (see ``ferlctl.artefacts.artefact_kind``).
FIGURE_KIND = "ferlctl.starts-figure"


def starts_figure(
    points: np.ndarray,
    scores: np.ndarray,
    picks: np.ndarray,
    objects: dict[str, np.ndarray],
    traces: list[np.ndarray],
    score_name: str,
) -> str:
    """Top (xy) and side (xz) views of the candidates' EE positions coloured by score, the picks numbered by
    rank, the scene objects and the ensemble's training traces."""
    import numpy as np

    figure, axes = pyplot().subplots(1, 2, figsize=(12.5, 5.4), constrained_layout=True)
    order = np.argsort(scores, kind="stable")  # high scores drawn last, on top
    for ax, (u, v) in zip(axes, ((0, 1), (0, 2)), strict=True):
        image = ax.scatter(points[order, u], points[order, v], c=scores[order], s=9, cmap=CMAP, linewidths=0)
        for line in traces:
            ax.plot(line[:, u], line[:, v], color="crimson", linewidth=1, alpha=0.8)
            ax.plot(line[0, u], line[0, v], "o", color="crimson", markersize=3)
        for name, xyz in objects.items():
            ax.plot(xyz[u], xyz[v], marker="X", markersize=11, color="white", markeredgecolor="black")
            ax.annotate(name, (xyz[u], xyz[v]), xytext=(6, 6), textcoords="offset points", fontsize=9)
        ax.scatter(points[picks, u], points[picks, v], s=160, facecolors="none", edgecolors="black", linewidths=2)
        for rank, pick in enumerate(picks, 1):
            ax.annotate(str(rank), (points[pick, u], points[pick, v]), xytext=(7, -12), textcoords="offset points")
        ax.set_xlabel("EE x (m)")
        ax.set_ylabel(f"EE {'xyz'[v]} (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title("top view (xy)" if v == 1 else "side view (xz)", fontsize=11)
    figure.colorbar(image, ax=axes, shrink=0.85, label=f"score: {score_name}")
    return png(figure)


def starts_page(suggestion: Suggestion) -> str:
    """One self-contained page: the figure, the picks, and where they came from."""
    points, scores, picks = suggestion.points, suggestion.scores, suggestion.picks
    traces = ensemble_traces(suggestion.features) if suggestion.traces is None else suggestion.traces
    starts, record = suggestion.metadata["starts"], suggestion.metadata["provenance"]
    objects = scene_objects(suggestion.candidates)
    figure = starts_figure(points, scores["score"], picks, objects, traces, starts["score"])
    first = (
        "the farthest from the ensemble's training traces first, then each the one farthest from those and the "
        "picks before"
        if starts.get("away_from_traces")
        else "the best first, then each the one farthest from those before"
    )
    rows = [
        [str(rank), str(pick), *(number(scores[s][pick]) for s in ("score", "disagreement", "mean"))]
        + [number(points[pick, axis]) for axis in range(3)]
        for rank, pick in enumerate(picks, 1)
    ]
    head = ["rank", "candidate", "score", "disagreement", "mean", "EE x", "EE y", "EE z"]
    body = f"""<h1>Suggested trace starts ({html.escape(starts["score"])})</h1>
<p class="note">{len(starts["members"])} member(s) scored {starts["candidates"]["states"]} candidate states; each
member's output was min-max normalised over the candidates (a feature means the same up to monotone rescaling).
Disagreement: the standard deviation of the members' values; weighted: disagreement &times; mean;
confusion: 0.5 - |mean - 0.5|; optimistic: mean + disagreement.
The {len(picks)} picks (circled,
numbered by rank) are spread over the top {starts["pool"]:.0%} of the candidates by score: {first}
(end-effector position). Red: the ensemble's training traces (dot at the
start).</p>
<figure>{img(figure, "candidates coloured by score, picks numbered")}</figure>
{table(head, rows)}
<h2>Provenance</h2>
<p class="note">ferlctl {html.escape(record["ferlctl_version"])}; {parameters(record["parameters"])}</p>
{table(None, input_rows(record), "facts")}
"""
    return shell.page("ferlctl suggested starts", body, figures=1, kind=FIGURE_KIND)
