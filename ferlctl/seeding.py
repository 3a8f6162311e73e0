"""Where every random number comes from: one user seed, named streams derived from it here only.

| stream              | generator                              | feeds                                   |
| ------------------- | -------------------------------------- | --------------------------------------- |
| ``Stream.main``     | ``numpy.default_rng(seed)``            | a stage's own draw: tuple batches of a  |
|                     |                                        | training member, test-set angles, the   |
|                     |                                        | simulated teacher                       |
| ``Stream.traces``   | ``numpy.default_rng([seed, 1])``       | which traces a seed trains on           |
| ``Stream.selection``| ``numpy.default_rng([seed, 2])``       | subspace selection's half split         |
| ``Stream.pushes``   | ``numpy.default_rng([seed, 3])``       | the simulated person's push noise       |
| ``Stream.demos``    | ``numpy.default_rng([seed, 4])``       | which demonstrations a run uses, the    |
|                     |                                        | simulated demonstrator's noise          |
| ``Stream.irl``      | ``numpy.default_rng([seed, 5])``       | IRL pair order and induced-sample noise |
| ``Stream.objects``  | ``numpy.default_rng([seed, 6])``       | object positions per simulated trace    |
|                     |                                        | (a scene's ``per_trace`` ranges)        |
| ``Stream.bootstrap``| ``numpy.default_rng([seed, 7])``       | a member's bootstrap resample of its    |
|                     |                                        | traces                                  |
| network init        | ``torch.Generator().manual_seed(seed)``| a member's initial weights              |
| untrained baselines | seeds ``1_000_003 * (seed + 1) + i``   | the paper's random-network reference    |
| ``Stream.checks``   | ``numpy.default_rng([seed, 8])``       | which traces each check fold holds out  |
| trace checks        | seeds ``1_000_003 * (seed + 1)``       | the fold networks that check a member's |
|                     | ``+ 500_000 + k``                      | traces for contradictions               |

Streams are independent (numpy's SeedSequence spawns distinct states for distinct entropy), so
changing how many traces are drawn never changes a member's batches or weights.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

_BASELINE_STRIDE = 1_000_003
_CHECK_OFFSET = 500_000


class Stream(IntEnum):
    """Named numpy streams of one seed."""

    main = 0
    traces = 1
    selection = 2
    pushes = 3
    demos = 4
    irl = 5
    objects = 6
    bootstrap = 7
    checks = 8


def rng(seed: int, stream: Stream = Stream.main) -> np.random.Generator:
    """The numpy generator of ``stream`` for ``seed``."""
    return np.random.default_rng(seed if stream is Stream.main else [seed, int(stream)])


def baseline_seeds(seed: int, count: int) -> list[int]:
    """Initialisation seeds of the untrained reference networks of a member with ``seed``.

    Disjoint from every member seed below 1,000,002, so a baseline never equals a trained member's start.
    """
    return [_BASELINE_STRIDE * (seed + 1) + i for i in range(count)]


def check_seeds(seed: int, count: int) -> list[int]:
    """Initialisation seeds of the fold networks that check a member's traces for contradictions.

    In the same stride as :func:`baseline_seeds`, past its ten, so they never meet a member or a baseline.
    """
    return [_BASELINE_STRIDE * (seed + 1) + _CHECK_OFFSET + k for k in range(count)]
