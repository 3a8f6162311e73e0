"""Deep maximum-entropy IRL (the paper's ME-IRL baseline, Sec. 4 and App. "ME-IRL Training Details").

The cost network reads the 27-D ``positions`` columns (7 frame xyz + 2 object xyz): 2 hidden layers of 128
units with leaky ReLU (also on the scalar output, as the authors' ``ReLuNet``), Xavier-normal weights with
the leaky-ReLU gain and zero biases; that scalar and the k known features (range-normalised) go through
one ``Linear(1 + k, 1)`` (PyTorch's default init) and a softplus: the cost C(s) >= 0, reward -C.

Training: per iteration, plan the induced trajectories of every demonstration's start-goal pair under the
current cost (batched); then, in shuffled pair order, one Adam step per pair on
``sum_t C(demo_t) - mean over samples of sum_t C(induced_t)`` (all 41 waypoints), whose gradient is the
paper's mean reward gradient over demonstrations minus over induced trajectories. The authors use one
induced sample (the planner's optimum), 50 iterations, lr 1e-3, weight decay 1e-3. After training the
min-max of the cost over the demonstration states is recorded (their ``update_normalizer``); the planner
and the artefact use the unnormalised cost, as the authors' (``norm=False``).

An IRL folder holds ``irl.json`` (columns, known features, architecture, normaliser, provenance) and
``weights.safetensors``; a REWARD.json term of kind ``irl`` (weight 1, range 1) points at it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.artefacts import atomic_directory, read_json, write_json
from ferlctl.errors import ArtefactError, UsageError
from ferlctl.features.network import NEGATIVE_SLOPE
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.planning.optimizer import Planner, Solver, straight_line
from ferlctl.progress import SILENT
from ferlctl.reward.terms import REWARD_FILE, Term, build_cost, make_reward, make_term, write_reward
from ferlctl.seeding import Stream, rng
from ferlctl.vocabulary import Sampling

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from ferlctl.kinematics.layout import StateLayout
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.progress import Progress
    from ferlctl.reward.demos import Demos
    from ferlctl.scene import Objects

IRL_SCHEMA = "ferlctl.irl"
IRL_FILE = "irl.json"
IRL_WEIGHTS = "weights.safetensors"
IRL_TERM = "irl"


def parameter_shapes(inputs: int, known: int, layers: int, units: int) -> list[tuple[int, int]]:
    """Shapes of [W1 (in, out), b1 (1, out), ..., W (1 + known, 1), b (1, 1)]: MLP to one unit, then the combiner."""
    widths = [inputs] + [units] * layers + [1]
    mlp = [shape for pair in itertools.pairwise(widths) for shape in (pair, (1, pair[1]))]
    return [*mlp, (1 + known, 1), (1, 1)]


def is_irl_dir(path: Path) -> bool:
    """Whether ``path`` is an IRL folder (has irl.json)."""
    return (Path(path) / IRL_FILE).is_file()


def known_terms(known: Sequence[str]) -> list[Term]:
    """Ground-truth terms (weight 1, the authors' ranges) for the known features an IRL cost combines."""
    terms = [make_term(name, 1.0) for name in known]
    odd = [t.name for t in terms if t.kind != "ground_truth"]
    if odd:
        msg = f"known feature(s) {', '.join(odd)}: an IRL cost combines ground-truth features only"
        raise UsageError(msg, parameter="known", value=list(known))
    if len({t.name for t in terms}) != len(terms):
        raise UsageError("a known feature may be named once", parameter="known", value=list(known))
    return terms


class IrlNetwork(torch.nn.Module):
    """The cost network: MLP on ``columns`` -> scalar, combined with the known features -> softplus."""

    def __init__(self, columns: list[str], known: list[Term], params: list[torch.Tensor]) -> None:
        super().__init__()
        self.columns = list(columns)
        self.known = list(known)
        self.params = torch.nn.ParameterList([torch.nn.Parameter(p.clone()) for p in params])

    @classmethod
    def initial(
        cls, columns: list[str], known: list[Term], *, layers: int, units: int, seed: int, dtype: torch.dtype
    ) -> IrlNetwork:
        """A fresh network: Xavier-normal (leaky-ReLU gain) MLP weights, zero biases, default-init combiner."""
        generator = torch.Generator().manual_seed(seed)
        gain = torch.nn.init.calculate_gain("leaky_relu", NEGATIVE_SLOPE)
        shapes = parameter_shapes(len(columns), len(known), layers, units)
        params: list[torch.Tensor] = []
        for fan_in, fan_out in shapes[:-2:2]:
            std = gain * math.sqrt(2.0 / (fan_in + fan_out))
            params += [torch.randn(fan_in, fan_out, generator=generator, dtype=torch.float64) * std]
            params += [torch.zeros(1, fan_out, dtype=torch.float64)]
        bound = 1.0 / math.sqrt(1 + len(known))  # torch.nn.Linear's default init, as the authors' combiner
        for shape in shapes[-2:]:
            params += [(torch.rand(*shape, generator=generator, dtype=torch.float64) * 2 - 1) * bound]
        return cls(columns, known, [p.to(dtype) for p in params])

    def forward(self, x: torch.Tensor, known: torch.Tensor) -> torch.Tensor:
        """(B,) cost of inputs (B, d) and range-normalised known features (B, k)."""
        hidden = x
        for layer in range(len(self.params) // 2 - 1):
            hidden = torch.nn.functional.leaky_relu(
                hidden @ self.params[2 * layer] + self.params[2 * layer + 1], NEGATIVE_SLOPE
            )
        combined = torch.cat([hidden, known.to(hidden.dtype)], 1) @ self.params[-2] + self.params[-1]
        return torch.nn.functional.softplus(combined).squeeze(1)


class IrlCost(torch.nn.Module):
    """An IRL network on the raw states of one layout: states (B, D) -> cost (B,); checks columns and objects."""

    def __init__(self, network: IrlNetwork, layout: StateLayout, *, dtype: torch.dtype = torch.float32) -> None:
        super().__init__()
        missing = [c for c in network.columns if c not in layout.columns]
        if missing:
            msg = (
                f"the IRL cost reads column(s) {', '.join(missing[:3])}, which the scene's raw state lacks "
                f"(objects: {', '.join(layout.objects) or 'none'})"
            )
            raise ArtefactError(msg)
        self.network = network.to(dtype)
        self.index: torch.Tensor
        self.register_buffer("index", torch.tensor([layout.columns.index(c) for c in network.columns]))
        self.known = build_cost(make_reward(network.known), layout, dtype=dtype) if network.known else None

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """(B,) cost."""
        known = self.known.features(states) if self.known is not None else states.new_zeros(len(states), 0)
        cost: torch.Tensor = self.network(states.index_select(1, self.index).to(self.network.params[0].dtype), known)
        return cost


def _known_json(term: Term) -> dict[str, Any]:
    return {"feature": term.feature, "range": term.range}


def write_irl(folder: Path, network: IrlNetwork, normaliser: tuple[float, float], record: dict[str, Any]) -> None:
    """An IRL folder: irl.json and weights.safetensors (``p0`` .. ``pN``)."""
    from safetensors.torch import save_file

    folder.mkdir(parents=True, exist_ok=True)
    save_file({f"p{i}": p.detach().contiguous() for i, p in enumerate(network.params)}, str(folder / IRL_WEIGHTS))
    units = int(network.params[0].shape[1])
    document = {
        "schema": IRL_SCHEMA,
        "schema_version": 1,
        "columns": network.columns,
        "known": [_known_json(t) for t in network.known],
        "architecture": {"inputs": len(network.columns), "layers": len(network.params) // 2 - 2, "units": units},
        "cost": "softplus(Linear(1+k,1)(cat(leaky_relu(MLP(columns)), known / range)))",
        "normaliser": {"min": normaliser[0], "max": normaliser[1], "over": "demonstration states"},
        "provenance": record,
    }
    write_json(folder / IRL_FILE, document)


def load_irl(folder: Path) -> IrlNetwork:
    """Read an IRL folder, weights checked against irl.json (never unpickles)."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    document = read_json(Path(folder) / IRL_FILE, "IRL cost")
    try:
        if document.get("schema") != IRL_SCHEMA:
            raise TypeError(document.get("schema"))
        columns = [str(c) for c in document["columns"]]
        known = [make_term(str(k["feature"]), 1.0, range_=float(k["range"])) for k in document["known"]]
        layers, units = int(document["architecture"]["layers"]), int(document["architecture"]["units"])
    except (KeyError, TypeError, ValueError) as err:
        msg = f"{folder}: not a valid IRL cost ({type(err).__name__}: {err})"
        raise ArtefactError(msg) from None
    try:
        tensors = load_file(str(Path(folder) / IRL_WEIGHTS))
    except (SafetensorError, OSError, ValueError) as err:
        msg = f"{folder}: unreadable IRL weights ({err})"
        raise ArtefactError(msg) from None
    expected = parameter_shapes(len(columns), len(known), layers, units)
    params = [tensors[f"p{i}"] for i in range(len(expected)) if f"p{i}" in tensors]
    if len(tensors) != len(expected) or [tuple(p.shape) for p in params] != expected:
        msg = f"{folder}: weights do not match the architecture in {IRL_FILE}"
        raise ArtefactError(msg)
    return IrlNetwork(columns, known, params)


@dataclass(frozen=True)
class MaxEntOptions:
    """The MaxEnt loop: iterations, induced samples per pair and how they are drawn, the planner's solver."""

    iterations: int = 50
    samples: int = 1
    sampling: Sampling = Sampling.restarts
    spread: float = 0.5
    solver: Solver = field(default_factory=Solver)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.iterations < 1:
            raise UsageError("run at least one iteration", parameter="iterations", value=self.iterations)
        if self.samples < 1:
            raise UsageError("draw at least one induced trajectory per pair", parameter="samples", value=self.samples)
        if not (math.isfinite(self.spread) and self.spread >= 0):
            raise UsageError("must be finite and not negative", parameter="spread", value=self.spread)
        object.__setattr__(self, "sampling", Sampling(self.sampling))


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
    planner: Planner, runs: Sequence[Run], options: MaxEntOptions, generators: Sequence[np.random.Generator]
) -> list[np.ndarray]:
    """Per run, (P, S, N, J) trajectories induced by the planner's current cost, S = ``options.samples``
    per pair; every run's pairs are planned in one batch (run r under member r of the grouped cost)."""
    samples = options.samples
    sizes = [len(run.demos.ids) for run in runs]
    starts = np.concatenate([run.demos.starts for run in runs])
    goals = np.concatenate([run.demos.goals for run in runs])
    groups = np.repeat(np.arange(len(runs)), sizes)
    if samples == 1 or options.sampling is Sampling.noise:
        waypoints = planner.plan(starts, goals, options.solver, groups=groups).waypoints
        result = []
        for part, generator in zip(np.split(waypoints, np.cumsum(sizes)[:-1]), generators, strict=True):
            tiled = np.repeat(part[:, None], samples, 1)
            tiled[:, 1:, 1:-1] += generator.normal(0.0, options.spread, tiled[:, 1:, 1:-1].shape)  # 0: the optimum
            result.append(tiled)
        return result
    knots = []
    for run, generator in zip(runs, generators, strict=True):
        start, goal = np.repeat(run.demos.starts, samples, 0), np.repeat(run.demos.goals, samples, 0)
        line = straight_line(torch.as_tensor(start), torch.as_tensor(goal), planner.problem.knots).numpy()
        shake = generator.normal(0.0, options.spread, (len(run.demos.ids), samples, *line.shape[1:]))
        shake[:, 0] = 0.0  # sample 0 starts from the straight line, as the authors' single sample
        shake[:, :, [0, -1]] = 0.0
        knots.append(line + shake.reshape(line.shape))
    plan = planner.plan(
        np.repeat(starts, samples, 0),
        np.repeat(goals, samples, 0),
        replace(options.solver, restarts=0),
        seed=np.concatenate(knots),
        groups=np.repeat(groups, samples),
    )
    flat = plan.waypoints.reshape(len(starts), samples, *plan.waypoints.shape[1:])
    return list(np.split(flat, np.cumsum(sizes)[:-1]))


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
    planner: Planner,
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
    for _ in range(options.iterations):
        samples = induced(planner, runs, options, generators)
        for r, (sampled, generator) in enumerate(zip(samples, generators, strict=True)):
            states = states_of(planner.builder, objects, sampled, planner.dtype)
            losses[r].append(float(np.mean([update(r, int(j), states[j]) for j in generator.permutation(len(states))])))
        if after is not None:
            after()
        progress.advance()
    return losses


def maxent_step(
    cost: torch.nn.Module, optimiser: torch.optim.Optimizer, demo: torch.Tensor, sampled: torch.Tensor
) -> float:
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
    maxent: MaxEntOptions = field(default_factory=MaxEntOptions)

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
    planner = Planner(
        make_reward([term]), objects, model=model, modules={IRL_TERM: GroupedCost(costs)}, members=len(runs)
    )
    demo_states = [states_of(builder, objects, run.demos.waypoints, planner.dtype) for run in runs]
    optimisers = [
        torch.optim.Adam(cost.network.parameters(), lr=options.lr, weight_decay=options.weight_decay) for cost in costs
    ]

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
            for entry in reward.provenance["inputs"]:  # name the folder where it will be, not the staging one
                entry["path"] = str(directory / folders[result.seed] / IRL_TERM)
            write_reward(folder / REWARD_FILE, reward)
    return [directory / folders[r.seed] / REWARD_FILE for r in results]
