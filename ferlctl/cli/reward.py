"""``ferlctl reward init|show``, ``ferlctl pairs`` and ``ferlctl plan``: rewards and the plans they induce."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ferlctl.cli.options import ForceOption, OutputFile, SceneOption, claim, parameters, parse_floats, seed_option
from ferlctl.errors import UsageError
from ferlctl.vocabulary import Format

_MIN_DISTANCE = 0.7  # the authors' generate_rand_start_goal: the end effector moves more than 0.7 m


def _terms(texts: list[str], ranges: list[str]) -> list[tuple[str, float, float | None]]:
    """``NAME=WEIGHT`` terms and ``NAME=RANGE`` overrides, as (feature, weight, range)."""
    spans: dict[str, float] = {}
    for text in ranges:
        name, _, value = text.rpartition("=")
        try:
            spans[name] = float(value)
        except ValueError:
            raise UsageError("give NAME=RANGE", parameter="range", value=text) from None
    terms = []
    for text in texts:
        name, _, value = text.rpartition("=")
        if not name:
            raise UsageError("give NAME=WEIGHT, e.g. table=10", parameter="term", value=text)
        try:
            weight = float(value)
        except ValueError:
            raise UsageError("the weight is not a number", parameter="term", value=text) from None
        terms.append((name, weight, spans.pop(name, None)))
    if spans:
        raise UsageError("names no term", parameter="range", value=",".join(spans))
    return terms


def reward_init(
    output: Annotated[Path, typer.Option("-o", "--output", metavar="FILE", help="REWARD.json to write.")],
    term: Annotated[
        list[str],
        typer.Option(
            metavar="NAME=WEIGHT",
            help="A term: a ground truth (table, coffee, laptop, human, proxemics, between_objects, module:function), "
            "efficiency, or a FEATURE_DIR / ensemble folder, with its weight theta. Repeat for each term.",
        ),
    ],
    range_: Annotated[
        list[str] | None,
        typer.Option("--range", metavar="NAME=RANGE", help="Normalising range of a term (default: the authors')."),
    ] = None,
    force: ForceOption = False,
) -> None:
    """Write a reward: cost(s) = sum_k theta_k phi_k(s) / range_k (reward = -cost)."""
    from ferlctl.cli import display

    parsed = _terms(term, range_ or [])
    claim(output, "ferlctl.reward", [Path(name) for name, _, _ in parsed if Path(name).exists()], force=force)
    from ferlctl.reward.terms import make_reward, make_term, write_reward

    reward = make_reward([make_term(name, weight, range_=span) for name, weight, span in parsed])
    write_reward(output, reward)
    _show_terms(str(output), reward)
    display.out.print(f"written: {output}")


def reward_show(reward: Annotated[Path, typer.Argument(metavar="REWARD", help="A REWARD.json.")]) -> None:
    """List a reward's terms, weights and ranges."""
    from ferlctl.reward.terms import read_reward

    _show_terms(str(reward), read_reward(reward))


def _show_terms(title: str, reward: object) -> None:
    from ferlctl.cli import display
    from ferlctl.reward.terms import Reward

    assert isinstance(reward, Reward)
    display.table(
        f"{title}: cost = sum of weight x feature / range",
        ("term", "feature", "weight", "range"),
        ((t.name, t.describe(), f"{t.weight:g}", f"{t.range:g}") for t in reward.terms),
        right=("weight", "range"),
    )


def pairs(
    output: OutputFile,
    n: Annotated[int, typer.Option("-n", metavar="N", help="Number of start-goal pairs.")] = 100,
    seed: Annotated[int, seed_option("Seed of the uniform joint draw.")] = 0,
    min_distance: Annotated[
        float, typer.Option(metavar="M", help="Keep pairs whose end effector moves more than this (m).")
    ] = _MIN_DISTANCE,
    robot: Annotated[str | None, typer.Option(metavar="NAME", help="Embedded robot (default j2s7s300).")] = None,
    force: ForceOption = False,
) -> None:
    """Draw start-goal pairs: joint angles uniform in [0, 2pi), kept when the end effector moves far enough."""
    recorded = parameters(locals(), exclude=("force",))
    from ferlctl.artefacts import provenance
    from ferlctl.cli import display
    from ferlctl.runtime import set_threads

    claim(output, "ferlctl.pairs", [], force=force)
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.planning.pairs import generate_pairs, write_pairs

    set_threads(1)
    drawn = generate_pairs(RobotModel.load(robot, None), n, seed=seed, min_distance=min_distance)
    write_pairs(output, drawn, provenance("pairs", [], recorded))
    moves = f"{drawn.distance.min():.2f}-{drawn.distance.max():.2f} m"
    display.out.print(f"{output}: {len(drawn.starts)} pairs, the end effector moves {moves}")


def plan(
    reward: Annotated[Path, typer.Argument(metavar="REWARD", help="A REWARD.json from `ferlctl reward init`.")],
    output: OutputFile,
    scene: SceneOption = None,
    pairs_file: Annotated[
        Path | None, typer.Option("--pairs", metavar="FILE", help="Start-goal pairs from `ferlctl pairs`.")
    ] = None,
    start: Annotated[
        str | None, typer.Option(metavar="Q", help="One start configuration: comma-separated joint angles (rad).")
    ] = None,
    goal: Annotated[str | None, typer.Option(metavar="Q", help="Its goal configuration (rad).")] = None,
    iterations: Annotated[int, typer.Option(metavar="N", help="Optimiser iterations (the authors': 50).")] = 70,
    starts: Annotated[
        int, typer.Option(metavar="N", help="The straight line and N-1 lifted starts (the authors': 1).")
    ] = 3,
    restarts: Annotated[
        int, typer.Option(metavar="N", help="Random restarts besides those starts; the best plan is kept.")
    ] = 3,
    keep: Annotated[
        int, typer.Option(metavar="N", help="Runs per pair kept after 10 iterations (0: all, the authors').")
    ] = 2,
    seed: Annotated[int, seed_option("Seed of the restarts.")] = 0,
    recording: Annotated[
        Path | None, typer.Option(metavar="PATH", help="Also write the plans as a JointState recording to replay.")
    ] = None,
    fmt: Annotated[Format, typer.Option("--format", help="Container of --recording.")] = Format.mcap,
    force: ForceOption = False,
) -> None:
    """Plan trajectories under a reward: the authors' 5-knot problem, batched over pairs, 41 waypoints."""
    recorded = parameters(locals(), exclude=("reward", "force", "recording"))
    import dataclasses

    import numpy as np

    from ferlctl.artefacts import provenance, staged_path
    from ferlctl.cli import display
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.planning.pairs import pairs_from_arrays, read_pairs
    from ferlctl.planning.problem import Solver
    from ferlctl.planning.trajectories import write_trajectories
    from ferlctl.recordings.writers import Session, write_recording
    from ferlctl.reward.cost import reward_planner
    from ferlctl.reward.terms import read_reward
    from ferlctl.runtime import set_threads
    from ferlctl.scene import load_scene

    if (pairs_file is None) == (start is None or goal is None):
        raise UsageError("give either `pairs_file` or both `start` and `goal`")
    solver = Solver(iterations=iterations, starts=starts, restarts=restarts, keep=keep, seed=seed)
    vectors = [np.array(parse_floats(text, name)) for text, name in ((start, "start"), (goal, "goal")) if text]
    claim(output, "ferlctl.plan", [reward, scene, pairs_file], force=force)
    if recording is not None:
        claim(recording, "ferlctl.recording", [reward, scene, pairs_file, output], force=force)
    set_threads(1)
    model = RobotModel.load(None, None)
    if pairs_file is not None:
        chosen = read_pairs(pairs_file)
    else:
        chosen = pairs_from_arrays(model, vectors[0][None], vectors[1][None])
    planner = reward_planner(read_reward(reward), load_scene(scene).objects if scene else {}, model=model)
    with display.progress_bar("planning") as bar:
        bar.start("", 1)
        result = planner.plan(chosen.starts, chosen.goals, solver)
        scores = planner.score(result.waypoints)
        bar.advance(1)
    inputs = [p for p in (reward, scene, pairs_file) if p is not None]
    details = {"problem": dataclasses.asdict(planner.problem), "solver": dataclasses.asdict(solver)}
    write_trajectories(output, model.joint_names, result, scores, details, provenance("plan", inputs, recorded))
    if recording is not None:
        session = Session(list(result.waypoints), model.joint_names, rate_hz=1.0 / planner.problem.timestep, hold=0)
        with staged_path(recording) as target:
            write_recording(target, session, fmt)
    improved = result.straight_objective + result.straight_penalty - result.objective - result.penalty
    display.out.print(
        f"{output}: {len(result.waypoints)} plans of {result.waypoints.shape[1]} waypoints; mean cost "
        f"{scores.total.mean():.4g}; better than the straight line on {int((improved > 0).sum())}; "
        f"table held on {int((result.violation <= 0).sum())}"
    )
