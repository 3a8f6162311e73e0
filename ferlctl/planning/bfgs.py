"""A quasi-Newton trust-region method batched over independent problems (the planner's solver).

The table penalty's Hessian is Gauss-Newton and known; a damped BFGS matrix per problem learns the rest,
starting from the efficiency term's exact Hessian (held fixed, it overstated the curvature wherever the
reward's terms curve down, and the steps then crawled: 0.944 and 0.906 of the best known improvement on
tasks 1 and 3 became 0.954 and 0.930 in the same iterations). Each problem has its own damping and step
bound (a trust region), so independent problems never couple, and takes one evaluation per iteration;
converged problems leave the batch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from collections.abc import Callable

    from ferlctl.planning.problem import Solver


def batched_structured_bfgs(
    fun: Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor, torch.Tensor]],
    x0: torch.Tensor,
    solver: Solver,
    runs: int = 1,
    initial: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Minimise P independent problems at once, one evaluation per iteration.

    ``fun(x, rows)`` gives values (R,), gradients (R, n) and the known part of the Hessian (R, n, n)
    (the planner's: Gauss-Newton table penalty); a damped BFGS matrix B per problem learns the rest from
    secants with the known part removed, starting from ``initial`` (n, n) (the planner's: the efficiency
    term's exact Hessian) or, without one, a scaled identity. Each problem takes the Levenberg-Marquardt
    step (B + known + lambda I) d = -g with its own lambda, no longer than its bound (max-norm), kept if
    the decrease is a fair share of the model's prediction; lambda shrinks after good steps and grows
    after bad ones (a trust region, like TrajOpt's), and a rejected step bounds the next to a quarter of
    it (a run of good steps leaves lambda tiny; growing it back 4x per rejection took a dozen
    evaluations). Converged problems leave the batch. Problems come in groups of ``runs`` consecutive
    ones (the starts of one pair): after ``solver.cull`` iterations each group keeps its ``solver.keep``
    lowest (0: all) and the rest leave. Returns x, f and iterations per problem.
    """
    problems, n = x0.shape
    eps = torch.finfo(x0.dtype).eps
    ftol = max(solver.ftol, 10 * eps)
    eye = torch.eye(n, dtype=x0.dtype)
    x = x0.clone()
    f, g, known = fun(x, torch.arange(problems))
    learned = x.new_zeros(problems, n, n) if initial is None else initial.to(x).expand(problems, n, n).clone()
    started = torch.full((problems,), initial is not None, dtype=torch.bool)
    damping = (g.abs().amax(1) / solver.first_step).clamp(min=1e-8)  # first step about first_step rad
    iterations = torch.zeros(problems, dtype=torch.long)
    radius = x.new_full((problems,), solver.max_step)
    active = g.abs().amax(1) > solver.gtol
    for iteration in range(solver.iterations):
        if iteration == solver.cull and 0 < solver.keep < runs:
            rank = f.reshape(-1, runs).argsort(dim=1, stable=True).argsort(dim=1, stable=True).flatten()
            active &= rank < solver.keep
        rows = torch.nonzero(active).flatten()
        if len(rows) == 0:
            break
        hessian = learned[rows] + known[rows]
        factor, info = torch.linalg.cholesky_ex(hessian + damping[rows, None, None] * eye)
        while bool((info > 0).any()):  # indefinite by rounding: more damping
            damping[rows[info > 0]] *= 4.0
            factor, info = torch.linalg.cholesky_ex(hessian + damping[rows, None, None] * eye)
        step = -torch.cholesky_solve(g[rows].unsqueeze(2), factor).squeeze(2)
        step = step * torch.clamp(radius[rows] / step.abs().amax(1).clamp(min=eps), max=1.0).unsqueeze(1)
        length = step.abs().amax(1)
        predicted = -((g[rows] * step).sum(1) + 0.5 * (step * (hessian @ step.unsqueeze(2)).squeeze(2)).sum(1))
        f_new, g_new, k_new = fun(x[rows] + step, rows)
        iterations[rows] += 1
        decrease = f[rows] - f_new
        ratio = torch.where(torch.isfinite(f_new), decrease / predicted.clamp(min=eps * (1.0 + f[rows].abs())), -1.0)
        good = ratio > 1e-4
        radius[rows] = torch.where(
            ~good,
            0.25 * length,
            torch.where(
                (ratio > 0.75) & (length >= 0.99 * radius[rows]),
                (2.0 * radius[rows]).clamp(max=solver.max_step),
                radius[rows],
            ),
        )
        damping[rows] = torch.where(
            ratio > 0.75, damping[rows] / 3.0, torch.where(ratio < 0.25, damping[rows] * 4.0, damping[rows])
        )
        finite = torch.isfinite(f_new) & torch.isfinite(g_new).all(1)
        rest = g_new - g[rows] - (k_new @ step.unsqueeze(2)).squeeze(2)
        moved = finite & (
            torch.linalg.vector_norm(step, dim=1) > eps * (1.0 + torch.linalg.vector_norm(x[rows], dim=1))
        )
        update = rows[moved]
        learned[update] = _damped_bfgs(learned[update], step[moved], rest[moved], started[update])
        started[update] = True
        kept = rows[good]
        x[kept] = x[kept] + step[good]
        f[kept], g[kept], known[kept] = f_new[good], g_new[good], k_new[good]
        converged = good & ((decrease <= ftol * (1.0 + f[rows].abs())) | (g_new.abs().amax(1) <= solver.gtol))
        active[rows[converged]] = False
        active[rows[damping[rows] > 1e12]] = False  # no step helps: a minimum at this precision
    return x, f, iterations


def _damped_bfgs(b: torch.Tensor, s: torch.Tensor, y: torch.Tensor, started: torch.Tensor) -> torch.Tensor:
    """Powell-damped BFGS update of Hessian approximations b (R, n, n) with steps s and secants y; an
    unstarted b is first set to |y| / |s| times the identity. Updates that rounding made unsafe are skipped."""
    tiny = torch.finfo(s.dtype).tiny
    scale = torch.linalg.vector_norm(y, dim=1) / torch.linalg.vector_norm(s, dim=1)
    eye = torch.eye(s.shape[1], dtype=s.dtype)
    b = torch.where(started[:, None, None], b, scale.clamp(min=1e-8)[:, None, None] * eye)
    bs = (b @ s.unsqueeze(2)).squeeze(2)
    sbs = (s * bs).sum(1)
    sy = (s * y).sum(1)
    theta = torch.where(sy >= 0.2 * sbs, torch.ones_like(sy), 0.8 * sbs / (sbs - sy).clamp(min=tiny))
    r = theta.unsqueeze(1) * y + (1.0 - theta).unsqueeze(1) * bs
    sr = (s * r).sum(1)
    safe = (sbs > 0) & (sr > 0)
    sbs, sr = sbs.clamp(min=tiny), sr.clamp(min=tiny)
    updated = (
        b - bs.unsqueeze(2) * bs.unsqueeze(1) / sbs[:, None, None] + r.unsqueeze(2) * r.unsqueeze(1) / sr[:, None, None]
    )
    updated = 0.5 * (updated + updated.transpose(1, 2))
    return torch.where((safe & torch.isfinite(updated).all(2).all(1))[:, None, None], updated, b)
