"""The ferlctl command line: one thin command per stage; heavy imports happen inside the commands."""

from __future__ import annotations

import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from ferlctl import __version__
from ferlctl.errors import FerlError

app = typer.Typer(
    name="ferlctl",
    help="Feature Expansive Reward Learning from recorded robot sessions: recordings -> traces -> "
    "raw states -> learned features -> evaluation reports.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode="rich",
)
kinematics_app = typer.Typer(help="Check robot models against recorded frames.", no_args_is_help=True)
simulate_app = typer.Typer(help="Simulated teachers for robot-free runs.", no_args_is_help=True)
app.add_typer(kinematics_app, name="kinematics")
app.add_typer(simulate_app, name="simulate")
console = Console(stderr=True)
out = Console()


def _version(value: bool) -> None:
    if value:
        out.print(f"ferlctl {__version__}")
        raise typer.Exit


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """ferlctl: FERL (Bobu et al., HRI 2021) as a command-line pipeline."""


class Format(StrEnum):
    """Recording container kinds."""

    ros1 = "ros1"
    ros2 = "ros2"
    mcap = "mcap"


class Units(StrEnum):
    """Joint angle units in a recording."""

    auto = "auto"
    deg = "deg"
    rad = "rad"


class TimeBasis(StrEnum):
    """Which timestamp segmentation uses."""

    log = "log"
    header = "header"


class Kind(StrEnum):
    """What a recording holds."""

    traces = "traces"
    demos = "demos"


class Order(StrEnum):
    """Direction in which feature traces were taught."""

    increasing = "increasing"
    decreasing = "decreasing"


def _parameters(arguments: dict[str, object]) -> dict[str, object]:
    """A command's options for provenance (paths as strings, inputs and output left out)."""
    return {k: str(v) if isinstance(v, Path) else v for k, v in arguments.items() if k not in {"states", "output"}}


def _csv_list(text: str | None) -> list[str] | None:
    return [p.strip() for p in text.split(",") if p.strip()] if text else None


@app.command()
def ingest(
    inputs: Annotated[
        list[Path],
        typer.Argument(
            help="ROS1 .bag files, rosbag2 directories, .mcap files, or folders of them (one trace per file)."
        ),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Traces Parquet file to write.")],
    fmt: Annotated[
        Format | None, typer.Option("--format", help="Force the container format (default: detected).")
    ] = None,
    topic: Annotated[str | None, typer.Option(help="Joint topic (default: the only joint-like topic).")] = None,
    joints: Annotated[str | None, typer.Option(help="Comma-separated joint names to keep, in this order.")] = None,
    fields: Annotated[
        str | None, typer.Option(help="Numeric fields read as joints, e.g. 'joint1=j2s7s300_joint_1,...'.")
    ] = None,
    units: Annotated[Units, typer.Option(help="Angle units; auto trusts only types that say so.")] = Units.auto,
    time: Annotated[
        TimeBasis, typer.Option(help="Timestamp used for segmentation: log (record) or header stamp.")
    ] = TimeBasis.log,
    annotations: Annotated[
        str | None,
        typer.Option(
            help="std_msgs/String topic of trace_start/trace_end JSON events "
            "(default: a */annotations topic if present)."
        ),
    ] = None,
    segments: Annotated[
        Path | None, typer.Option(help="CSV trace,start_ns,end_ns[,start_label,end_label][,<obj>_x,_y,_z] (inclusive).")
    ] = None,
    trim: Annotated[
        float, typer.Option(help="Drop end samples whose joint-space step is below this (rad); 0 disables.")
    ] = 1e-3,
    kind: Annotated[Kind, typer.Option(help="Feature traces or task demonstrations.")] = Kind.traces,
    order: Annotated[
        Order | None,
        typer.Option(
            help="Feature value along a trace: increasing (low->high, as in the public FERL data) "
            "or decreasing (high->low, the paper's prose). Default: as the annotations state, else increasing."
        ),
    ] = None,
    scene: Annotated[Path | None, typer.Option(help="Scene YAML with named objects (xyz).")] = None,
    salvage: Annotated[bool, typer.Option(help="Read a truncated recording as far as it is intact.")] = False,
) -> None:
    """Turn ROS1/ROS2 bags and MCAP files into a Parquet traces dataset."""
    from ferlctl.commands import ingest_command

    ingest_command(
        inputs,
        output,
        fmt=fmt.value if fmt else None,
        topic=topic,
        joints=_csv_list(joints),
        fields=fields,
        units=units.value,
        time=time.value,
        annotations=annotations,
        segments=segments,
        trim=trim,
        kind=kind.value,
        order=order.value if order else None,
        scene=scene,
        salvage=salvage,
    )


RobotOption = Annotated[
    str | None, typer.Option("--robot", help="Embedded robot (default j2s7s300, the Kinova JACO2).")
]
UrdfOption = Annotated[Path | None, typer.Option("--urdf", help="URDF file of another robot.")]
BaseOption = Annotated[str | None, typer.Option("--base", help="Root link of the chain (with --ee).")]
EeOption = Annotated[str | None, typer.Option("--ee", help="End-effector link (default: the last movable frame).")]
ThreadsOption = Annotated[int, typer.Option("--threads", help="torch threads (1 is fastest for these small tensors).")]
AutoThreadsOption = Annotated[
    int | None, typer.Option("--threads", help="torch threads (default: 1 for one network, 2 for ensembles of 4+).")
]


class Precision(StrEnum):
    """Floating-point precision of kinematics."""

    float64 = "float64"
    float32 = "float32"


@app.command()
def states(
    traces: Annotated[Path, typer.Argument(help="Traces Parquet from `ferlctl ingest`.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="States Parquet file to write.")],
    robot: RobotOption = None,
    urdf: UrdfOption = None,
    base: BaseOption = None,
    ee: EeOption = None,
    scene: Annotated[Path | None, typer.Option(help="Scene YAML; per-trace objects of the traces win.")] = None,
    dtype: Annotated[
        Precision, typer.Option(help="Precision of the kinematics and the stored states.")
    ] = Precision.float64,
    threads: ThreadsOption = 1,
) -> None:
    """Forward kinematics from a URDF: joint angles -> the paper's raw state (angles, frames, objects)."""
    from ferlctl.commands import states_command

    states_command(
        traces, output, robot=robot, urdf=urdf, base=base, ee=ee, scene=scene, dtype=dtype.value, threads=threads
    )


@kinematics_app.command("check")
def kinematics_check(
    against: Annotated[
        list[Path], typer.Option("--against", help="Recorded frames: FERL .npz arrays or a states Parquet.")
    ],
    robot: RobotOption = None,
    urdf: UrdfOption = None,
    base: BaseOption = None,
    ee: EeOption = None,
    dtype: Annotated[Precision, typer.Option(help="Precision of the model's kinematics.")] = Precision.float64,
    tolerance: Annotated[float | None, typer.Option(help="Exit 1 when any error exceeds this.")] = None,
) -> None:
    """Per-frame error of a URDF against recorded frames: calibrate a robot model."""
    from ferlctl.commands import kinematics_check_command

    kinematics_check_command(against, robot=robot, urdf=urdf, base=base, ee=ee, dtype=dtype.value, tolerance=tolerance)


TracesOption = Annotated[int | None, typer.Option(help="Sample this many traces (per seed).")]
TraceIdsOption = Annotated[str | None, typer.Option(help="Comma-separated trace ids to train on.")]
SeedsOption = Annotated[
    str, typer.Option("--seeds", "--seed", help="Seed(s): 0, 0,3,5 or 0-9; several train as one ensemble.")
]
CandidatesOption = Annotated[
    str, typer.Option(help="Comma-separated candidate subspaces (groups joined by +) for automatic selection.")
]
SelectionEpochsOption = Annotated[int, typer.Option(help="Epochs per candidate in subspace selection.")]
SelectionFoldsOption = Annotated[
    int, typer.Option(help="1: the paper's single half split; 2: both halves held out in turn.")
]


def _trace_ids(text: str | None) -> list[int] | None:
    return [int(t) for t in text.split(",") if t.strip()] if text else None


@app.command("learn-feature")
def learn_feature(
    states: Annotated[Path, typer.Argument(help="States Parquet from `ferlctl states`.")],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="FEATURE_DIR to write (seed-<s>/ inside for several seeds).")
    ],
    subspace: Annotated[
        str, typer.Option(help="'auto' (held-out selection) or column groups, e.g. positions or positions+ee_rotation.")
    ] = "auto",
    candidates: CandidatesOption = "positions,ee_rotation",
    subspace_from: Annotated[
        Path | None, typer.Option(help="Reuse the choice in a SUBSPACE.json from `select-subspace`.")
    ] = None,
    traces: TracesOption = None,
    trace_ids: TraceIdsOption = None,
    seeds: SeedsOption = "0",
    layers: Annotated[int, typer.Option(help="Hidden layers.")] = 2,
    units: Annotated[int, typer.Option(help="Units per hidden layer.")] = 64,
    epochs: Annotated[int, typer.Option(help="Training epochs.")] = 100,
    batch: Annotated[int, typer.Option(help="Tuples per batch.")] = 32,
    lr: Annotated[float, typer.Option(help="Adam learning rate.")] = 1e-3,
    weight_decay: Annotated[float, typer.Option(help="Adam (L2) weight decay.")] = 1e-3,
    equivalence_repeat: Annotated[int, typer.Option(help="Copies of every start-start/end-end tuple.")] = 5,
    equivalence_weight: Annotated[float, typer.Option(help="Loss weight of those tuples.")] = 10.0,
    selection_epochs: SelectionEpochsOption = 10,
    selection_folds: SelectionFoldsOption = 2,
    threads: AutoThreadsOption = None,
) -> None:
    """Learn a feature from feature traces with the FERL preference loss (paper Eq. 1-3)."""
    params = _parameters(locals())
    from ferlctl.commands import learn_feature_command
    from ferlctl.features.trainer import TrainConfig

    learn_feature_command(
        states,
        output,
        subspace=subspace,
        candidates=candidates,
        subspace_from=subspace_from,
        seeds=seeds,
        threads=threads,
        parameters=params,
        traces=traces,
        trace_ids=_trace_ids(trace_ids),
        config=TrainConfig(layers=layers, units=units, epochs=epochs, batch=batch, lr=lr, weight_decay=weight_decay),
        selection_epochs=selection_epochs,
        selection_folds=selection_folds,
        repeat=equivalence_repeat,
        equivalence_weight=equivalence_weight,
    )


@app.command("select-subspace")
def select_subspace(
    states: Annotated[Path, typer.Argument(help="States Parquet from `ferlctl states`.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="SUBSPACE.json to write.")],
    candidates: CandidatesOption = "positions,ee_rotation",
    traces: TracesOption = None,
    trace_ids: TraceIdsOption = None,
    seeds: SeedsOption = "0",
    selection_epochs: SelectionEpochsOption = 10,
    selection_folds: SelectionFoldsOption = 2,
    threads: AutoThreadsOption = None,
) -> None:
    """Choose the input subspace: train each candidate on half the traces, score the FERL loss on the rest."""
    params = _parameters(locals())
    from ferlctl.commands import select_subspace_command

    select_subspace_command(
        states,
        output,
        candidates=candidates,
        seeds=seeds,
        threads=threads,
        parameters=params,
        traces=traces,
        trace_ids=_trace_ids(trace_ids),
        selection_epochs=selection_epochs,
        selection_folds=selection_folds,
    )


@app.command()
def show(feature_dir: Annotated[Path, typer.Argument(help="A FEATURE_DIR from `ferlctl learn-feature`.")]) -> None:
    """Summarise a learned feature."""
    from ferlctl.commands import show_command

    show_command(feature_dir)


@app.command()
def apply(
    feature_dir: Annotated[Path, typer.Argument(help="A FEATURE_DIR.")],
    states: Annotated[Path, typer.Argument(help="States Parquet (any states with the feature's columns).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Values Parquet to write.")],
    clip: Annotated[bool, typer.Option(help="Clip the normalised value to [0, 1].")] = True,
) -> None:
    """Evaluate a learned feature on states."""
    from ferlctl.commands import apply_command

    apply_command(feature_dir, states, output, clip=clip)


@app.command("testset")
def draw_testset(
    output: Annotated[Path, typer.Option("-o", "--output", help="Test-set Parquet to write.")],
    scene: Annotated[Path | None, typer.Option(help="Scene YAML with the objects the ground truth needs.")] = None,
    robot: RobotOption = None,
    urdf: UrdfOption = None,
    count: Annotated[int, typer.Option("-n", help="Number of test states.")] = 10_000,
    seed: Annotated[int, typer.Option(help="Seed of the joint-angle draw.")] = 0,
    above_table: Annotated[bool, typer.Option(help="Keep only states with the end effector above the table.")] = False,
) -> None:
    """Draw evaluation states: joint angles uniform in [0, 2pi), through the kinematics stage."""
    from ferlctl.commands import testset_command

    testset_command(output, scene=scene, robot=robot, urdf=urdf, count=count, seed=seed, above_table=above_table)


@app.command()
def evaluate(
    feature_dirs: Annotated[list[Path], typer.Argument(help="FEATURE_DIRs (seeds x numbers of traces).")],
    gt: Annotated[
        str,
        typer.Option(help="Ground truth: table, coffee, laptop, human, proxemics, between_objects or module:function."),
    ],
    testset: Annotated[Path, typer.Option(help="Test set from `ferlctl testset`.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="REPORT_DIR to write (report.json, report.html).")],
    clip: Annotated[
        bool, typer.Option(help="Clip normalised outputs to [0, 1], the feature's range by definition.")
    ] = True,
) -> None:
    """MSE and MSE_norm of learned features against a ground truth, with the paper's figures."""
    from ferlctl.commands import evaluate_command

    evaluate_command(feature_dirs, output, gt=gt, testset=testset, clip=clip)


@simulate_app.command("traces")
def simulate_traces(
    output: Annotated[Path, typer.Option("-o", "--output", help="Recording to write (a directory for ros2).")],
    gt: Annotated[str, typer.Option(help="Ground truth the simulated person teaches.")],
    scene: Annotated[Path | None, typer.Option(help="Scene YAML with the objects the ground truth needs.")] = None,
    count: Annotated[int, typer.Option("-n", help="Number of traces.")] = 20,
    fmt: Annotated[Format, typer.Option("--format", help="Container to write.")] = Format.mcap,
    seed: Annotated[int, typer.Option(help="Seed of starts, noise and violations.")] = 0,
    robot: RobotOption = None,
    urdf: UrdfOption = None,
    order: Annotated[
        Order, typer.Option(help="Write traces high->low (decreasing, the paper's protocol) or low->high.")
    ] = Order.decreasing,
) -> None:
    """Simulate a person giving feature traces (gradient of the ground truth plus noise), as a real recording."""
    from ferlctl.commands import simulate_command

    simulate_command(
        output, gt=gt, scene=scene, count=count, fmt=fmt.value, seed=seed, robot=robot, urdf=urdf, order=order.value
    )


def main() -> None:
    """Console entry point: user errors become one line on stderr and a non-zero exit code."""
    try:
        app()  # standalone: usage errors exit 2 with click's message
    except FerlError as err:
        console.print(f"[bold red]error:[/] {err}", highlight=False, soft_wrap=True)
        sys.exit(err.exit_code)
