"""The authors' TrajOpt problem's shape and constants, the solver's settings, and the straight-line start.

Problem (``trajopt_planner.py`` of andreea7b/FERL): 5 knots in joint space, start and goal fixed, the 3
inner knots x 7 joints free; the result is upsampled to 41 waypoints (T = 20 s, dt = 0.5 s) by linear
interpolation in joint space between knots at uniform times, as the authors' ``Trajectory.upsample`` does,
and features are averaged at the points (1+s)/4 along each segment. The table (end effector not below
z = -0.1016 m) is kept as a smooth penalty with a 1 cm margin (see :mod:`ferlctl.planning.optimizer`).

Joint angles are in ferlctl's convention, the one the arm's driver records and ferlctl's kinematics
reproduces frames from; the authors' OpenRAVE model needs pi added to joint 3 (``waypt[2] += pi``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ferlctl.errors import UsageError

TABLE_LIMIT = -0.1016
JOINT_CONVENTION = "ferlctl (as recorded by the JACO2 driver; the authors' OpenRAVE model adds pi to joint 3)"


@dataclass(frozen=True)
class Problem:
    """The optimisation problem's shape and constants (defaults: the authors')."""

    knots: int = 5
    interpolation: int = 4
    efficiency: float = 0.22
    horizon: float = 20.0
    timestep: float = 0.5
    table_limit: float | None = TABLE_LIMIT
    table_margin: float = 0.01
    penalty: float = 1e4

    def __post_init__(self) -> None:
        if self.knots < 2 or self.interpolation < 1:
            msg = f"knots {self.knots} and interpolation {self.interpolation}: need at least 2 knots and 1 point"
            raise UsageError(msg)
        if not (self.horizon > 0 and 0 < self.timestep <= self.horizon):
            msg = f"horizon {self.horizon} s and timestep {self.timestep} s: need 0 < timestep <= horizon"
            raise UsageError(msg)
        if self.waypoints < self.knots:
            msg = f"timestep {self.timestep} s gives {self.waypoints} waypoints, fewer than the {self.knots} knots"
            raise UsageError(msg)
        if self.penalty < 0 or self.table_margin < 0:
            msg = f"penalty {self.penalty} and table_margin {self.table_margin} must not be negative"
            raise UsageError(msg)

    @property
    def waypoints(self) -> int:
        """Upsampled waypoints: int(T / dt) + 1, as the authors' ``replan``."""
        return int(self.horizon / self.timestep) + 1

    def times(self) -> np.ndarray:
        """Times (s) of the upsampled waypoints; the last is clamped to the horizon."""
        times: np.ndarray = np.minimum(np.arange(self.waypoints) * (self.horizon / (self.waypoints - 1)), self.horizon)
        return times

    def upsample_matrix(self) -> np.ndarray:
        """(N, K) weights: waypoint i = sum_k W[i, k] knot_k, linear between knots at uniform times."""
        span = self.horizon / (self.knots - 1)
        position = self.times() / span
        segment = np.minimum(np.floor(position).astype(int), self.knots - 2)
        fraction = position - segment
        matrix = np.zeros((self.waypoints, self.knots))
        rows = np.arange(self.waypoints)
        matrix[rows, segment] = 1.0 - fraction
        matrix[rows, segment + 1] += fraction
        return matrix

    def feature_matrix(self) -> np.ndarray:
        """((K-1) * S, K) weights of the points (1+s)/S along each segment where features are averaged."""
        fractions = (1.0 + np.arange(self.interpolation)) / self.interpolation
        matrix = np.zeros(((self.knots - 1) * self.interpolation, self.knots))
        for segment in range(self.knots - 1):  # K-1 = 4 rows blocks, built once
            rows = slice(segment * self.interpolation, (segment + 1) * self.interpolation)
            matrix[rows, segment] = 1.0 - fractions
            matrix[rows, segment + 1] = fractions
        return matrix


@dataclass(frozen=True)
class Solver:
    """How to solve: iterations (one evaluation each), step cap and first step (rad), stopping tolerances,
    structured starts (the straight line, then lifted ones), random restarts (normal noise of
    ``restart_scale`` rad on the inner knots), culling (after ``cull`` iterations each pair keeps its
    ``keep`` best runs; 0 keeps all), problems per batch. The defaults are the authors' single start."""

    iterations: int = 50
    max_step: float = 1.0
    first_step: float = 0.1
    ftol: float = 1e-9
    gtol: float = 1e-6
    starts: int = 1
    lift: float = 0.25
    restarts: int = 0
    restart_scale: float = 1.0
    keep: int = 0
    cull: int = 10
    seed: int = 0
    chunk: int = 4096

    def __post_init__(self) -> None:
        if min(self.iterations, self.restarts, self.keep, self.cull) < 0 or self.chunk < 1 or self.starts < 1:
            msg = (
                f"iterations {self.iterations}, starts {self.starts}, restarts {self.restarts}, keep {self.keep}, "
                f"cull {self.cull}, chunk {self.chunk}: out of range"
            )
            raise UsageError(msg)
        if not (self.max_step > 0 and self.first_step > 0 and self.restart_scale >= 0):
            msg = "max_step and first_step must be positive, restart_scale not negative"
            raise UsageError(msg)


#: The authors' setting: 50 iterations from the straight line alone.
AUTHORS = Solver()
#: ``plan``'s and evaluate-reward's default: the straight line, two lifted starts and three random ones,
#: each pair keeping its two best after 10 iterations, 70 in all (on 20 pairs of tasks 1 and 3, 0.954 and
#: 0.930 of the best known improvement over the straight line, against the authors' setting's 0.918 and 0.908).
PLAN = Solver(iterations=70, starts=3, restarts=3, keep=2, cull=10)


def straight_line(starts: torch.Tensor, goals: torch.Tensor, count: int) -> torch.Tensor:
    """(B, count, J) configurations evenly spaced on the joint-space segment from start to goal."""
    fractions = torch.linspace(0.0, 1.0, count, dtype=starts.dtype).reshape(1, count, 1)
    return starts.unsqueeze(1) + fractions * (goals - starts).unsqueeze(1)
