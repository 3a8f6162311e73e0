"""Corrections: the deformation formula, dPhi, the update rules, and beta-hat with both gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.optimizer import Planner
from ferlctl.planning.pairs import generate_pairs
from ferlctl.reward.confidence import Gradient, belief, beta_hat, confidence, simplex_grid
from ferlctl.reward.corrections import Deformation, FeatureSums, Rule, deform, feature_change, update_weights
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.terms import make_reward, make_term
from ferlctl.scene import load_scene
from tests.reward.make_feature import LAPTOP_SCENE

OBJECTS = load_scene(LAPTOP_SCENE).objects


@pytest.fixture(scope="module")
def setting() -> tuple[Planner, np.ndarray]:
    """Task 1's ground-truth features on the plan of a pair whose plan under coffee + table crosses the laptop."""
    model = RobotModel.load()
    pairs = generate_pairs(model, 16, seed=0)
    plans = reward_planner(make_reward([make_term("coffee", 0), make_term("table", 10)]), OBJECTS, model=model).plan(
        pairs.starts, pairs.goals
    )
    truth = make_reward([make_term("coffee", 0), make_term("table", 10), make_term("laptop", 10)])
    planner = reward_planner(truth, OBJECTS, model=model, dtype=torch.float64)
    phi = FeatureSums(planner)(torch.as_tensor(plans.waypoints)).numpy()
    return planner, plans.waypoints[int(phi[:, 2].argmax())]


def test_deformation_is_the_authors_formula() -> None:
    d = Deformation()
    h = d.shape()
    n = 5
    a = np.zeros((n + 2, n))
    for i in range(n):
        a[i, i], a[i + 1, i], a[i + 2, i] = 1, -2, 1
    expected = np.linalg.inv(a.T @ a)[:, 0]
    np.testing.assert_allclose(h, expected * np.sqrt(n) / np.linalg.norm(expected))
    assert np.linalg.norm(h) == pytest.approx(np.sqrt(5))
    rows = d.rows(np.array([0.0, 3.2, 17.9, 18.0, 19.9]), 0.5, 41)
    np.testing.assert_allclose(rows[0, 1:6], -0.01 * h)  # t = 0: waypoints 1..5
    np.testing.assert_allclose(rows[1, 7:12], -0.01 * h)  # int(3.2 / 0.5) + 1 = 7
    assert rows[1, :7].sum() == 0
    assert rows[1, 12:].sum() == 0
    assert rows[2].any()
    assert not rows[3].any()
    assert not rows[4].any()  # t >= 18 s: the window runs past the end
    tau = torch.as_tensor(np.random.default_rng(0).normal(size=(41, 7)))
    u = torch.as_tensor(np.random.default_rng(1).normal(size=(5, 7)))
    moved = deform(tau, torch.as_tensor(rows), u)
    np.testing.assert_allclose(moved[1, 7:12] - tau[7:12], -0.01 * h[:, None] * u[1].numpy()[None], atol=1e-12)
    assert torch.equal(moved[3], tau)
    assert torch.equal(moved[4], tau)


def test_feature_change_has_the_sign_of_the_push(setting: tuple[Planner, np.ndarray]) -> None:
    planner, plan = setting
    sums = FeatureSums(planner)
    tau = torch.as_tensor(plan)
    rows = torch.as_tensor(Deformation().rows(np.arange(36) * 0.5, 0.5, 41))
    u = torch.zeros(36, 7, dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(sums(deform(tau, rows, u))[:, 2].sum(), u)
    best = int(grad.norm(dim=1).argmax())
    away = -5.0 * grad[best] / grad[best].norm()  # against the laptop gradient: laptop Phi falls
    change = feature_change(sums, tau, rows[best : best + 1], torch.stack([away, -away]))
    assert change[0, 2] < 0 < change[1, 2]
    phi_0 = sums(tau)
    np.testing.assert_allclose(change[0], sums(deform(tau, rows[best : best + 1], away[None]))[0] - phi_0)


def test_update_rules_move_the_largest_change_or_all_and_clip_at_zero() -> None:
    theta = np.array([1.0, 10.0, 0.0])
    change = np.array([[0.5, -0.2, -2.0], [0.3, 0.1, 0.2], [2.0, 0.0, 0.0]])
    np.testing.assert_allclose(update_weights(theta, change, Rule.max), [0.0, 10.0, 2.0])
    np.testing.assert_allclose(update_weights(theta, change, Rule.all, 0.5), [0.0, 10.05, 0.9])
    sequential = theta.copy()  # the closed form equals the authors' sample-by-sample clipped update
    for row in change:
        mask = np.zeros(3)
        mask[np.abs(row).argmax()] = 1
        sequential = np.maximum(sequential - mask * row, 0)
    np.testing.assert_allclose(update_weights(theta, change, Rule.max), sequential)


def test_beta_hat_with_the_true_and_the_authors_gradient(setting: tuple[Planner, np.ndarray]) -> None:
    planner, plan = setting
    sums = FeatureSums(planner)
    tau = torch.as_tensor(plan)
    rows = torch.as_tensor(Deformation().rows(np.arange(36) * 0.5, 0.5, 41))
    u = torch.zeros(36, 7, dtype=torch.float64, requires_grad=True)
    # the person pushes the arm away from the laptop: along the laptop term's gradient, where it is steepest
    cost = sums(deform(tau, rows, u)) @ torch.tensor([0.0, 0.0, 10.0], dtype=torch.float64)
    (grad,) = torch.autograd.grad(cost.sum(), u)
    best = int(grad.norm(dim=1).argmax())
    push = -12.0 * grad[best] / grad[best].norm()
    true = confidence(sums, tau, rows[best], push)
    authors = confidence(sums, tau, rows[best], push, gradient=Gradient.authors)
    assert (true.objective <= authors.objective * (1 + 1e-6)).all()  # the true gradient finds u* at least as good
    np.testing.assert_allclose(true.beta, beta_hat(push.numpy(), true.optimal))
    assert true.beta[2] == true.beta.max()
    assert true.explained  # laptop explains a push away from the laptop
    assert true.beta[2] >= 1.0 > true.beta[0]  # the cup's orientation does not explain a push of the arm's position
    assert authors.explained == true.explained


def test_belief_prefers_the_weights_the_human_trajectory_is_best_under() -> None:
    thetas = simplex_grid(2, 4)
    assert thetas.shape == (5, 2)
    assert np.allclose(thetas.sum(1), 1)
    human = np.array([1.0, 5.0])  # low in feature 0, high in feature 1
    samples = np.array([[5.0, 1.0], [3.0, 3.0], [4.0, 4.0]])
    b = belief(human, samples, thetas)
    assert b.posterior.shape == (9, 5)
    assert b.posterior.sum() == pytest.approx(1.0)
    assert int(b.theta_marginal.argmax()) == int(np.flatnonzero((thetas == [1.0, 0.0]).all(1))[0])
    assert b.theta_mean[0] > b.theta_mean[1]
    opposite = belief(np.array([5.0, 5.0]), samples, thetas)  # worse than every sample: low confidence
    assert opposite.beta_mean < b.beta_mean
