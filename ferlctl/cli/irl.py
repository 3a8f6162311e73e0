"""Rewards from demonstrations: ``irl`` (the deep ME-IRL baseline), ``learn-reward`` (FERL's weights only),
``evaluate-reward`` (the paper's two metrics) and ``simulate demos``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ferlctl.cli.options import ForceOption, OutputFile, SceneOption, claim, parameters
from ferlctl.vocabulary import Format

if TYPE_CHECKING:
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.reward.demos import Demos

DemosArgument = Annotated[
    Path, typer.Argument(metavar="DEMOS", help="Demonstrations from `ferlctl ingest --kind demos`.")
]
KnownOption = Annotated[
    list[str] | None, typer.Option("--known", metavar="NAME", help="A known feature (ground truth); repeat.")
]
CountOption = Annotated[
    int | None, typer.Option("--demos", metavar="N", help="Use N demonstrations drawn with the seed (default: all).")
]
SeedOption = Annotated[int, typer.Option(metavar="SEED", help="Seed of the demo draw, pair order and samples.")]
IterationsOption = Annotated[int, typer.Option(metavar="N", help="MaxEnt iterations (the authors': 50).")]
SamplesOption = Annotated[int, typer.Option(metavar="N", help="Induced trajectories per start-goal pair.")]


def _demos(path: Path, scene: Path | None, count: int | None, seed: int) -> tuple[RobotModel, Demos]:
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.reward.demos import choose_demos, read_demos
    from ferlctl.scene import load_scene

    model = RobotModel.load(None, None)
    demos = read_demos(path, model, objects=load_scene(scene).objects if scene else None)
    return model, choose_demos(demos, count, seed=seed)


def irl(
    demos: DemosArgument,
    output: Annotated[Path, typer.Option("-o", "--output", metavar="DIR", help="REWARD_DIR to write.")],
    known: KnownOption = None,
    scene: SceneOption = None,
    count: CountOption = None,
    seed: SeedOption = 0,
    iterations: IterationsOption = 50,
    samples: SamplesOption = 1,
    force: ForceOption = False,
) -> None:
    """Deep MaxEnt IRL (the paper's baseline): a 2 x 128 network on positions, with the known features."""
    recorded = parameters(locals(), exclude=("demos", "force"))
    from ferlctl.artefacts import provenance
    from ferlctl.cli import display
    from ferlctl.reward.irl import IrlOptions, MaxEntOptions, deep_maxent_irl, write_irl_reward
    from ferlctl.runtime import set_threads

    options = IrlOptions(maxent=MaxEntOptions(iterations=iterations, samples=samples, seed=seed))
    claim(output, "ferlctl.reward", [demos, scene], force=force)
    set_threads(1)
    model, chosen = _demos(demos, scene, count, seed)
    with display.progress_bar("ME-IRL") as bar:
        result = deep_maxent_irl(chosen, known or [], model=model, options=options, progress=bar)
    write_irl_reward(output, result, provenance("irl", [p for p in (demos, scene) if p], recorded))
    display.out.print(
        f"{output}: ME-IRL reward from {len(result.demos)} demonstrations, loss {result.losses[0]:.4g} -> "
        f"{result.losses[-1]:.4g}; plan with `ferlctl plan {output}/REWARD.json`"
    )


def learn_reward(
    demos: DemosArgument,
    output: OutputFile,
    feature: Annotated[
        list[str], typer.Option(metavar="NAME|DIR", help="A feature to weigh: a ground truth or a FEATURE_DIR; repeat.")
    ],
    scene: SceneOption = None,
    count: CountOption = None,
    seed: SeedOption = 0,
    iterations: IterationsOption = 50,
    samples: SamplesOption = 1,
    force: ForceOption = False,
) -> None:
    """FERL's divide and conquer: features fixed, only the weights theta learned by MaxEnt IRL."""
    from ferlctl.cli import display
    from ferlctl.reward.irl import MaxEntOptions
    from ferlctl.reward.learn_weights import WeightOptions, learn_weights
    from ferlctl.reward.terms import write_reward
    from ferlctl.runtime import set_threads

    options = WeightOptions(maxent=MaxEntOptions(iterations=iterations, samples=samples, seed=seed))
    claim(output, "ferlctl.reward", [demos, scene, *(Path(f) for f in feature if Path(f).exists())], force=force)
    set_threads(1)
    model, chosen = _demos(demos, scene, count, seed)
    with display.progress_bar("learning weights") as bar:
        learned = learn_weights(chosen, feature, model=model, options=options, progress=bar)
    write_reward(output, learned.reward)
    weights = ", ".join(f"{n} {w:.3g}" for n, w in learned.reward.weights().items())
    display.out.print(f"{output}: weights {weights}")


def evaluate_reward(
    rewards: Annotated[list[Path], typer.Argument(metavar="REWARD", help="REWARD.json files to score.")],
    truth: Annotated[Path, typer.Option("--gt-reward", metavar="FILE", help="The ground-truth REWARD.json.")],
    testset: Annotated[Path, typer.Option(metavar="FILE", help="Test set from `ferlctl testset`.")],
    pairs_file: Annotated[Path, typer.Option("--pairs", metavar="FILE", help="Pairs from `ferlctl pairs`.")],
    output: OutputFile,
    scene: SceneOption = None,
    force: ForceOption = False,
) -> None:
    """The paper's reward metrics: reward MSE on the test set, and behaviour regret of the induced plans."""
    recorded = parameters(locals(), exclude=("rewards", "force"))
    from ferlctl.artefacts import provenance, write_json
    from ferlctl.cli import display
    from ferlctl.evaluate.rewards import behaviour_accuracy, reward_accuracy
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.kinematics.states import read_states
    from ferlctl.planning.pairs import read_pairs
    from ferlctl.reward.terms import read_reward
    from ferlctl.runtime import set_threads
    from ferlctl.scene import load_scene

    claim(output, "ferlctl.reward-report", [*rewards, truth, testset, pairs_file, scene], force=force)
    set_threads(1)
    states, gt = read_states(testset, "test set"), read_reward(truth)
    loaded = {str(p): read_reward(p) for p in rewards}
    accuracy = {name: reward_accuracy(r, gt, states.x, states.layout) for name, r in loaded.items()}
    objects = load_scene(scene).objects if scene else {}
    with display.progress_bar("planning") as bar:
        bar.start("", 1)
        behaviour = behaviour_accuracy(loaded, gt, objects, read_pairs(pairs_file), model=RobotModel.load(None, None))
        bar.advance(1)
    summaries = {name: b.summary() for name, b in behaviour.items()}
    document = {
        "schema": "ferlctl.reward-report",
        "reward_mse": accuracy,
        "behaviour": summaries,
        "regret": "(ground-truth cost of the plan - best found) / (straight line - best found), per pair",
        "provenance": provenance("evaluate-reward", [*rewards, truth, testset, pairs_file], recorded),
    }
    write_json(output, document)
    display.table(
        f"{output}: rewards against {truth}",
        ("reward", "reward MSE", "mean regret", "pairs counted", "table held"),
        (
            (
                name,
                f"{accuracy[name]:.4f}" if name in accuracy else "-",
                f"{s['regret_mean']:.3f}" if s["regret_mean"] is not None else "-",
                f"{s['pairs_counted']}/{s['pairs']}",
                str(s["table_held"]),
            )
            for name, s in summaries.items()
        ),
    )


def simulate_demos(
    output: Annotated[Path, typer.Option("-o", "--output", metavar="PATH", help="Recording to write.")],
    task: Annotated[int, typer.Option(metavar="1|2|3", help="The paper's task whose true reward is demonstrated.")],
    scene: SceneOption = None,
    count: Annotated[int, typer.Option("-n", metavar="N", help="Number of demonstrations.")] = 10,
    seed: Annotated[int, typer.Option(metavar="SEED", help="Seed of pairs and noise.")] = 0,
    fmt: Annotated[Format, typer.Option("--format", help="Container to write.")] = Format.mcap,
    force: ForceOption = False,
) -> None:
    """Near-optimal demonstrations under a task's true reward (the planner with restarts and noise)."""
    from ferlctl.artefacts import staged_path
    from ferlctl.cli import display
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.runtime import set_threads
    from ferlctl.scene import Scene, load_scene
    from ferlctl.simulate.demos import simulate_demos as run

    claim(output, "ferlctl.recording", [scene], force=force)
    set_threads(1)
    with staged_path(output) as target:
        made = run(
            target,
            RobotModel.load(None, None),
            load_scene(scene) if scene else Scene({}),
            task,
            count,
            seed=seed,
            fmt=fmt,
        )
    display.out.print(f"{output}: {len(made.demos)} demonstrations of task {task}; ingest with --kind demos")
