"""One FERL correction step (Algorithm 1): judge a push, expand the features if asked, update, replan.

The push deforms the plan the robot was executing (the recorded plan, re-expressed as the planner's
knots and upsampled, as the authors' ``traj_plan`` / ``traj``). beta-hat per feature comes from the
push's first torque sample (the authors'); below the threshold for every feature the push is
unexplained. With a learned feature to add (``expand``) it joins at theta = 0 and the same push is
applied again, now with the new feature (Algorithm 1). Every torque sample then updates theta
against the same pre-push trajectory, and the robot replans once, from the previous plan's knots.
Over a recording the robot's cost is built once and only its theta changes (and the expansion's term
joins it), so no feature is loaded twice; the person's reward is one scorer for every push.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.errors import UsageError
from ferlctl.planning.problem import Problem, Solver
from ferlctl.recordings.corrections import no_push
from ferlctl.reward.beliefs import BeliefGrid, push_belief
from ferlctl.reward.confidence import LAMBDA, THRESHOLD, Gradient, confidence
from ferlctl.reward.corrections import STEP, Deformation, FeatureSums, Rule, feature_change, knots_of, update_weights
from ferlctl.reward.cost import reward_planner
from ferlctl.reward.steps import Step
from ferlctl.reward.terms import make_reward, make_term

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.kinematics.model import RobotModel
    from ferlctl.planning.optimizer import Planner
    from ferlctl.recordings.corrections import Correction, Push
    from ferlctl.reward.confidence import Confidence
    from ferlctl.reward.cost import RewardCost
    from ferlctl.reward.steps import PushBelief
    from ferlctl.reward.terms import Reward
    from ferlctl.scene import Objects


@dataclass(frozen=True)
class CorrectOptions:
    """The update (rule, step), the deformation, beta-hat (lambda, threshold, gradient), the replanner, and
    the paper's belief over (theta, beta) to compare with beta-hat (None: not computed)."""

    rule: Rule = Rule.max
    step: float = STEP
    deformation: Deformation = field(default_factory=Deformation)
    lam: float = LAMBDA
    threshold: float = THRESHOLD
    gradient: Gradient = Gradient.true
    solver: Solver = field(default_factory=Solver)
    problem: Problem = field(default_factory=Problem)
    belief: BeliefGrid | None = None


def expand(reward: Reward, feature: str | Path, *, name: str | None = None) -> Reward:
    """The reward with a new feature (a FEATURE_DIR, an ensemble or a ground-truth name) at theta = 0."""
    term = make_term(str(feature), 0.0, name=name)
    return make_reward([*reward.terms, term], {"expanded_with": term.name})


def with_weights(reward: Reward, weights: np.ndarray) -> Reward:
    """The reward with new theta (reward term order), provenance recorded afresh."""
    terms = [dataclasses.replace(t, weight=float(w)) for t, w in zip(reward.terms, weights, strict=True)]
    return make_reward(terms, {"corrected_from": reward.weights()})


def executed_trajectory(push: Push, problem: Problem) -> np.ndarray:
    """The (N, J) waypoints the push deformed: its plan as the problem's knots, upsampled."""
    if push.plan is None:
        msg = "the push has no recorded plan; give the `executed` trajectory"
        raise UsageError(msg)
    knots = knots_of(push.plan.waypoints, push.plan.times, problem.knots)
    waypoints: np.ndarray = problem.upsample_matrix() @ knots
    return waypoints


def correct(
    reward: Reward,
    objects: Objects,
    push: Push,
    options: CorrectOptions | None = None,
    *,
    model: RobotModel | None = None,
    feature: str | Path | None = None,
    executed: np.ndarray | None = None,
    ground_truth: Reward | None = None,
) -> Step:
    """Apply one push to ``reward``: beta-hat, optional expansion by ``feature`` when unexplained, the
    per-sample update, and a replan seeded with the executed plan; scored on ``ground_truth`` if given."""
    _check_push(push)
    corrector = Corrector(reward, objects, options, model=model, ground_truth=ground_truth)
    return corrector(reward, push, feature=feature, executed=executed)


def _check_push(push: Push) -> None:
    if len(push.times) == 0:
        msg = "the push holds no torque samples"
        raise UsageError(msg)


class Corrector:
    """The robot's planner (float64) and the person's scorer, built once for many pushes: the planner's cost
    follows the reward of each push (its theta, and the expansion's term), nothing is rebuilt or reloaded."""

    def __init__(
        self,
        reward: Reward,
        objects: Objects,
        options: CorrectOptions | None = None,
        *,
        model: RobotModel | None = None,
        ground_truth: Reward | None = None,
    ) -> None:
        self.options = options or CorrectOptions()
        problem = self.options.problem
        self.planner = reward_planner(reward, objects, model=model, problem=problem, dtype=torch.float64)
        self.scorer = (
            None
            if ground_truth is None
            else reward_planner(ground_truth, objects, model=self.planner.model, problem=problem, dtype=torch.float64)
        )

    def __call__(
        self, reward: Reward, push: Push, *, feature: str | Path | None = None, executed: np.ndarray | None = None
    ) -> Step:
        """One push applied to ``reward`` (see :func:`correct`); the planner's cost then holds the updated reward."""
        return _apply(self.planner, self.scorer, reward, push, self.options, feature, executed)


def _apply(
    planner: Planner[RewardCost],
    scorer: Planner[RewardCost] | None,
    reward: Reward,
    push: Push,
    options: CorrectOptions,
    feature: str | Path | None,
    executed: np.ndarray | None,
) -> Step:
    """One push under ``planner``, whose cost takes ``reward``'s theta (its expansion and update after)."""
    _check_push(push)
    planner.cost.update(reward)
    tau = executed if executed is not None else executed_trajectory(push, options.problem)
    if tau.shape != (options.problem.waypoints, planner.joints):
        msg = f"executed trajectory of shape {tau.shape}; expected ({options.problem.waypoints}, {planner.joints})"
        raise UsageError(msg)
    waypoints = torch.as_tensor(tau, dtype=torch.float64)
    rows = torch.as_tensor(options.deformation.rows(push.times, options.problem.timestep, len(tau)))
    torques = torch.as_tensor(push.torques, dtype=torch.float64)
    sums = FeatureSums(planner)  # reads the cost's terms at each call: the expansion shows at once

    def judge() -> Confidence:
        return confidence(
            sums,
            waypoints,
            rows[0],
            torques[0],
            lam=options.lam,
            threshold=options.threshold,
            gradient=options.gradient,
        )

    def compare(verdict: Confidence, grid: BeliefGrid) -> PushBelief:
        return push_belief(planner, waypoints, rows[0], torques[0], verdict, grid)

    verdict = judge()
    beliefs = [] if options.belief is None else [compare(verdict, options.belief)]
    expanded = None
    if feature is not None and not verdict.explained:
        reward = expand(reward, feature)
        expanded = reward.terms[-1].name
        planner.cost.update(reward)  # only the new feature is loaded
        if options.belief is not None:
            beliefs.append(compare(judge(), options.belief))
    names = sums.names
    change = feature_change(sums, waypoints, rows, torques).numpy()
    before = np.asarray([t.weight for t in reward.terms])
    updated = with_weights(reward, update_weights(before, change, options.rule, options.step))
    planner.cost.update(updated)
    seed = knots_of(tau, options.problem.times(), options.problem.knots)[None]
    replanned = planner.plan(tau[None, 0], tau[None, -1], options.solver, seed=seed)
    scores: list[float | None] = [None] * 4
    if scorer is not None:
        total = scorer.score(np.stack([tau, replanned.waypoints[0]])).total
        knots = torch.as_tensor(np.concatenate([seed, replanned.knots]), dtype=torch.float64)
        with torch.no_grad():
            cost, penalty = scorer.objective(knots)
        objective = (cost + penalty).numpy()
        scores = [float(total[0]), float(total[1]), float(objective[0]), float(objective[1])]
    return Step(
        updated,
        reward.weights(),
        updated.weights(),
        names,
        change,
        verdict,
        expanded,
        tau,
        replanned,
        ground_truth_before=scores[0],
        ground_truth_after=scores[1],
        objective_before=scores[2],
        objective_after=scores[3],
        beliefs=beliefs,
    )


def correct_recording(
    reward: Reward,
    objects: Objects,
    correction: Correction,
    options: CorrectOptions | None = None,
    *,
    model: RobotModel | None = None,
    feature: str | Path | None = None,
    ground_truth: Reward | None = None,
) -> list[Step]:
    """Every push of a recording in order, under one planner whose cost follows the reward; a push without a
    recorded plan deforms the previous replan (the first one: a plan from the tracked start to the tracked
    end under ``reward``)."""
    if not correction.pushes:
        raise no_push(correction.path)
    corrector = Corrector(reward, objects, options, model=model, ground_truth=ground_truth)
    steps: list[Step] = []
    previous: np.ndarray | None = None
    pending = feature  # added once, at the first unexplained push
    for push in correction.pushes:
        executed = None
        if push.plan is None:
            if previous is None:
                ends = correction.positions[None, 0], correction.positions[None, -1]
                previous = corrector.planner.plan(*ends).waypoints[0]
            executed = previous
        step = corrector(reward, push, feature=pending, executed=executed)
        steps.append(step)
        pending = None if step.expanded else pending
        reward, previous = step.reward, step.replanned.waypoints[0]
    return steps
