"""Deep MaxEnt IRL and learn-reward: gradient sign, the artefact round trip, theta recovery, bad input."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from ferlctl.artefacts import provenance
from ferlctl.errors import ArtefactError, FerlError, KinematicsError, UsageError
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.pairs import generate_pairs
from ferlctl.planning.problem import Solver
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.demos import Demos, choose_demos, read_demos, resample
from ferlctl.reward.irl import (
    IrlOptions,
    MaxEntOptions,
    Run,
    deep_maxent_irl,
    deep_maxent_irl_runs,
    maxent_step,
    warm_maxent,
    write_irl_rewards,
)
from ferlctl.reward.irl_network import IrlCost, IrlNetwork, known_terms, load_irl
from ferlctl.reward.learn_weights import WeightOptions, learn_weights, learn_weights_runs
from ferlctl.reward.terms import make_reward, make_term, read_reward
from ferlctl.scene import load_scene
from tests.reward.demo_data import write_demos
from tests.reward.make_feature import LAPTOP_SCENE

MODEL = RobotModel.load()
OBJECTS = load_scene(LAPTOP_SCENE).objects


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def _planned(weights: dict[str, float], count: int, seed: int) -> Demos:
    reward = make_reward([make_term(name, w) for name, w in weights.items()])
    pairs = generate_pairs(MODEL, count, seed=seed)
    waypoints = reward_planner(reward, OBJECTS, model=MODEL).plan(pairs.starts, pairs.goals).waypoints
    return Demos(waypoints, list(range(count)), list(MODEL.joint_names), OBJECTS, "planned")


def test_a_step_on_demonstrations_that_avoid_a_feature_raises_its_cost() -> None:
    builder = RawStateBuilder(MODEL, list(OBJECTS))
    draw = np.random.default_rng(0).uniform(0, 2 * np.pi, (20000, 7))
    states = torch.as_tensor(builder.build(draw, np.array(list(OBJECTS.values()))), dtype=torch.float32)
    network = IrlNetwork.initial(
        builder.layout.select(["positions"]), known_terms(["laptop"]), layers=2, units=16, seed=0, dtype=torch.float32
    )
    cost = IrlCost(network, builder.layout)
    laptop = cost.known(states)[:, 0] if cost.known is not None else None
    assert laptop is not None
    near, far = states[laptop > 0.3][:41], states[laptop == 0][:41]
    assert len(near) == len(far) == 41
    before = (cost(near).mean() - cost(far).mean()).item(), network.params[-2][1, 0].item()
    maxent_step(cost, torch.optim.Adam(network.parameters(), lr=1e-2), far, near.unsqueeze(0))
    after = (cost(near).mean() - cost(far).mean()).item(), network.params[-2][1, 0].item()
    assert after[0] > before[0]  # the states the demonstration avoided cost more, relative to its own
    assert after[1] > before[1]  # through the known laptop feature's weight, too


def test_irl_writes_a_reward_the_planner_plans_under(tmp_path: Path) -> None:
    demos = _planned({"table": 10, "laptop": 10}, 3, seed=2)
    options = IrlOptions(units=16, maxent=MaxEntOptions(iterations=2, samples=2, solver=Solver(iterations=10)))
    result = deep_maxent_irl(demos, ["table", "coffee"], model=MODEL, options=options)
    assert len(result.losses) == 2
    assert result.normaliser[0] < result.normaliser[1]
    assert write_irl_rewards(tmp_path / "irl-reward", [result], provenance("irl", [], {})) == [
        tmp_path / "irl-reward" / "REWARD.json"
    ]
    reward = read_reward(tmp_path / "irl-reward" / "REWARD.json")
    assert [t.kind for t in reward.terms] == ["irl"]
    loaded = load_irl(tmp_path / "irl-reward" / "irl")
    planner = reward_planner(reward, OBJECTS, model=MODEL)
    states = torch.as_tensor(
        RawStateBuilder(MODEL, list(OBJECTS)).build(demos.waypoints[0], np.array(list(OBJECTS.values()))),
        dtype=torch.float32,
    )
    trained = IrlCost(result.network, planner.layout)(states)
    torch.testing.assert_close(planner.cost(states), trained)
    torch.testing.assert_close(IrlCost(loaded, planner.layout)(states), trained)
    plan = planner.plan(demos.starts, demos.goals, Solver(iterations=5))
    assert plan.waypoints.shape == (3, 41, 7)


def test_learn_reward_recovers_the_weight_ratio_of_the_demonstrator() -> None:
    # The ratio passes 2 between iterations 12 and 22 and is still moving at 12 (2.3 or 2.8 as the planner's
    # float32 gradients round), so it is read at 20; the demonstrator who weighs the laptop more is told apart.
    options = WeightOptions(lr=0.5, maxent=MaxEntOptions(iterations=20))
    ratios = []
    for true in ({"table": 10, "laptop": 5}, {"table": 5, "laptop": 10}):
        learned = learn_weights(_planned(true, 6, seed=1), ["table", "laptop"], model=MODEL, options=options)
        assert learned.history.shape == (20, 2)
        weights = learned.reward.weights()
        ratios.append(weights["table"] / weights["laptop"])
    assert ratios[0] == pytest.approx(2.0, rel=0.25)
    assert ratios[1] < 1.0


def test_runs_trained_side_by_side_equal_runs_trained_alone() -> None:
    demos = _planned({"table": 10, "laptop": 10}, 4, seed=3)
    runs = [Run(0, demos.subset([0, 1])), Run(5, demos.subset([1, 2, 3]))]
    solver = Solver(iterations=8)
    irl = IrlOptions(units=16, maxent=warm_maxent(iterations=3, samples=2, solver=solver))  # warm-started
    together = deep_maxent_irl_runs(runs, ["table"], model=MODEL, options=irl)
    weights = WeightOptions(maxent=MaxEntOptions(iterations=3, solver=solver))
    learned = learn_weights_runs(runs, ["table", "laptop"], model=MODEL, options=weights)
    for run, network, theta in zip(runs, together, learned, strict=True):
        alone = replace(irl, maxent=replace(irl.maxent, seed=run.seed))
        solo = deep_maxent_irl(run.demos, ["table"], model=MODEL, options=alone)
        assert solo.losses == network.losses
        for mine, theirs in zip(solo.network.params, network.network.params, strict=True):
            torch.testing.assert_close(mine, theirs, rtol=0, atol=0)
        by_itself = learn_weights(
            run.demos,
            ["table", "laptop"],
            model=MODEL,
            options=replace(weights, maxent=replace(weights.maxent, seed=run.seed)),
        )
        np.testing.assert_array_equal(by_itself.history, theta.history)
    assert together[0].losses != together[1].losses  # the runs did differ


def test_demos_are_read_resampled_and_chosen(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    paths = [np.cumsum(rng.normal(0, 0.02, (n, 7)), 0) + 3.0 for n in (30, 70, 41)]
    demos = read_demos(write_demos(tmp_path, paths, list(MODEL.joint_names), OBJECTS), MODEL)
    assert demos.waypoints.shape == (3, 41, 7)
    assert demos.objects == OBJECTS
    for path, demo in zip(paths, demos.waypoints, strict=True):
        np.testing.assert_allclose(demo[[0, -1]], path[[0, -1]], atol=1e-12)
        np.testing.assert_allclose(demo, resample(path), atol=1e-12)
    np.testing.assert_allclose(resample(paths[2]), paths[2], atol=1e-12)  # 41 states stay as they are
    assert choose_demos(demos, 2, seed=0).waypoints.shape == (2, 41, 7)


@pytest.mark.parametrize("case", ["joints", "known", "count"])
def test_bad_input_is_one_line(tmp_path: Path, case: str) -> None:
    path = np.linspace(np.zeros(7), np.ones(7), 20)
    error: type[FerlError]
    if case == "joints":
        names = [f"j2s7s300_joint_{i}" for i in range(1, 7)]
        parquet = write_demos(tmp_path, [path[:, :6]], names, OBJECTS)
        error, call = KinematicsError, lambda: read_demos(parquet, MODEL)
    elif case == "known":
        demos = Demos(resample(path)[None], [0], list(MODEL.joint_names), {"human": OBJECTS["human"]}, "x")
        error, call = ArtefactError, lambda: deep_maxent_irl(demos, ["laptop"], model=MODEL)
    else:
        demos = Demos(resample(path)[None], [0], list(MODEL.joint_names), OBJECTS, "x")
        error, call = UsageError, lambda: choose_demos(demos, 3, seed=0)
    with pytest.raises(error) as caught:
        call()
    assert "\n" not in str(caught.value)
    assert {"joints": "6 joints", "known": "laptop", "count": "3"}[case] in str(caught.value)
