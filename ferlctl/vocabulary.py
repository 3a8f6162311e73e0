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
    """What a recording holds: feature traces (for learn-feature) or task demonstrations (for rewards)."""

    traces = "traces"
    demos = "demos"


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
