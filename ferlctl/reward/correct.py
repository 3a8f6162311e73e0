"""One FERL correction step (Algorithm 1): judge a push, expand the features if asked, update, replan.

The push deforms the plan the robot was executing (the recorded plan, re-expressed as the planner's
knots and upsampled, as the authors' ``traj_plan`` / ``traj``). beta-hat per feature comes from the
push's first torque sample (the authors'); below the threshold for every feature the push is
unexplained. With a learned feature to add (``expand``) it joins at theta = 0 and the same push is
applied again, now with the new feature (Algorithm 1). Every torque sample then updates theta
against the same pre-push trajectory, and the robot replans once, from the previous plan's knots.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch

from ferlctl.errors import UsageError
from ferlctl.planning.optimizer import Planner, PlanResult, Problem, Solver
from ferlctl.recordings.corrections import no_push
from ferlctl.reward.beliefs import BeliefGrid, PushBelief, push_belief
from ferlctl.reward.confidence import LAMBDA, THRESHOLD, Confidence, Gradient, confidence
from ferlctl.reward.corrections import STEP, Deformation, FeatureSums, Rule, feature_change, knots_of, update_weights
from ferlctl.reward.terms import Reward, make_reward, make_term

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.kinematics.model import RobotModel
    from ferlctl.recordings.corrections import Correction, Push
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


@dataclass
class Step:
    """What one push did: weights before/after, dPhi per sample (S, K), beta-hat, the trajectories, and with a
    ground truth the person's cost of the executed and the replanned trajectory twice: as the authors'
    ``featurize`` sum (``ground_truth_*``, the statistic the update uses) and as the planning objective the
    robot would minimise under the person's reward (``objective_*``: efficiency and segment-weighted features)."""

    reward: Reward
    before: dict[str, float]
    after: dict[str, float]
    names: list[str]
    change: np.ndarray
    confidence: Confidence
    expanded: str | None
    executed: np.ndarray
    replanned: PlanResult
    ground_truth_before: float | None
    ground_truth_after: float | None
    objective_before: float | None
    objective_after: float | None
    beliefs: list[PushBelief] = field(default_factory=list)  # the robot's features, then after an expansion

    @property
    def explained(self) -> bool:
        """Whether the features before any expansion explained the push."""
        return self.confidence.explained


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
    options = options or CorrectOptions()
    if len(push.times) == 0:
        msg = "the push holds no torque samples"
        raise UsageError(msg)
    planner = Planner(reward, objects, model=model, problem=options.problem, dtype=torch.float64)
    tau = executed if executed is not None else executed_trajectory(push, options.problem)
    if tau.shape != (options.problem.waypoints, planner.joints):
        msg = f"executed trajectory of shape {tau.shape}; expected ({options.problem.waypoints}, {planner.joints})"
        raise UsageError(msg)
    waypoints = torch.as_tensor(tau, dtype=torch.float64)
    rows = torch.as_tensor(options.deformation.rows(push.times, options.problem.timestep, len(tau)))
    torques = torch.as_tensor(push.torques, dtype=torch.float64)

    def judge(judged: Planner) -> Confidence:
        return confidence(
            FeatureSums(judged),
            waypoints,
            rows[0],
            torques[0],
            lam=options.lam,
            threshold=options.threshold,
            gradient=options.gradient,
        )

    def compare(judged: Planner, verdict: Confidence, grid: BeliefGrid) -> PushBelief:
        return push_belief(judged, waypoints, rows[0], torques[0], verdict, grid)

    verdict = judge(planner)
    beliefs = [] if options.belief is None else [compare(planner, verdict, options.belief)]
    expanded = None
    if feature is not None and not verdict.explained:
        reward = expand(reward, feature)
        expanded = reward.terms[-1].name
        planner = Planner(reward, objects, model=model, problem=options.problem, dtype=torch.float64)
        if options.belief is not None:
            beliefs.append(compare(planner, judge(planner), options.belief))
    sums = FeatureSums(planner)
    change = feature_change(sums, waypoints, rows, torques).numpy()
    before = np.asarray([t.weight for t in reward.terms])
    updated = with_weights(reward, update_weights(before, change, options.rule, options.step))
    replanner = Planner(updated, objects, model=planner.model, problem=options.problem, dtype=torch.float64)
    seed = knots_of(tau, options.problem.times(), options.problem.knots)[None]
    replanned = replanner.plan(tau[None, 0], tau[None, -1], options.solver, seed=seed)
    scores: list[float | None] = [None] * 4
    if ground_truth is not None:
        scorer = Planner(ground_truth, objects, model=planner.model, problem=options.problem, dtype=torch.float64)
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
        list(sums.names),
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
    """Every push of a recording in order; a push without a recorded plan deforms the previous replan
    (the first one: a plan from the tracked start to the tracked end under ``reward``)."""
    options = options or CorrectOptions()
    if not correction.pushes:
        raise no_push(correction.path)
    steps: list[Step] = []
    previous: np.ndarray | None = None
    pending = feature  # added once, at the first unexplained push
    for push in correction.pushes:
        executed = None
        if push.plan is None:
            if previous is None:
                first = Planner(reward, objects, model=model, problem=options.problem, dtype=torch.float64)
                previous = first.plan(correction.positions[None, 0], correction.positions[None, -1]).waypoints[0]
            executed = previous
        step = correct(
            reward, objects, push, options, model=model, feature=pending, executed=executed, ground_truth=ground_truth
        )
        steps.append(step)
        pending = None if step.expanded else pending
        reward, previous = step.reward, step.replanned.waypoints[0]
    return steps
