"""The planner: gradients, upsampling, the straight-line and reference checks, the table, batching, scoring."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from ferlctl.artefacts import provenance
from ferlctl.errors import ArtefactError, UsageError
from ferlctl.features.suggest import read_starts
from ferlctl.groundtruth import resolve
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.optimizer import Planner
from ferlctl.planning.pairs import generate_pairs, read_pairs, write_pairs
from ferlctl.planning.problem import AUTHORS, PLAN, TABLE_LIMIT, Problem, Solver
from ferlctl.planning.trajectories import read_trajectories, write_trajectories
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.terms import make_reward, make_term
from ferlctl.scene import load_scene
from tests.reward.make_feature import LAPTOP_SCENE, make_feature

OBJECTS = load_scene(LAPTOP_SCENE).objects
TASK = [("coffee", 0.0), ("table", 10.0), ("laptop", 10.0)]


@pytest.fixture(autouse=True)
def one_thread() -> None:
    torch.set_num_threads(1)


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel.load()


@pytest.fixture(scope="module")
def task_planner(model: RobotModel) -> Planner:
    return reward_planner(make_reward([make_term(f, w) for f, w in TASK]), OBJECTS, model=model)


def ee_z(model: RobotModel, q: np.ndarray) -> np.ndarray:
    _, positions = model.frames(torch.as_tensor(q.reshape(-1, 7), dtype=torch.float64), [model.ee_frame])
    return positions[:, 0, 2].numpy().reshape(q.shape[:-1])


def test_gradients_through_kinematics_features_and_cost(model: RobotModel, tmp_path: Path) -> None:
    feature = make_feature(tmp_path / "learned", 0)
    reward = make_reward(
        [*(make_term(f, w) for f, w in TASK), make_term(str(feature), 5.0), make_term("efficiency", 1)]
    )
    planner = reward_planner(reward, OBJECTS, model=model, problem=Problem(table_limit=0.3), dtype=torch.float64)
    pairs = generate_pairs(model, 2, seed=4)
    start, goal = torch.as_tensor(pairs.starts), torch.as_tensor(pairs.goals)
    inner = torch.as_tensor(np.random.default_rng(1).normal(0, 0.3, (2, 21))) + torch.cat(
        [(start + (goal - start) * f).unsqueeze(1) for f in (0.25, 0.5, 0.75)], 1
    ).reshape(2, 21)
    inner.requires_grad_(True)

    def total(x: torch.Tensor) -> torch.Tensor:
        cost, penalty = planner.objective(planner.knots_of(start, goal, x))
        return cost + penalty

    with torch.no_grad():
        assert float(planner.objective(planner.knots_of(start, goal, inner))[1].sum()) > 0  # the penalty is active
    assert torch.autograd.gradcheck(total, (inner,), eps=1e-6, atol=1e-5, rtol=1e-4)


def test_upsampling_is_the_authors_linear_interpolation(task_planner: Planner) -> None:
    problem = task_planner.problem
    assert problem.waypoints == 41
    np.testing.assert_allclose(problem.times(), np.arange(41) * 0.5)
    knots = np.random.default_rng(0).normal(size=(5, 7))
    waypoints = problem.upsample_matrix() @ knots
    for i in range(41):  # knot k at t = 5k s; in between, on the joint-space segment
        k, j = divmod(i, 10)
        expected = knots[k] if j == 0 else knots[k] + (j / 10) * (knots[k + 1] - knots[k])
        np.testing.assert_allclose(waypoints[i], expected, atol=1e-12)


def test_every_one_of_100_pairs_beats_the_straight_line_and_holds_the_table(
    model: RobotModel, task_planner: Planner
) -> None:
    pairs = generate_pairs(model, 100, seed=0)
    plan = task_planner.plan(pairs.starts, pairs.goals)
    np.testing.assert_allclose(plan.waypoints[:, 0], pairs.starts, atol=1e-6)
    np.testing.assert_allclose(plan.waypoints[:, -1], pairs.goals, atol=1e-6)
    z = ee_z(model, plan.waypoints)
    assert (z >= TABLE_LIMIT).all(), z.min()  # at every upsampled waypoint, float64 kinematics
    straight = np.linspace(0, 1, 41)[None, :, None] * (pairs.goals - pairs.starts)[:, None] + pairs.starts[:, None]
    straight_feasible = (ee_z(model, straight) >= TABLE_LIMIT).all(1)
    # A straight line through the table is no trajectory: any plan that holds the table beats it.
    beats = (plan.objective < plan.straight_objective) | ~straight_feasible
    assert beats.all(), np.flatnonzero(~beats)
    assert (plan.objective < plan.straight_objective)[straight_feasible].all()


def test_the_default_keeps_a_run_that_holds_the_table(model: RobotModel, tmp_path: Path) -> None:
    """Under a learned feature, one of these 100 pairs' cheapest run ended 1.7 mm below the table when its 70
    iterations ran out (the penalty's margin is 1 cm); a run of the pair that holds the table is kept instead."""
    feature = make_feature(tmp_path / "laptop", 0, epochs=30)
    reward = make_reward([make_term("coffee", 0), make_term("table", 10), make_term(str(feature), 10)])
    pairs = generate_pairs(model, 100, seed=0)
    plan = reward_planner(reward, OBJECTS, model=model).plan(pairs.starts, pairs.goals, PLAN)
    z = ee_z(model, plan.waypoints)
    assert (z >= TABLE_LIMIT).all(), (z.min(), np.flatnonzero((z < TABLE_LIMIT).any(1)))
    assert (plan.violation == 0).all()


@pytest.mark.slow
def test_restarts_reach_99_percent_of_a_long_many_restart_reference(model: RobotModel) -> None:
    reward = make_reward([make_term(f, w) for f, w in TASK])
    planner = reward_planner(reward, OBJECTS, model=model, dtype=torch.float64)
    pairs = generate_pairs(model, 6, seed=3)
    ours = planner.plan(pairs.starts, pairs.goals, Solver(iterations=100, restarts=8))
    reference = planner.plan(pairs.starts, pairs.goals, Solver(iterations=500, restarts=8, seed=7, gtol=1e-9))
    assert (reference.violation == 0).all()
    gained = (ours.straight_objective - ours.objective).sum()
    best = (reference.straight_objective - reference.objective).sum()
    assert gained >= 0.99 * best, gained / best


def test_problems_do_not_couple_in_a_batch(model: RobotModel, task_planner: Planner) -> None:
    pairs = generate_pairs(model, 5, seed=2)
    planner = reward_planner(make_reward([make_term(f, w) for f, w in TASK]), OBJECTS, model=model, dtype=torch.float64)
    together = planner.plan(pairs.starts, pairs.goals, Solver(iterations=20))
    alone = planner.plan(pairs.starts[2:3], pairs.goals[2:3], Solver(iterations=20))
    np.testing.assert_allclose(together.knots[2], alone.knots[0], atol=1e-8)
    assert together.iterations[2] == alone.iterations[0]


def test_starts_of_a_pair_are_culled_together_and_never_couple_with_other_pairs(model: RobotModel) -> None:
    pairs = generate_pairs(model, 4, seed=2)
    planner = reward_planner(make_reward([make_term(f, w) for f, w in TASK]), OBJECTS, model=model, dtype=torch.float64)
    solver = Solver(iterations=20, starts=3, keep=1, cull=5)
    together = planner.plan(pairs.starts, pairs.goals, solver)
    alone = planner.plan(pairs.starts[1:2], pairs.goals[1:2], solver)
    np.testing.assert_allclose(together.knots[1], alone.knots[0], atol=1e-8)
    culled = planner.plan(pairs.starts, pairs.goals, Solver(iterations=20, starts=3, keep=1, cull=0))
    np.testing.assert_array_equal(culled.restart, np.zeros(4))  # at 0 iterations the straight line is cheapest


def test_lifted_starts_raise_the_end_effector_over_the_straight_line(model: RobotModel, task_planner: Planner) -> None:
    pairs = generate_pairs(model, 5, seed=1)
    line = torch.as_tensor(
        np.linspace(0, 1, 5)[None, 1:-1, None] * (pairs.goals - pairs.starts)[:, None] + pairs.starts[:, None]
    )
    lifted = task_planner._lifted(line.float(), 0.25)
    rise = ee_z(model, lifted.double().numpy()) - ee_z(model, line.numpy())
    assert np.median(rise) == pytest.approx(0.25, abs=0.01)  # three Gauss-Newton steps: most land on it
    assert (rise > 0).mean() > 0.8


def test_the_default_plans_better_than_the_authors_setting(model: RobotModel, task_planner: Planner) -> None:
    pairs = generate_pairs(model, 12, seed=0)
    default = task_planner.plan(pairs.starts, pairs.goals, PLAN)
    authors = task_planner.plan(pairs.starts, pairs.goals, AUTHORS)
    assert (default.violation == 0).all()
    assert (
        default.objective.sum()
        < authors.objective.sum() - 0.02 * (authors.straight_objective - authors.objective).sum()
    )


def test_per_pair_weights_plan_each_pair_as_its_own_reward(model: RobotModel) -> None:
    pairs = generate_pairs(model, 3, seed=4)
    grid = np.array([[0.0, 10.0, 10.0], [5.0, 2.0, 0.0], [0.0, 0.0, 20.0]])
    planner = reward_planner(make_reward([make_term(f, w) for f, w in TASK]), OBJECTS, model=model, dtype=torch.float64)
    solver = Solver(iterations=15)
    batch = planner.plan(pairs.starts, pairs.goals, solver, weights=grid)
    for i, weights in enumerate(grid):
        reward = make_reward([make_term(f, w) for (f, _), w in zip(TASK, weights, strict=True)])
        alone = reward_planner(reward, OBJECTS, model=model, dtype=torch.float64).plan(
            pairs.starts[i : i + 1], pairs.goals[i : i + 1], solver
        )
        np.testing.assert_allclose(batch.knots[i], alone.knots[0], atol=1e-8)
        np.testing.assert_allclose(batch.objective[i], alone.objective[0], rtol=1e-10)
    with pytest.raises(UsageError, match=r"weights: expected finite state-term weights of shape \(3, 3\)"):
        planner.plan(pairs.starts, pairs.goals, solver, weights=grid[:, :2])


def test_scores_sum_features_over_waypoints_after_the_start(model: RobotModel) -> None:
    reward = make_reward([make_term("table", 10), make_term("laptop", 4), make_term("efficiency", 2)])
    planner = reward_planner(reward, OBJECTS, model=model, dtype=torch.float64)
    waypoints = np.random.default_rng(0).uniform(0, 2 * np.pi, (3, 41, 7))
    scores = planner.score(waypoints)
    builder = RawStateBuilder(model, list(OBJECTS))
    objects = torch.tensor([OBJECTS[n] for n in OBJECTS], dtype=torch.float64)
    for b in range(3):
        states = builder(torch.as_tensor(waypoints[b, 1:]), objects)
        table = 10 * float(resolve("table")(states, builder.layout).sum()) / 0.98
        laptop = 4 * float(resolve("laptop")(states, builder.layout).sum()) / 0.3
        efficiency = 2 * float((np.diff(waypoints[b], axis=0) ** 2).sum()) / 0.22
        np.testing.assert_allclose(scores.costs[b], [table, laptop, efficiency], rtol=1e-10)
    assert scores.names == ["table", "laptop", "efficiency"]
    np.testing.assert_allclose(scores.total, scores.costs.sum(1))


def test_pairs_are_seeded_far_apart_above_the_table_and_round_trip(model: RobotModel, tmp_path: Path) -> None:
    pairs = generate_pairs(model, 40, seed=5)
    again = generate_pairs(model, 10, seed=5)
    np.testing.assert_array_equal(pairs.starts[:10], again.starts)  # a prefix of a longer request
    assert not np.array_equal(generate_pairs(model, 10, seed=6).starts, again.starts)
    assert (pairs.distance > 0.7).all()
    assert ((pairs.starts >= 0) & (pairs.starts < 2 * np.pi)).all()
    assert (ee_z(model, pairs.starts) >= TABLE_LIMIT).all()
    assert (ee_z(model, pairs.goals) >= TABLE_LIMIT).all()
    unfiltered = generate_pairs(model, 200, seed=5, min_height=None)
    assert (ee_z(model, unfiltered.starts) < TABLE_LIMIT).any()  # the authors' draw, without the table filter
    path = tmp_path / "pairs.parquet"
    write_pairs(path, pairs, provenance("pairs", [], {"count": 40, "seed": 5}))
    back = read_pairs(path)
    np.testing.assert_array_equal(back.starts, pairs.starts)
    np.testing.assert_array_equal(back.goals, pairs.goals)
    np.testing.assert_array_equal(back.distance, pairs.distance)


def test_trajectories_round_trip(model: RobotModel, task_planner: Planner, tmp_path: Path) -> None:
    pairs = generate_pairs(model, 3, seed=8)
    plan = task_planner.plan(pairs.starts, pairs.goals, Solver(iterations=5))
    scores = task_planner.score(plan.waypoints)
    path = tmp_path / "plans.parquet"
    write_trajectories(path, model.joint_names, plan, scores, {"solver": {"iterations": 5}}, provenance("plan", [], {}))
    back = read_trajectories(path)
    np.testing.assert_array_equal(back.waypoints, plan.waypoints)
    np.testing.assert_array_equal(back.times, plan.times)
    np.testing.assert_array_equal(back.costs, scores.costs)
    np.testing.assert_array_equal(back.total, scores.total)
    assert back.terms == ["coffee", "table", "laptop"]
    assert back.meta["trajectories"]["convention"].startswith("ferlctl")
    table = pq.read_table(path)  # a term's cost column renamed, the footer kept: the metadata still names it
    renamed = table.rename_columns([c.replace("cost.table", "cost.tabel") for c in table.column_names])
    pq.write_table(renamed.replace_schema_metadata(table.schema.metadata), path)
    for read in (read_trajectories, lambda p: read_starts(p, model.joint_names)):  # plans as --starts too
        with pytest.raises(ArtefactError, match=r"plans\.parquet: \w+ without column\(s\) cost\.table"):
            read(path)
