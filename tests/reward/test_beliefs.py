"""The belief over (theta, beta) of one push beside beta-hat: samples planned per grid theta, the report page."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from ferlctl.evaluate.belief_report import report_html
from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.pairs import generate_pairs
from ferlctl.planning.problem import Solver
from ferlctl.reward.beliefs import BeliefGrid, push_belief
from ferlctl.reward.confidence import confidence
from ferlctl.reward.corrections import Deformation, FeatureSums, deform
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.terms import make_reward, make_term
from ferlctl.scene import load_scene
from tests.reward.make_feature import LAPTOP_SCENE

OBJECTS = load_scene(LAPTOP_SCENE).objects


def test_the_belief_plans_one_sample_per_grid_theta_and_sits_beside_beta_hat() -> None:
    model = RobotModel.load()
    pairs = generate_pairs(model, 1, seed=5)
    reward = make_reward([make_term("coffee", 0.0), make_term("table", 10.0)])
    planner = reward_planner(reward, OBJECTS, model=model, dtype=torch.float64)
    tau = torch.as_tensor(planner.plan(pairs.starts, pairs.goals).waypoints[0])
    sums = FeatureSums(planner)
    row = torch.as_tensor(Deformation().rows(np.array([6.0]), 0.5, 41))[0]
    u = torch.zeros(7, dtype=torch.float64, requires_grad=True)
    (down,) = torch.autograd.grad(sums(deform(tau, row[None], u[None])[0])[1], u)
    push = -12.0 * down / down.norm()  # lowers the end effector: the table feature falls
    verdict = confidence(sums, tau, row, push)
    judged = push_belief(planner, tau, row, push, verdict, BeliefGrid(divisions=2, solver=Solver(iterations=15)))
    assert judged.names == ["coffee", "table"]
    np.testing.assert_array_equal(judged.beta_hat, verdict.beta)
    thetas = judged.belief.thetas
    np.testing.assert_allclose(thetas, [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]])
    assert judged.samples.shape == (4, 2)  # one plan per grid theta, then the executed plan
    np.testing.assert_allclose(judged.samples[-1], sums(tau).detach().numpy())
    assert judged.samples[0, 1] < judged.samples[2, 1]  # planned for table only: lower than for coffee only
    assert judged.samples[2, 0] < judged.samples[0, 0]  # planned for coffee only: the cup more upright
    assert judged.belief.posterior.sum() == pytest.approx(1.0)
    assert judged.human[1] < judged.samples[-1, 1]  # the push lowered the arm
    table_only = int(np.flatnonzero((thetas == [0.0, 1.0]).all(1))[0])
    assert int(judged.belief.theta_marginal.argmax()) == table_only
    document = judged.document()
    assert document["beta_mean"] == pytest.approx(judged.belief.beta_mean)
    assert set(document["beta_hat"]) == {"coffee", "table"}
    json.dumps(document)


def test_the_report_page_embeds_a_figure_per_judgement(tmp_path: Path) -> None:
    from ferlctl.reward.confidence import belief
    from ferlctl.reward.steps import PushBelief

    posterior = belief(np.array([1.0, 2.0]), np.array([[2.0, 2.0], [1.5, 3.0]]), np.array([[0.0, 1.0], [1.0, 0.0]]))
    judged = PushBelief(["a", "b"], posterior, np.array([0.2, 3.0]), 1.0, np.array([1.0, 2.0]), np.ones((2, 2)), 10.0)
    page = report_html([SimpleNamespace(beliefs=[judged])], {"pushes": []})  # type: ignore[list-item]
    assert page.count("data:image/png;base64,") == 1
    assert "beta-hat: explained" in page
    assert "<td>0.200</td><td>" in page  # beta-hat to three significant digits
    assert "<td>3.00</td><td>" in page
    assert "Content-Security-Policy" in page  # the shared shell: nothing fetched
    assert (tmp_path / "page.html").write_text(page) > 0
