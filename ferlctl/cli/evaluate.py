"""``ferlctl testset`` (uniform evaluation states) and ``ferlctl evaluate`` (features x ground truth -> report)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ferlctl.cli.options import (
    ForceOption,
    OutputFile,
    RobotOption,
    SceneOption,
    UrdfOption,
    claim,
    parameters,
    seed_option,
    typed_ground_truth,
)

GtOption = Annotated[
    str,
    typer.Option(
        metavar="NAME",
        help="Ground truth: table, coffee, laptop, human, proxemics, between_objects, or module:function.",
        callback=typed_ground_truth,
    ),
]


def testset(
    output: OutputFile,
    scene: SceneOption = None,
    robot: RobotOption = None,
    urdf: UrdfOption = None,
    n: Annotated[int, typer.Option("-n", metavar="N", help="Number of test states.")] = 10_000,
    seed: Annotated[int, seed_option("Seed of the joint-angle draw.")] = 0,
    above_table: Annotated[
        bool, typer.Option("--above-table", help="Keep only states with the end effector above the table.")
    ] = False,
    force: ForceOption = False,
) -> None:
    """Draw evaluation states: joint angles uniform in [0, 2pi), through the kinematics stage."""
    recorded = parameters(locals(), exclude=("force",))
    from ferlctl.artefacts import provenance, write_table
    from ferlctl.cli import display
    from ferlctl.runtime import set_threads
    from ferlctl.scene import load_scene

    claim(output, "ferlctl.testset", [scene, urdf], force=force)
    from ferlctl.evaluate.testset import testset_states
    from ferlctl.kinematics.model import RobotModel

    set_threads(1)
    model = RobotModel.load(robot, urdf)
    result = testset_states(model, load_scene(scene).objects if scene else {}, n, seed=seed, above_table=above_table)
    inputs = [p for p in (scene, urdf) if p]
    write_table(output, result.table, {**result.metadata, "provenance": provenance("testset", inputs, recorded)})
    z = result.table.column(f"{model.ee_frame}.z").to_numpy()
    display.out.print(
        f"{output}: {result.table.num_rows} test states of {len(result.table.column_names) - 2} columns, "
        f"{int((z > 0).sum())} with the end effector above the table"
    )


def _compact(summary: dict[str, float]) -> str:
    """Mean and standard error without spaces, so the table fits 80 columns; significant digits (an MSE of
    3e-5 is not 0.0000)."""
    from ferlctl.evaluate.pages.numbers import number

    return f"{number(summary['mean'])}±{number(summary['sem'])}"


def evaluate(
    feature_dirs: Annotated[
        list[Path],
        typer.Argument(metavar="FEATURE", help="FEATURE_DIRs or ensemble folders (seeds x numbers of traces)."),
    ],
    gt: GtOption,
    testset: Annotated[Path, typer.Option(metavar="FILE", help="Test set from `ferlctl testset`.")],
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="DIR", help="REPORT_DIR to write (report.json, report.html).")
    ],
    clip: Annotated[
        bool,
        typer.Option("--clip/--no-clip", help="Clip normalised outputs to [0, 1], the feature's range by definition."),
    ] = True,
    force: ForceOption = False,
) -> None:
    """MSE and MSE_norm of learned features against a ground truth, with the paper's figures."""
    from ferlctl.cli import display
    from ferlctl.runtime import set_threads

    claim(output, "ferlctl.report", [testset, *feature_dirs], force=force)
    from ferlctl.evaluate.pages.numbers import number
    from ferlctl.evaluate.report import evaluate as run_evaluate
    from ferlctl.evaluate.report import write_report
    from ferlctl.evaluate.scoring import constant_warnings

    set_threads(1)
    with display.progress_bar("") as bar:
        report = run_evaluate(feature_dirs, gt, testset, clip=clip, parameters={"gt": gt, "clip": clip}, progress=bar)
    write_report(output, report)
    doc = report.document
    above = doc["testset"]["above_table"] < doc["testset"]["states"]  # else the above-table column repeats MSE_norm
    columns = ("traces", "n", "MSE", "MSE_norm", "const 0", "const mean", *(("above",) if above else ()))
    display.table(
        f"{gt}: {len(doc['features'])} feature(s) on {doc['testset']['states']} test states "
        f"(clip {'on' if clip else 'off'}); n members, mean±SE; const: MSE of predicting 0 or the mean"
        + ("; above: MSE_norm with the EE above the table" if above else ""),
        columns,
        (
            (
                n,
                str(g["all"]["mse"]["n"]),
                _compact(g["all"]["mse"]),
                _compact(g["all"]["mse_norm"]),
                number(g["all"]["mse_zero"]["mean"]),
                number(g["all"]["mse_mean"]["mean"]),
                *((number(g["above_table"]["mse_norm"]["mean"]),) if above else ()),
            )
            for n, g in doc["groups"].items()
        ),
        right=columns,
    )
    balanced = "; ".join(
        f"{n} traces {_compact(g['all']['mse_balanced'])} ({number(g['all']['mse_balanced_zero']['mean'])})"
        for n, g in doc["groups"].items()
    )
    display.out.print(f"balanced MSE (mean of the MSE where the truth is > 0 and where not; predicting 0): {balanced}")
    for sentence in constant_warnings(doc):
        display.warning(sentence)
    display.out.print(f"report: {output / 'report.html'}")
