"""The planner's batched quasi-Newton solver on problems with a known answer."""

from __future__ import annotations

import torch

from ferlctl.planning.bfgs import batched_structured_bfgs
from ferlctl.planning.problem import Solver

CURVATURE = torch.tensor([1.0, 0.01], dtype=torch.float64)  # the true Hessian's diagonal
PULL = torch.tensor([1.0, 0.05], dtype=torch.float64)  # minimum at PULL / CURVATURE = (1, 5)


def _quadratic(x: torch.Tensor, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """0.5 x'Hx - b'x with nothing known of its Hessian (the planner's known part: the table penalty's)."""
    value = 0.5 * (CURVATURE * x * x).sum(1) - (PULL * x).sum(1)
    return value, CURVATURE * x - PULL, x.new_zeros(len(rows), 2, 2)


def test_a_starting_matrix_that_overstates_the_curvature_is_learned_down() -> None:
    """The planner starts from the efficiency term's Hessian, which the rewarding terms' negative curvature makes
    too stiff: held fixed, every step would be 100x too short along the flat direction; learned from, the
    secants correct it and the minimum is reached in a few iterations."""
    x0 = torch.zeros(3, 2, dtype=torch.float64)
    stiff = torch.eye(2, dtype=torch.float64)  # the second direction's curvature overstated 100x
    x, f, iterations = batched_structured_bfgs(_quadratic, x0, Solver(iterations=40, max_step=10.0), 1, stiff)
    expected = PULL / CURVATURE
    assert torch.allclose(x, expected.expand(3, 2), atol=1e-5)
    assert torch.allclose(f, torch.full((3,), -0.5 * float((PULL * expected).sum()), dtype=torch.float64))
    assert int(iterations.max()) < 20


def test_a_rejected_step_shrinks_the_next_one_at_once() -> None:
    """After a run of good steps the damping is tiny; a step into a wall must not cost a run of rejected ones
    while it grows back (it was multiplied by 4 per rejection): the next step is at most a quarter of the
    rejected one. A bowl centred at (100, 100) behind a wall at 87, from 0 with steps of at most 10."""
    tried: list[torch.Tensor] = []

    def walled(x: torch.Tensor, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        tried.append(x.clone())
        centre = x - 100.0
        value = 0.5 * (centre * centre).sum(1) + torch.where((x > 87.0).any(1), 1e9, 0.0)
        return value, centre, x.new_zeros(len(rows), 2, 2)

    x0 = torch.zeros(1, 2, dtype=torch.float64)
    exact = torch.eye(2, dtype=torch.float64)
    x, _, _ = batched_structured_bfgs(walled, x0, Solver(iterations=30, max_step=10.0), 1, exact)
    rejected = [bool((point > 87.0).any()) for point in torch.cat(tried[1:])]
    first = rejected.index(True)
    in_a_row = next((i for i, r in enumerate(rejected[first:]) if not r), len(rejected) - first)
    assert 1 <= in_a_row <= 2
    assert float(x.max()) <= 87.0
