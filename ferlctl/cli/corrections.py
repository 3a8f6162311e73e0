"""``ferlctl correct``: Algorithm 1's update of a reward from physical corrections."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ferlctl.cli.options import ForceOption, SceneOption, claim, parameters

#: Exit status of ``correct`` when a push is unexplained by the reward's features (Algorithm 1: ask for traces).
UNEXPLAINED = 3


def correct(
    reward: Annotated[Path, typer.Argument(metavar="REWARD", help="The robot's REWARD.json.")],
    correction: Annotated[
        Path,
        typer.Argument(
            metavar="CORRECTION",
            help="A correction recording (JointState position + effort) or its `ingest --kind corrections` Parquet.",
        ),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", metavar="FILE", help="Updated REWARD.json to write.")],
    scene: SceneOption = None,
    expand: Annotated[
        Path | None,
        typer.Option(metavar="DIR", help="A learned FEATURE_DIR to add at weight 0 when a push is unexplained."),
    ] = None,
    truth: Annotated[
        Path | None, typer.Option(metavar="FILE", help="The person's REWARD.json, to score plans before and after.")
    ] = None,
    rule: Annotated[
        str, typer.Option(metavar="max|all", help="Update only the largest feature change, or all.")
    ] = "max",
    report: Annotated[
        Path | None,
        typer.Option(
            metavar="DIR",
            help="Also write report.json + report.html: per push beta-hat beside the paper's belief over "
            "(theta, beta).",
        ),
    ] = None,
    divisions: Annotated[
        int, typer.Option(metavar="N", help="With --report: theta grid steps of 1/N on the simplex (one plan each).")
    ] = 4,
    force: ForceOption = False,
) -> None:
    """Update a reward's weights from the pushes in a recording; exit 3 when a push is unexplained."""
    recorded = parameters(locals(), exclude=("force",))
    from ferlctl.artefacts import provenance
    from ferlctl.cli import display
    from ferlctl.errors import UsageError
    from ferlctl.recordings.corrections_parquet import load_correction
    from ferlctl.runtime import set_threads
    from ferlctl.scene import load_scene

    inputs = [reward, correction, scene, expand, truth]
    claim(output, "ferlctl.reward", inputs, force=force)
    from ferlctl.evaluate.belief_report import REPORT_SCHEMA, write_report
    from ferlctl.reward.beliefs import BeliefGrid
    from ferlctl.reward.confidence import THRESHOLD
    from ferlctl.reward.correct import CorrectOptions, correct_recording
    from ferlctl.reward.corrections import Rule
    from ferlctl.reward.terms import read_reward, write_reward

    if report is not None:
        claim(report, REPORT_SCHEMA, [*inputs, output], force=force)
    set_threads(1)
    if rule not in set(Rule):
        raise UsageError("choose max or all", parameter="rule", value=rule)
    if divisions < 1:
        raise UsageError("needs at least one step", parameter="divisions", value=divisions)
    options = CorrectOptions(rule=Rule(rule), belief=BeliefGrid(divisions=divisions) if report else None)
    objects = load_scene(scene).objects if scene else {}
    steps = correct_recording(
        read_reward(reward),
        objects,
        load_correction(correction),
        options,
        feature=expand,
        ground_truth=read_reward(truth) if truth else None,
    )
    display.table(
        f"{correction}: {len(steps)} push(es)",
        ("push", "beta-hat per feature", "explained", "weights after", "true cost: sum; objective"),
        (
            (
                str(i),
                ", ".join(f"{n} {b:.3g}" for n, b in zip(s.confidence.names, s.confidence.beta, strict=True)),
                "yes" if s.confidence.explained else f"no{' (added ' + s.expanded + ')' if s.expanded else ''}",
                ", ".join(f"{n} {w:.3g}" for n, w in s.after.items()),
                f"{s.ground_truth_before:.4g} -> {s.ground_truth_after:.4g}; "
                f"{s.objective_before:.4g} -> {s.objective_after:.4g}"
                if s.ground_truth_before is not None
                else "-",
            )
            for i, s in enumerate(steps)
        ),
    )
    if report is not None:
        write_report(report, steps, provenance("correct", [p for p in inputs if p and p.exists()], recorded))
        display.out.print(f"written: {report}/report.html")
    unexplained = [i for i, s in enumerate(steps) if not s.confidence.explained and not s.expanded]
    if unexplained:
        display.error(
            f"push {unexplained[0]} is not explained by the reward's features (every beta-hat below {THRESHOLD:g}): "
            "teach the missing feature with feature traces, learn it (ferlctl learn-feature), and rerun with "
            f"--expand FEATURE_DIR; {output} was not written"
        )
        raise typer.Exit(UNEXPLAINED)
    write_reward(output, steps[-1].reward)
    display.out.print(f"written: {output}")
