"""The authors' TrajOpt problem in torch, batched over start-goal pairs, over a cost it is handed; and a scorer.

cost = 0.22 * sum_t ||q_t - q_{t-1}||^2 (TrajOpt's ``joint_vel``) + sum over segments of (sum_k theta_k *
mean of phi_k / range_k at the 4 points (1+s)/4 along the segment) * ||q_t - q_{t-1}||, where the learned
terms' part enters as its absolute value (TrajOpt "ABS" error cost, as the authors add learned features),
so a learned feature below its training minimum is no reward. The features, weights and path weights
come from the :class:`~ferlctl.planning.cost.PlanningCost` the planner is given (a reward's, an IRL
network's). The table (end effector not below z = -0.1016 m) is a smooth penalty, ``penalty * sum
max(0, limit + margin - z)^2`` at every upsampled waypoint (margin 1 cm): the margin absorbs the small
violation a quadratic penalty leaves, so the limit itself holds where the robot is sent. The problem's
shape is :class:`~ferlctl.planning.problem.Problem`; the solver :mod:`ferlctl.planning.bfgs`. Optional
random restarts perturb the inner knots of the straight line; the best per pair is kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Generic, TypeVar

import numpy as np
import torch

from ferlctl.errors import KinematicsError, UsageError
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from ferlctl.planning.bfgs import batched_structured_bfgs
from ferlctl.planning.problem import JOINT_CONVENTION, TABLE_LIMIT, Problem, Solver, straight_line

if TYPE_CHECKING:
    from ferlctl.planning.cost import PlanningCost
    from ferlctl.scene import Objects

#: Also importable from here, where they lived before the problem had its own module.
#: The planner's cost type: what it was handed, so ``planner.cost`` keeps its own type.
CostT = TypeVar("CostT", bound="PlanningCost")
__all__ = ["JOINT_CONVENTION", "TABLE_LIMIT", "PlanResult", "Planner", "Problem", "Scores", "Solver", "straight_line"]


@dataclass
class PlanResult:
    """Plans of B pairs: knots, upsampled waypoints, objective parts, and what the solver did."""

    knots: np.ndarray  # (B, K, J) rad
    waypoints: np.ndarray  # (B, N, J) rad
    times: np.ndarray  # (N,) s
    objective: np.ndarray  # (B,) the authors' cost of the plan, without the table penalty
    penalty: np.ndarray  # (B,) table penalty of the plan
    straight_objective: np.ndarray  # (B,) cost of the straight joint-space line
    straight_penalty: np.ndarray  # (B,)
    violation: np.ndarray  # (B,) max metres the EE is below the table limit over the waypoints (0: holds)
    iterations: np.ndarray  # (B,) iterations of the kept run (one objective evaluation each, plus one)
    restart: np.ndarray  # (B,) the kept run: 0 the straight line (or seed), then lifted starts, then random ones


@dataclass
class Scores:
    """Per-term costs theta_k * sum_t phi_k(q_t) / range_k of B trajectories, and their total."""

    names: list[str]
    costs: np.ndarray  # (B, K)
    total: np.ndarray  # (B,)


class Planner(Generic[CostT]):
    """A cost and a scene made into the batched trajectory problem, its solver and its scorer (the cost is
    handed in, as imitation's algorithms take their reward network; its weights may change between calls)."""

    def __init__(
        self,
        cost: CostT,
        objects: Objects,
        *,
        model: RobotModel | None = None,
        problem: Problem | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.problem = problem or Problem()
        self.model = model or RobotModel.load(None, None)
        self.builder = RawStateBuilder(self.model, list(objects))
        self.layout = self.builder.layout
        if cost.layout != self.layout:
            msg = (
                f"the cost reads raw states of objects ({', '.join(cost.layout.objects) or 'none'}) and frames "
                f"other than the scene's ({', '.join(self.layout.objects) or 'none'})"
            )
            raise UsageError(msg, parameter="cost")
        self.dtype = dtype
        self.cost = cost
        self.objects = (
            torch.tensor([objects[n] for n in objects], dtype=dtype).reshape(len(objects), 3) if objects else None
        )
        self.joints = len(self.model.joint_names)
        self.z_column = self.layout.columns.index(f"{self.model.ee_frame}.z")
        upsample = torch.tensor(self.problem.upsample_matrix(), dtype=torch.float64)
        feature = torch.tensor(self.problem.feature_matrix(), dtype=torch.float64)
        # One FK pass over the distinct points of both sets (they share the knots and the halves).
        mix, inverse = torch.unique(torch.cat([feature, upsample]).round(decimals=12), dim=0, return_inverse=True)
        self.mix = mix.to(dtype)
        self.feature_rows = inverse[: len(feature)]
        self.waypoint_rows = inverse[len(feature) :]
        self.upsample = upsample.to(dtype)

    @property
    def term_names(self) -> list[str]:
        """The cost's terms in score order."""
        return list(self.cost.names)

    @property
    def efficiency(self) -> float:
        """The coefficient of sum ||q_t - q_{t-1}||^2 over the knots: TrajOpt's joint_vel and the path terms,
        read from the cost at each use, so new weights of a cost apply without a new planner."""
        return float(self.problem.efficiency) + float(self.cost.path_weights.sum())

    # ---- the problem ---- #

    def objective(
        self, knots: torch.Tensor, groups: torch.Tensor | None = None, weights: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Cost (P,) and table penalty (P,) of P knot sequences (P, K, J); differentiable in the knots.
        ``groups`` (P,) picks each problem's member of a grouped cost (see :meth:`plan`); ``weights`` (P, S)
        gives each problem its own weights of the state terms (``cost.state_names``) instead."""
        cost, penalty, _, _ = self._parts(knots, self.problem.penalty, groups, weights)
        return cost, penalty

    def _parts(
        self,
        knots: torch.Tensor,
        weight: float,
        groups: torch.Tensor | None = None,
        weights: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Cost, penalty, the raw states of the evaluated points (P, M, D; detached) and how far each waypoint is
        inside the margin."""
        p, k, j = knots.shape
        segment = knots[:, 1:] - knots[:, :-1]
        squared = (segment * segment).sum(-1)
        cost = self.efficiency * squared.sum(1)
        points = torch.einsum("mk,pkj->pmj", self.mix, knots)
        states = self.builder(points.reshape(-1, j), self.objects).reshape(p, len(self.mix), -1)
        if self.cost.state_names:
            feature_states = states[:, self.feature_rows].reshape(-1, states.shape[-1])
            point_groups = None if groups is None else groups.repeat_interleave(len(self.feature_rows))
            values = self.cost.features(feature_states, point_groups).reshape(p, k - 1, self.problem.interpolation, -1)
            theta = weights if weights is not None else None if groups is None else self.cost.weights(groups)
            weighted = values.mean(2) * (self.cost.state_weights if theta is None else theta.unsqueeze(1))
            learned = torch.tensor(self.cost.learned_mask)
            per_segment = weighted[..., ~learned].sum(-1) + weighted[..., learned].sum(-1).abs()
            cost = cost + (per_segment * torch.linalg.vector_norm(segment, dim=-1)).sum(1)
        below = cost.new_zeros(p, 0)
        penalty = cost.new_zeros(p)
        if self.problem.table_limit is not None and weight > 0:
            z = states[:, self.waypoint_rows, self.z_column]
            below = torch.clamp(self.problem.table_limit + self.problem.table_margin - z, min=0.0)
            penalty = weight * (below * below).sum(1)
        return cost, penalty, states.detach(), below

    def knots_of(self, starts: torch.Tensor, goals: torch.Tensor, inner: torch.Tensor) -> torch.Tensor:
        """(P, K, J) knots from fixed ends (P, J) and the free inner knots flattened (P, (K-2) * J)."""
        return torch.cat([starts.unsqueeze(1), inner.reshape(len(starts), -1, self.joints), goals.unsqueeze(1)], 1)

    def score(self, waypoints: np.ndarray, chunk: int = 1024) -> Scores:
        """Per-term costs of (B, N, J) trajectories as the authors' ``featurize`` sums them: state features
        at waypoints 1..N-1 (the start is skipped), efficiency on consecutive waypoints; in the cost's order."""
        w = torch.as_tensor(np.asarray(waypoints, dtype=np.float64), dtype=self.dtype)
        if w.ndim != 3 or w.shape[2] != self.joints or w.shape[1] < 2:
            msg = f"trajectories: expected shape (B, N >= 2, {self.joints}), got {tuple(w.shape)}"
            raise KinematicsError(msg)
        parts = []
        with torch.no_grad():
            for part in torch.split(w, chunk):
                b, n, j = part.shape
                states = self.builder(part[:, 1:].reshape(-1, j), self.objects)
                state = self.cost.features(states).reshape(b, n - 1, -1).sum(1) * self.cost.state_weights
                steps = part[:, 1:] - part[:, :-1]
                path = (steps * steps).sum((1, 2)).unsqueeze(1) * self.cost.path_weights
                parts.append(torch.cat([state, path], 1))
        computed = self.cost.state_names + self.cost.path_names
        names = self.term_names
        costs = torch.cat(parts).to(torch.float64).numpy()[:, [computed.index(name) for name in names]]
        return Scores(names, costs, costs.sum(1))

    # ---- solving ---- #

    def plan(
        self,
        starts: np.ndarray,
        goals: np.ndarray,
        solver: Solver | None = None,
        *,
        seed: np.ndarray | None = None,
        groups: np.ndarray | None = None,
        weights: np.ndarray | None = None,
    ) -> PlanResult:
        """Plan every (start, goal) pair (rad, ferlctl convention) from the straight line, or from ``seed``
        knots (B, K, J) such as the previous plan (the authors' ``replan(..., seed=...)``), plus restarts.
        ``groups`` (B,) plans pair b under member ``groups[b]`` of a grouped cost (several runs' rewards,
        e.g. one IRL network per seed, solved in one batch; see :class:`~ferlctl.planning.cost.PlanningCost`);
        ``weights`` (B, S) gives each pair its own weights of the state terms (``cost.state_names``), e.g.
        a grid of rewards planned in one batch."""
        solver = solver or Solver()
        start, goal = self._check(starts, "starts"), self._check(goals, "goals")
        if len(start) != len(goal):
            msg = f"starts ({len(start)}) and goals ({len(goal)}) differ in number"
            raise KinematicsError(msg)
        group = self._groups(groups, len(start))
        own = None if weights is None else self._weights(weights, len(start))
        runs = solver.starts + solver.restarts
        pairs, inner_count = len(start), self.problem.knots - 2
        straight = straight_line(start, goal, self.problem.knots)
        first = straight if seed is None else self._seed(seed, pairs)
        initial = first[:, 1:-1].unsqueeze(1).expand(pairs, runs, inner_count, self.joints).clone()
        for level in range(1, solver.starts):
            initial[:, level] = self._lifted(first[:, 1:-1], level * solver.lift)
        if solver.restarts:
            noise = np.random.default_rng(solver.seed).normal(
                0.0, solver.restart_scale, (pairs, solver.restarts, inner_count, self.joints)
            )
            initial[:, solver.starts :] += torch.as_tensor(noise, dtype=self.dtype)
        flat_start = start.repeat_interleave(runs, 0)
        flat_goal = goal.repeat_interleave(runs, 0)
        flat_group = None if group is None else group.repeat_interleave(runs, 0)
        flat_weights = None if own is None else own.repeat_interleave(runs, 0)
        inner = initial.reshape(pairs * runs, -1)
        chunk = max(1, solver.chunk // runs) * runs  # a pair's runs share a chunk (they are culled together)
        parts = [
            self._solve(
                flat_start[i : i + chunk],
                flat_goal[i : i + chunk],
                inner[i : i + chunk],
                solver,
                runs,
                None if flat_group is None else flat_group[i : i + chunk],
                None if flat_weights is None else flat_weights[i : i + chunk],
            )
            for i in range(0, len(inner), chunk)
        ]
        x, total, iterations = (torch.cat([part[n] for part in parts]) for n in range(3))
        with torch.no_grad():
            every = torch.einsum("nk,pkj->pnj", self.upsample, self.knots_of(flat_start, flat_goal, x))
        violations = self._violation(every)  # of every run: a pair keeps one that holds the table
        best = self._best_runs(total.reshape(pairs, runs), torch.as_tensor(violations == 0).reshape(pairs, runs))
        chosen = torch.arange(pairs) * runs + best
        knots = self.knots_of(start, goal, x[chosen])
        with torch.no_grad():
            cost, penalty = self.objective(knots, group, own)
            straight_cost, straight_penalty = self.objective(straight, group, own)
        waypoints, violation = every[chosen], violations[chosen.numpy()]
        return PlanResult(
            knots.detach().numpy().astype(np.float64),
            waypoints.numpy().astype(np.float64),
            self.problem.times(),
            cost.numpy().astype(np.float64),
            penalty.numpy().astype(np.float64),
            straight_cost.numpy().astype(np.float64),
            straight_penalty.numpy().astype(np.float64),
            violation,
            iterations[chosen].numpy(),
            best.numpy(),
        )

    @staticmethod
    def _best_runs(total: torch.Tensor, holds: torch.Tensor) -> torch.Tensor:
        """Each pair's kept run (B,) from its runs' totals and whether they hold the table (B, R): the cheapest
        that holds, else the cheapest. A run stopped by the iteration count can end a few mm inside the
        penalty's margin and below the limit while cheaper than one that holds (1 of 100 pairs planned by
        default did)."""
        feasible = torch.where(holds, total, torch.full_like(total, torch.inf)).argmin(1)
        return torch.where(holds.any(1), feasible, total.argmin(1))

    def _check(self, q: np.ndarray, name: str) -> torch.Tensor:
        array = np.asarray(q, dtype=np.float64)
        if array.ndim != 2 or array.shape[1] != self.joints or len(array) == 0:
            msg = f"{name}: expected joint angles of shape (B, {self.joints}), got {array.shape}"
            raise KinematicsError(msg)
        if not np.isfinite(array).all():
            msg = f"{name}: row {int(np.argwhere(~np.isfinite(array))[0][0])} holds a non-finite joint angle"
            raise KinematicsError(msg)
        self.model.check_limits(array, name)
        return torch.as_tensor(array, dtype=self.dtype)

    def _weights(self, weights: np.ndarray, pairs: int) -> torch.Tensor:
        array = np.asarray(weights, dtype=np.float64)
        expected = (pairs, len(self.cost.state_names))
        if array.shape != expected or not np.isfinite(array).all():
            msg = f"weights: expected finite state-term weights of shape {expected}, got {array.shape}"
            raise UsageError(msg)
        return torch.as_tensor(array, dtype=self.dtype)

    def _groups(self, groups: np.ndarray | None, pairs: int) -> torch.Tensor | None:
        if groups is None:
            return None
        array = np.asarray(groups)
        members = self.cost.members
        if array.shape != (pairs,) or not np.issubdtype(array.dtype, np.integer) or members is None:
            msg = f"groups: expected {pairs} member indices of a grouped cost, got shape {array.shape}"
            raise UsageError(msg)
        if len(array) and (array.min() < 0 or array.max() >= members):
            msg = f"groups: member indices must lie in [0, {members}), got {array.min()}..{array.max()}"
            raise UsageError(msg)
        return torch.as_tensor(array, dtype=torch.long)

    def _seed(self, seed: np.ndarray, pairs: int) -> torch.Tensor:
        array = np.asarray(seed, dtype=np.float64)
        if array.shape != (pairs, self.problem.knots, self.joints) or not np.isfinite(array).all():
            expected = (pairs, self.problem.knots, self.joints)
            msg = f"seed: expected finite knots of shape {expected}, got {array.shape}"
            raise KinematicsError(msg)
        return torch.as_tensor(array, dtype=self.dtype)

    def _lifted(self, inner: torch.Tensor, height: float) -> torch.Tensor:
        """Inner knots (P, I, J) moved toward an end effector ``height`` m higher: three Gauss-Newton steps on
        its z along the gradient of z in joint space (a start over the table and the objects; most knots land
        on the height, some far from it where the gradient is small, which only makes the start different)."""
        q = inner.reshape(-1, self.joints).to(torch.float64)
        with torch.no_grad():
            target = self.model.frames(q, [self.model.ee_frame])[1][:, 0, 2] + height
        for _ in range(3):
            q = q.detach().requires_grad_(True)
            with torch.enable_grad():
                z = self.model.frames(q, [self.model.ee_frame])[1][:, 0, 2]
                (gradient,) = torch.autograd.grad(z.sum(), q)
            step = (target - z.detach()) / (gradient * gradient).sum(1).clamp(min=1e-6)
            q = q.detach() + step.unsqueeze(1) * gradient
        return q.reshape(inner.shape).to(self.dtype)

    def _violation(self, waypoints: torch.Tensor) -> np.ndarray:
        """Max metres below the table limit over the waypoints, per trajectory, from float64 kinematics."""
        if self.problem.table_limit is None:
            return np.zeros(len(waypoints))
        b, n, j = waypoints.shape
        _, positions = self.model.frames(waypoints.reshape(-1, j).to(torch.float64), [self.model.ee_frame])
        z = positions[:, 0, 2].reshape(b, n)
        return torch.clamp(self.problem.table_limit - z, min=0.0).amax(1).numpy()

    def _solve(
        self,
        start: torch.Tensor,
        goal: torch.Tensor,
        inner: torch.Tensor,
        solver: Solver,
        runs: int,
        group: torch.Tensor | None = None,
        weights: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        weight = self.problem.penalty
        free = self.problem.knots - 2
        laplacian = 2.0 * torch.eye(free) - torch.diag(torch.ones(free - 1), 1) - torch.diag(torch.ones(free - 1), -1)
        efficiency = (2.0 * self.efficiency * torch.kron(laplacian, torch.eye(self.joints))).to(self.dtype)
        inner_weights = self.upsample[:, 1:-1]

        def fun(x: torch.Tensor, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
            x = x.detach().to(self.dtype).requires_grad_(True)
            with torch.enable_grad():
                knots = self.knots_of(start[rows], goal[rows], x)
                mine = None if group is None else group[rows]
                own = None if weights is None else weights[rows]
                cost, penalty, states, below = self._parts(knots, weight, mine, own)
                total = cost + penalty
                (grad,) = torch.autograd.grad(total.sum(), x)
            known = efficiency.new_zeros(len(rows), *efficiency.shape)
            inside = torch.nonzero(below > 0)  # (problem, waypoint) inside the margin: their Gauss-Newton rows
            if len(inside):
                dz = below.new_zeros(*below.shape, self.joints)
                points = inside[:, 0] * len(self.mix) + self.waypoint_rows[inside[:, 1]]
                dz[inside[:, 0], inside[:, 1]] = self.builder.height_gradient(states.flatten(0, 1)[points])
                rows_j = torch.einsum("nk,pnj->pnkj", inner_weights, dz).flatten(2)
                known = known + 2.0 * weight * rows_j.transpose(1, 2) @ rows_j
            return total.detach().double(), grad.double(), known.double()

        x, f, iterations = batched_structured_bfgs(fun, inner.double(), solver, runs, efficiency.double())
        return x.to(self.dtype), f, iterations
