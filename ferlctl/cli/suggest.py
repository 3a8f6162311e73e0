"""``ferlctl suggest-starts``: where to ask the person for the next traces (ensemble disagreement)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ferlctl.cli.options import ForceOption, claim, parameters, seed_option
from ferlctl.features.options import StartScore, SuggestOptions

_SUGGEST = SuggestOptions()


def suggest_starts(
    feature_dirs: Annotated[
        list[Path],
        typer.Argument(
            metavar="ENSEMBLE...",
            help="Ensemble folders from `ferlctl learn-feature --seeds` (or FEATURE_DIRs): their members are one "
            "committee, so ensembles on different --subspace disagree where the inputs matter.",
        ),
    ],
    candidates: Annotated[
        Path, typer.Option(metavar="STATES", help="Candidate start states, e.g. from `ferlctl testset --above-table`.")
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="FILE", help="Starts Parquet to write (ranked picks).")
    ],
    k: Annotated[int, typer.Option("-k", metavar="K", help="Number of starts to suggest.")] = _SUGGEST.k,
    score: Annotated[
        StartScore,
        typer.Option(
            help="weighted (disagreement x mean), disagreement (std of the members), confusion (0.5 - |mean - 0.5|), "
            "optimistic (mean + disagreement) or random."
        ),
    ] = _SUGGEST.score,
    pool: Annotated[
        float, typer.Option(metavar="FRACTION", help="Spread the picks over this top fraction of the candidates.")
    ] = _SUGGEST.pool,
    seed: Annotated[int, seed_option("Seed of the random score.")] = _SUGGEST.seed,
    away_from_traces: Annotated[
        bool,
        typer.Option(
            "--away-from-traces/--anywhere",
            help="Spread the picks from the ensemble's training traces as well as from each other "
            "(needs their states file where it was; never for random). --anywhere: the best candidate first.",
        ),
    ] = _SUGGEST.away_from_traces,
    figure: Annotated[
        Path | None, typer.Option(metavar="FILE", help="Figure page to write (default: the output with .html).")
    ] = None,
    force: ForceOption = False,
) -> None:
    """Suggest start configurations for new traces where an ensemble of learned features disagrees."""
    recorded = parameters(locals(), exclude=("feature_dirs", "candidates", "force", "figure"))
    from ferlctl.cli import display
    from ferlctl.runtime import set_threads

    options = SuggestOptions(k=k, score=score, pool=pool, seed=seed, away_from_traces=away_from_traces)
    page = figure if figure is not None else output.with_suffix(".html")
    claim(output, "ferlctl.suggest-starts", [*feature_dirs, candidates], force=force)
    from ferlctl.evaluate.pages.output import write_page
    from ferlctl.evaluate.starts_page import FIGURE_KIND, starts_page
    from ferlctl.features.suggest import suggest_starts as run_suggest
    from ferlctl.features.suggest import write_suggestion

    claim(page, FIGURE_KIND, [*feature_dirs, candidates, output], force=force)
    set_threads(1)
    with display.progress_bar("suggesting") as bar:
        suggestion = run_suggest(feature_dirs, candidates, options, recorded, bar)
    drawn = starts_page(suggestion)  # drawn before anything is written
    write_suggestion(output, suggestion)
    write_page(page, drawn)
    table = suggestion.table
    display.table(
        f"{output}: {table.num_rows} starts by {score} among {suggestion.metadata['starts']['candidates']['states']} "
        f"candidates; figure {page}",
        ("rank", "score", "disagreement", "mean", "EE x", "EE y", "EE z"),
        (
            (
                str(r["rank"]),
                *(f"{r[c]:.4f}" for c in ("score", "disagreement", "mean")),
                *(f"{r[c]:.3f}" for c in ("ee.x", "ee.y", "ee.z")),
            )
            for r in table.to_pylist()
        ),
        right=("rank", "score", "disagreement", "mean", "EE x", "EE y", "EE z"),
    )
    if (
        away_from_traces
        and score is not StartScore.random
        and suggestion.metadata["starts"]["away_from_traces"] is None
    ):
        display.out.print(
            "note: the ensemble's training states are not where they were (moved or changed), so the picks are "
            "spread from each other only"
        )
