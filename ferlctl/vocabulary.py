"""The words every stage shares: container formats, units, time bases, trace order, precision.

Both the CLI (as choices) and the library (as typed options) use these enums; their values are
what artefacts store.
"""

from __future__ import annotations

from enum import StrEnum


class Format(StrEnum):
    """Recording container kinds."""

    ros1 = "ros1"
    ros2 = "ros2"
    mcap = "mcap"


class Units(StrEnum):
    """Joint angle units in a recording; ``auto`` trusts only message types that say what they hold."""

    auto = "auto"
    deg = "deg"
    rad = "rad"


class TimeBasis(StrEnum):
    """Which timestamp segmentation uses: the recorder's log time or the message header stamp."""

    log = "log"
    header = "header"


class Kind(StrEnum):
    """What a recording holds: feature traces (for learn-feature), task demonstrations (for rewards) or
    physical corrections (pushes while a plan executes, for ``correct``)."""

    traces = "traces"
    demos = "demos"
    corrections = "corrections"


class Order(StrEnum):
    """Direction of the feature value along a trace: low->high (the public FERL data) or high->low."""

    increasing = "increasing"
    decreasing = "decreasing"

    @property
    def labels(self) -> tuple[float, float]:
        """(start, end) labels of a trace taught in this direction."""
        return (0.0, 1.0) if self is Order.increasing else (1.0, 0.0)


class Contradicting(StrEnum):
    """What learning does with traces that contradict the others: not check, warn, drop, flip or relabel them."""

    off = "off"
    warn = "warn"
    drop = "drop"
    flip = "flip"
    relabel = "relabel"


class Precision(StrEnum):
    """Floating-point precision of kinematics and stored states."""

    float64 = "float64"
    float32 = "float32"


class Behaviours(StrEnum):
    """Which rewards ``evaluate-reward`` plans the pairs under (planning costs about 2 s per reward)."""

    largest = "largest"  # per method, the rewards with the most data (the paper's 10 traces / demonstrations)
    all = "all"
    none = "none"


class Sampling(StrEnum):
    """How IRL draws more than one induced trajectory per start-goal pair."""

    restarts = "restarts"  # local optima from the straight line plus noisy starts (spread rad on the inner knots)
    noise = "noise"  # the optimum plus N(0, spread^2) on every inner waypoint (the authors' gen='waypt')


class Moves(StrEnum):
    """How the simulated teacher steps: steepest in joint angles, or in the end effector's pose (a hand moving it)."""

    joint = "joint"
    task = "task"
