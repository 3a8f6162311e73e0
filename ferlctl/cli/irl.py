"""Rewards from demonstrations: ``irl`` (the deep ME-IRL baseline), ``learn-reward`` (FERL's weights only) and
``evaluate-reward`` (the paper's two metrics)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ferlctl.cli.options import ForceOption, SceneOption, claim, parameters
from ferlctl.errors import UsageError
from ferlctl.vocabulary import Behaviours, Sampling

if TYPE_CHECKING:
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.reward.irl import Run

DemosArgument = Annotated[
    Path, typer.Argument(metavar="DEMOS", help="Demonstrations from `ferlctl ingest --kind demos`.")
]
KnownOption = Annotated[
    list[str] | None, typer.Option("--known", metavar="NAME", help="A known feature (ground truth); repeat.")
]
CountOption = Annotated[
    int | None, typer.Option("--demos", metavar="N", help="Use N demonstrations drawn with each seed (default: all).")
]
SeedsOption = Annotated[
    str,
    typer.Option(
        "--seeds", metavar="SEEDS", help="Seed(s) of the demo draw, init, pair order and samples: 0, 0,3,5 or 0-9."
    ),
]
StrataOption = Annotated[
    Path | None,
    typer.Option(
        metavar="CSV", help="demo,group per demonstration: draw --demos N in equal shares per group (the authors')."
    ),
]
IterationsOption = Annotated[int, typer.Option(metavar="N", help="MaxEnt iterations (the authors': 50).")]
SamplesOption = Annotated[int, typer.Option(metavar="N", help="Induced trajectories per start-goal pair.")]
SamplingOption = Annotated[
    Sampling,
    typer.Option(help="More than one sample: local optima from noisy starts, or the optimum plus waypoint noise."),
]
SpreadOption = Annotated[
    float, typer.Option(metavar="RAD", help="Noise of the restarts' starts or of the waypoints (std, rad).")
]


def _runs(
    path: Path, scene: Path | None, count: int | None, seeds: str, strata: Path | None
) -> tuple[RobotModel, list[Run]]:
    """The model and one run per seed, each with its own draw of demonstrations."""
    from ferlctl.cli.options import parse_seeds
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.reward.demos import choose_demos, read_demos, read_strata
    from ferlctl.reward.irl import Run
    from ferlctl.scene import load_scene

    model = RobotModel.load(None, None)
    demos = read_demos(path, model, objects=load_scene(scene).objects if scene else None)
    groups = read_strata(strata, demos) if strata else None
    return model, [Run(s, choose_demos(demos, count, seed=s, strata=groups)) for s in parse_seeds(seeds)]


def _inputs(*paths: Path | None) -> list[Path]:
    return [p for p in paths if p is not None]


def irl(
    demos: DemosArgument,
    output: Annotated[
        Path, typer.Option("-o", "--output", metavar="DIR", help="REWARD_DIR to write (several seeds: seed-<s>/ each).")
    ],
    known: KnownOption = None,
    scene: SceneOption = None,
    count: CountOption = None,
    seeds: SeedsOption = "0",
    strata: StrataOption = None,
    iterations: IterationsOption = 50,
    samples: SamplesOption = 1,
    sampling: SamplingOption = Sampling.restarts,
    spread: SpreadOption = 0.5,
    force: ForceOption = False,
) -> None:
    """Deep MaxEnt IRL (the paper's baseline): a 2 x 128 network on positions, with the known features."""
    recorded = parameters(locals(), exclude=("demos", "force"))
    from ferlctl.artefacts import provenance
    from ferlctl.cli import display
    from ferlctl.reward.irl import IrlOptions, deep_maxent_irl_runs, warm_maxent, write_irl_rewards
    from ferlctl.runtime import set_threads

    options = IrlOptions(maxent=warm_maxent(iterations=iterations, samples=samples, sampling=sampling, spread=spread))
    claim(output, "ferlctl.reward", _inputs(demos, scene, strata), force=force)
    set_threads(1)
    model, runs = _runs(demos, scene, count, seeds, strata)
    with display.progress_bar(f"ME-IRL, {len(runs)} run(s)") as bar:
        results = deep_maxent_irl_runs(runs, known or [], model=model, options=options, progress=bar)
    record = provenance("irl", _inputs(demos, scene, strata), recorded)
    written = write_irl_rewards(output, results, record)
    losses = "; ".join(f"seed {r.seed} {r.losses[0]:.4g} -> {r.losses[-1]:.4g}" for r in results)
    display.out.print(
        f"{output}: ME-IRL reward(s) from {len(results[0].demos)} demonstrations each, loss {losses}; "
        f"plan with `ferlctl plan {written[0]}`"
    )


def learn_reward(
    demos: DemosArgument,
    output: Annotated[
        Path,
        typer.Option(
            "-o", "--output", metavar="FILE", help="REWARD.json to write (several seeds: a folder of seed-<s>/)."
        ),
    ],
    feature: Annotated[
        list[str], typer.Option(metavar="NAME|DIR", help="A feature to weigh: a ground truth or a FEATURE_DIR; repeat.")
    ],
    scene: SceneOption = None,
    count: CountOption = None,
    seeds: SeedsOption = "0",
    strata: StrataOption = None,
    iterations: IterationsOption = 50,
    samples: SamplesOption = 1,
    sampling: SamplingOption = Sampling.restarts,
    spread: SpreadOption = 0.5,
    force: ForceOption = False,
) -> None:
    """FERL's divide and conquer: features fixed, only the weights theta learned by MaxEnt IRL."""
    recorded = parameters(locals(), exclude=("demos", "force"))
    from ferlctl.artefacts import provenance
    from ferlctl.cli import display
    from ferlctl.reward.irl import MaxEntOptions
    from ferlctl.reward.learn_weights import WeightOptions, learn_weights_runs
    from ferlctl.reward.terms import write_rewards
    from ferlctl.runtime import set_threads

    options = WeightOptions(
        maxent=MaxEntOptions(iterations=iterations, samples=samples, sampling=sampling, spread=spread)
    )
    folders = [Path(f) for f in feature if Path(f).exists()]
    claim(output, "ferlctl.reward", [*_inputs(demos, scene, strata), *folders], force=force)
    set_threads(1)
    model, runs = _runs(demos, scene, count, seeds, strata)
    with display.progress_bar(f"learning weights, {len(runs)} run(s)") as bar:
        learned = learn_weights_runs(runs, feature, model=model, options=options, progress=bar)
    inputs = [*_inputs(demos, scene, strata), *folders]
    rewards = {
        run.seed: replace(
            result.reward,
            provenance=provenance("learn-reward", inputs, {**result.reward.provenance["parameters"], **recorded}),
        )
        for run, result in zip(runs, learned, strict=True)
    }
    write_rewards(output, rewards)
    for seed, reward in rewards.items():
        weights = ", ".join(f"{n} {w:.3g}" for n, w in reward.weights().items())
        display.out.print(f"{output}: seed {seed}: weights {weights}")


def evaluate_reward(
    rewards: Annotated[
        list[Path],
        typer.Argument(metavar="REWARD", help="REWARD.json files, REWARD_DIRs or folders of seed-<s>/ rewards."),
    ],
    truth: Annotated[Path, typer.Option("--gt-reward", metavar="FILE", help="The ground-truth REWARD.json.")],
    testset: Annotated[Path, typer.Option(metavar="FILE", help="Test set from `ferlctl testset`.")],
    output: Annotated[Path, typer.Option("-o", "--output", metavar="DIR", help="REPORT_DIR to write.")],
    pairs_file: Annotated[
        Path | None, typer.Option("--pairs", metavar="FILE", help="Pairs from `ferlctl pairs` (for behaviour).")
    ] = None,
    scene: SceneOption = None,
    behaviour: Annotated[
        Behaviours, typer.Option(help="Which rewards to plan the pairs under: per method the most data, all, none.")
    ] = Behaviours.largest,
    plane_of: Annotated[
        str, typer.Option(metavar="FEATURE", help="Draw the reward maps on this feature's projection.")
    ] = "laptop",
    force: ForceOption = False,
) -> None:
    """The paper's reward comparison: reward MSE against the amount of data, behaviour regret, reward maps."""
    recorded = parameters(locals(), exclude=("rewards", "force"))
    from ferlctl.artefacts import provenance
    from ferlctl.cli import display
    from ferlctl.evaluate.pages.output import write_report
    from ferlctl.evaluate.reward_report import build_reward_page
    from ferlctl.evaluate.rewards import study_rewards
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.kinematics.states import read_states
    from ferlctl.planning.pairs import read_pairs
    from ferlctl.reward.terms import read_reward, reward_files
    from ferlctl.runtime import set_threads
    from ferlctl.scene import load_scene

    if behaviour is not Behaviours.none and pairs_file is None:
        raise UsageError("planning the rewards needs start-goal pairs", parameter="pairs_file")
    files = [f for path in rewards for f in reward_files(path)]
    claim(output, "ferlctl.reward-report", [*rewards, truth, testset, pairs_file, scene], force=force)
    set_threads(1)
    states, gt = read_states(testset, "test set"), read_reward(truth)
    loaded = {f: read_reward(f) for f in files}
    pairs = read_pairs(pairs_file) if pairs_file is not None and behaviour is not Behaviours.none else None
    objects = load_scene(scene).objects if scene else {}
    with display.progress_bar("evaluating rewards") as bar:
        study = study_rewards(
            loaded,
            gt,
            states.x,
            states.layout,
            objects,
            pairs,
            model=RobotModel.load(None, None),
            behaviours=behaviour,
            progress=bar,
        )
    inputs = [*files, truth, testset, *(p for p in (pairs_file, scene) if p is not None)]
    study.document["provenance"] = provenance("evaluate-reward", inputs, recorded)
    write_report(output, study.document, build_reward_page(study, states, plane_of))
    from ferlctl.evaluate.pages.numbers import mean_se

    rows = []
    for method, entry in study.document["methods"].items():
        planned = entry["behaviour"]
        for amount, mse in entry["mse"].items():
            shown = planned and amount.isdigit() and int(amount) in planned["amounts"]
            regret = f"{planned['regret']['mean']:.3f}" if shown else "-"
            rows.append((method, amount, str(mse["n"]), mean_se(mse), regret))
    display.table(
        f"{output}: {len(files)} reward(s) against {truth}", ("method", "N", "seeds", "reward MSE", "mean regret"), rows
    )
