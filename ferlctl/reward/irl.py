"""Deep maximum-entropy IRL (the paper's ME-IRL baseline, Sec. 4 and App. "ME-IRL Training Details"): the loop.

Training: per iteration, plan the induced trajectories of every demonstration's start-goal pair under the
current cost (batched); then, in shuffled pair order, one Adam step per pair on
``sum_t C(demo_t) - mean over samples of sum_t C(induced_t)`` (all 41 waypoints), whose gradient is the
paper's mean reward gradient over demonstrations minus over induced trajectories. The authors use one
induced sample (the planner's optimum), 50 iterations, lr 1e-3, weight decay 1e-3. After training the
min-max of the cost over the demonstration states is recorded (their ``update_normalizer``); the planner
and the artefact use the unnormalised cost, as the authors' (``norm=False``). The network and its folder
are :mod:`ferlctl.reward.irl_network`; the planner is handed the networks as a grouped cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.artefacts import atomic_directory
from ferlctl.errors import UsageError
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.planning.problem import Solver, straight_line
from ferlctl.progress import SILENT
from ferlctl.reward.adam import Adam
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.irl_network import IrlCost, IrlNetwork, known_terms, write_irl
from ferlctl.reward.terms import REWARD_FILE, Term, make_reward, write_reward
from ferlctl.seeding import Stream, rng
from ferlctl.vocabulary import Sampling

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from ferlctl.kinematics.model import RobotModel
    from ferlctl.planning.optimizer import Planner
    from ferlctl.progress import Progress
    from ferlctl.reward.cost import RewardCost
    from ferlctl.reward.demos import Demos
    from ferlctl.scene import Objects

#: The name of the ``irl`` term of the rewards the loop writes, and of their IRL folder.
IRL_TERM = "irl"


#: The induced plans' solver: the authors' 50 iterations, a problem leaving once a step gains less than
#: 1e-5 of its cost (warm-started plans start near their optimum and leave after about 14 iterations).
INDUCED = Solver(ftol=1e-5)


@dataclass(frozen=True)
class MaxEntOptions:
    """The MaxEnt loop: iterations, induced samples per pair and how they are drawn, the planner's solver, and
    whether each iteration's optimum starts from the previous iteration's (``warm``; the authors' start from
    the straight line every time, as these defaults do; :func:`warm_maxent` is ME-IRL's). The IRL cost moves
    little per iteration, so a warm start converges in a few solver iterations instead of running all."""

    iterations: int = 50
    samples: int = 1
    sampling: Sampling = Sampling.restarts
    spread: float = 0.5
    solver: Solver = field(default_factory=Solver)
    seed: int = 0
    warm: bool = False

    def __post_init__(self) -> None:
        if self.iterations < 1:
            raise UsageError("run at least one iteration", parameter="iterations", value=self.iterations)
        if self.samples < 1:
            raise UsageError("draw at least one induced trajectory per pair", parameter="samples", value=self.samples)
        if not (math.isfinite(self.spread) and self.spread >= 0):
            raise UsageError("must be finite and not negative", parameter="spread", value=self.spread)
        object.__setattr__(self, "sampling", Sampling(self.sampling))


def warm_maxent(**options: Any) -> MaxEntOptions:
    """ME-IRL's loop: induced optima warm-started from the previous iteration's, solved by ``INDUCED`` (10
    seeds x 10 demonstrations: about half the planning time of cold starts, and lower induced costs)."""
    return MaxEntOptions(**{"warm": True, "solver": INDUCED, **options})


@dataclass(frozen=True)
class Run:
    """One run of a batch: its seed (network init, pair order, sample noise) and its demonstrations."""

    seed: int
    demos: Demos


class GroupedCost(torch.nn.Module):
    """Several runs' state costs as one grouped reward term: state i is costed by member ``groups[i]``,
    so independent runs (seeds) plan in one batch while each keeps its own network."""

    grouped = True

    def __init__(self, members: Sequence[torch.nn.Module]) -> None:
        super().__init__()
        self.members = torch.nn.ModuleList(members)

    def forward(self, states: torch.Tensor, groups: torch.Tensor) -> torch.Tensor:
        """(B,) cost of states (B, D) whose members are ``groups`` (B,)."""
        order = torch.argsort(groups, stable=True)
        counts = torch.bincount(groups, minlength=len(self.members)).tolist()
        pieces = torch.split(states.index_select(0, order), counts)
        values = torch.cat([member(piece) for member, piece in zip(self.members, pieces, strict=True) if len(piece)])
        return values[torch.argsort(order)]


def induced(
    planner: Planner[RewardCost],
    runs: Sequence[Run],
    options: MaxEntOptions,
    generators: Sequence[np.random.Generator],
    previous: np.ndarray | None = None,
) -> tuple[list[np.ndarray], np.ndarray]:
    """Per run, (P, S, N, J) trajectories induced by the planner's current cost, S = ``options.samples``
    per pair; every run's pairs are planned in one batch (run r under member r of the grouped cost). The
    optimum (sample 0) starts from ``previous`` knots (every run's pairs, (sum P, K, J)) when given, else
    from the straight line; its knots are returned too, to warm-start the next iteration."""
    samples = options.samples
    sizes = [len(run.demos.ids) for run in runs]
    starts = np.concatenate([run.demos.starts for run in runs])
    goals = np.concatenate([run.demos.goals for run in runs])
    groups = np.repeat(np.arange(len(runs)), sizes)
    if samples == 1 or options.sampling is Sampling.noise:
        plan = planner.plan(starts, goals, options.solver, seed=previous, groups=groups)
        waypoints = plan.waypoints
        result = []
        for part, generator in zip(np.split(waypoints, np.cumsum(sizes)[:-1]), generators, strict=True):
            tiled = np.repeat(part[:, None], samples, 1)
            tiled[:, 1:, 1:-1] += generator.normal(0.0, options.spread, tiled[:, 1:, 1:-1].shape)  # 0: the optimum
            result.append(tiled)
        return result, plan.knots
    knots = []
    for run, generator in zip(runs, generators, strict=True):
        start, goal = np.repeat(run.demos.starts, samples, 0), np.repeat(run.demos.goals, samples, 0)
        line = straight_line(torch.as_tensor(start), torch.as_tensor(goal), planner.problem.knots).numpy()
        shake = generator.normal(0.0, options.spread, (len(run.demos.ids), samples, *line.shape[1:]))
        shake[:, 0] = 0.0  # sample 0 starts from the straight line, as the authors' single sample
        shake[:, :, [0, -1]] = 0.0
        knots.append(line + shake.reshape(line.shape))
    seeds = np.concatenate(knots).reshape(len(starts), samples, *knots[0].shape[1:])
    if previous is not None:
        seeds[:, 0] = previous
    plan = planner.plan(
        np.repeat(starts, samples, 0),
        np.repeat(goals, samples, 0),
        replace(options.solver, restarts=0),
        seed=seeds.reshape(-1, *seeds.shape[2:]),
        groups=np.repeat(groups, samples),
    )
    flat = plan.waypoints.reshape(len(starts), samples, *plan.waypoints.shape[1:])
    optima = plan.knots.reshape(len(starts), samples, *plan.knots.shape[1:])[:, 0]
    return list(np.split(flat, np.cumsum(sizes)[:-1])), optima


def states_of(builder: RawStateBuilder, objects: Objects, waypoints: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
    """Raw states (..., D) of joint configurations (..., J) in a scene, without autograd."""
    positions = np.array([objects[n] for n in objects], dtype=np.float64).reshape(len(objects), 3)
    flat = builder.build(waypoints.reshape(-1, waypoints.shape[-1]), positions if len(objects) else None)
    return torch.as_tensor(flat, dtype=dtype).reshape(*waypoints.shape[:-1], -1)


def shared_objects(runs: Sequence[Run]) -> Objects:
    """The scene every run's demonstrations share (a batch plans in one scene)."""
    if not runs:
        raise UsageError("no runs to train", parameter="seeds")
    objects = runs[0].demos.objects
    if any(run.demos.objects != objects for run in runs[1:]):
        raise UsageError("runs of one batch must share their scene's objects", parameter="demos")
    return objects


def maxent_loop(
    planner: Planner[RewardCost],
    runs: Sequence[Run],
    options: MaxEntOptions,
    update: Callable[[int, int, torch.Tensor], float],
    progress: Progress,
    label: str,
    after: Callable[[], None] | None = None,
) -> list[list[float]]:
    """Each iteration plans the induced samples of every run's pairs under the planner's current (grouped)
    cost, then calls ``update(run, pair, induced states (S, N, D))`` once per pair, in each run's own
    shuffled order (and ``after()``); returns each run's mean loss per iteration. Runs never interact:
    each has its own generator (``Stream.irl`` of its seed), parameters and optimiser."""
    generators = [rng(run.seed, Stream.irl) for run in runs]
    objects = shared_objects(runs)
    losses: list[list[float]] = [[] for _ in runs]
    progress.start(label, options.iterations)
    previous = None
    for _ in range(options.iterations):
        samples, optima = induced(planner, runs, options, generators, previous)
        previous = optima if options.warm else None
        for r, (sampled, generator) in enumerate(zip(samples, generators, strict=True)):
            states = states_of(planner.builder, objects, sampled, planner.dtype)
            losses[r].append(float(np.mean([update(r, int(j), states[j]) for j in generator.permutation(len(states))])))
        if after is not None:
            after()
        progress.advance()
    return losses


def maxent_step(cost: torch.nn.Module, optimiser: Adam, demo: torch.Tensor, sampled: torch.Tensor) -> float:
    """One step on ``sum_t C(demo_t) - mean_s sum_t C(sampled_st)`` for a demonstration's states (N, D) and
    its induced samples' (S, N, D): lowers the cost along the demonstration, raises it along the samples."""
    values = cost(torch.cat([demo, sampled.reshape(-1, sampled.shape[-1])]))
    loss = values[: len(demo)].sum() - values[len(demo) :].sum() / len(sampled)
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()
    return float(loss.detach())


@dataclass(frozen=True)
class IrlOptions:
    """ME-IRL: the authors' optimiser settings, network shape, input columns (groups) and MaxEnt loop."""

    lr: float = 1e-3
    weight_decay: float = 1e-3
    layers: int = 2
    units: int = 128
    subspace: tuple[str, ...] = ("positions",)
    maxent: MaxEntOptions = field(default_factory=warm_maxent)

    def __post_init__(self) -> None:
        if not (self.lr > 0 and self.weight_decay >= 0):
            raise UsageError("lr must be positive, weight_decay not negative", parameter="lr", value=self.lr)
        if self.layers < 1 or self.units < 1:
            raise UsageError("need at least one hidden layer of one unit", parameter="layers", value=self.layers)


@dataclass
class IrlResult:
    """A trained IRL cost, its normaliser over the demonstration states, and the mean loss per iteration."""

    network: IrlNetwork
    normaliser: tuple[float, float]
    losses: list[float]
    demos: list[int]
    seed: int


def deep_maxent_irl(
    demos: Demos,
    known: Sequence[str],
    *,
    model: RobotModel,
    options: IrlOptions | None = None,
    progress: Progress = SILENT,
) -> IrlResult:
    """Learn an IRL cost from demonstrations (each its own start-goal pair) in their scene."""
    options = options or IrlOptions()
    return deep_maxent_irl_runs(
        [Run(options.maxent.seed, demos)], known, model=model, options=options, progress=progress
    )[0]


def deep_maxent_irl_runs(
    runs: Sequence[Run],
    known: Sequence[str],
    *,
    model: RobotModel,
    options: IrlOptions | None = None,
    progress: Progress = SILENT,
) -> list[IrlResult]:
    """Independent IRL runs (one network per seed and its demonstrations) trained side by side: their
    induced trajectories are planned in one batch, each under its own network (``options.maxent.seed``
    is unused; every run's seed is its own). A run gives the same network as when trained alone."""
    options = options or IrlOptions()
    objects = shared_objects(runs)
    builder = RawStateBuilder(model, list(objects))
    terms = known_terms(known)
    columns = builder.layout.select(list(options.subspace))
    costs = [
        IrlCost(
            IrlNetwork.initial(
                columns, terms, layers=options.layers, units=options.units, seed=run.seed, dtype=torch.float32
            ),
            builder.layout,
        )
        for run in runs
    ]
    term = Term(IRL_TERM, "irl", 1.0, 1.0)
    planner = reward_planner(
        make_reward([term]), objects, model=model, modules={IRL_TERM: GroupedCost(costs)}, members=len(runs)
    )
    demo_states = [states_of(builder, objects, run.demos.waypoints, planner.dtype) for run in runs]
    optimisers = [Adam(cost.network.parameters(), lr=options.lr, weight_decay=options.weight_decay) for cost in costs]

    def update(run: int, pair: int, sampled: torch.Tensor) -> float:
        return maxent_step(costs[run], optimisers[run], demo_states[run][pair], sampled)

    losses = maxent_loop(planner, runs, options.maxent, update, progress, "IRL iterations")
    results = []
    for run, cost, states, loss in zip(runs, costs, demo_states, losses, strict=True):
        with torch.no_grad():
            values = cost(states.reshape(-1, states.shape[-1]))
        normaliser = (float(values.min()), float(values.max()))
        results.append(IrlResult(cost.network, normaliser, loss, list(run.demos.ids), run.seed))
    return results


def write_irl_rewards(directory: Path, results: Sequence[IrlResult], record: dict[str, Any]) -> list[Path]:
    """One run: a REWARD_DIR (REWARD.json with one ``irl`` term, weight 1, and the IRL folder ``irl/``);
    several: a folder of ``seed-<s>/`` REWARD_DIRs. Atomic; returns the REWARD.json paths."""
    directory = Path(directory)
    folders = {r.seed: Path() if len(results) == 1 else Path(f"seed-{r.seed}") for r in results}
    with atomic_directory(directory) as tmp:
        for result in results:
            folder = tmp / folders[result.seed]
            write_irl(folder / IRL_TERM, result.network, result.normaliser, {**record, "demos": result.demos})
            own = {**record, "seed": result.seed, "demos": result.demos}
            reward = make_reward([Term(IRL_TERM, "irl", 1.0, 1.0, path=folder / IRL_TERM)], own)
            final = str(directory / folders[result.seed] / IRL_TERM)  # where it will be, not the staging folder
            for entry in [*reward.provenance["inputs"], *reward.provenance["parameters"]["terms"]]:
                entry["path"] = final
            write_reward(folder / REWARD_FILE, reward)
    return [directory / folders[r.seed] / REWARD_FILE for r in results]
