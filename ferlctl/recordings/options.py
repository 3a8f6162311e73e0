"""What shapes an ingest besides the input paths: typed, with the defaults stated once (the CLI reads them)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from ferlctl.errors import UsageError
from ferlctl.vocabulary import Format, Kind, Order, TimeBasis, Units

#: Where recordings written here put the joint states, and the annotation events (JSON in std_msgs/String).
DEFAULT_TOPIC = "/joint_states"
ANNOTATION_TOPIC = "/ferl/annotations"
#: Topic of the plans a robot executes during a correction session (JointTrajectory).
PLAN_TOPIC = "/ferl/plan"
#: The authors' per-joint interaction thresholds (N m), ``INTERACTION_TORQUE_EPSILON``.
AUTHORS_EPSILON = (4.0, 5.0, 3.0, 4.0, 1.5, 1.5, 1.5)
#: The authors' sensed-torque bias of their JACO2 (N m), ``INTERACTION_TORQUE_THRESHOLD``.
AUTHORS_BASELINE = (0.88414821, 17.22751856, -0.40134936, 6.23537946, -0.90013662, 1.32379884, 0.10218059)

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.scene import Scene


@dataclass(frozen=True)
class FieldSpec:
    """A numeric message field read as one joint: ``source`` path in the message, joint ``name``."""

    source: str
    name: str


@dataclass(frozen=True)
class IngestOptions:
    """Everything that shapes an ingest besides the input paths (recorded in the provenance)."""

    fmt: Format | None = None  # None: detected from the content
    topic: str | None = None  # None: the only joint-like topic
    joints: list[str] | None = None
    fields: list[FieldSpec] | None = None
    units: Units = Units.auto
    time: TimeBasis = TimeBasis.log
    annotations: str | None = None  # None: a */annotations String topic if present
    segments: Path | None = None
    trim: float = 1e-3  # rad; 0.01 eats real samples of the FERL data
    kind: Kind = Kind.traces
    order: Order | None = None  # None: as the annotations say, else increasing
    scene: Scene | None = None
    salvage: bool = False

    def __post_init__(self) -> None:
        # library users may pass the enums' string values; store the enums
        for name, kind in (("fmt", Format), ("units", Units), ("time", TimeBasis), ("kind", Kind), ("order", Order)):
            value = getattr(self, name)
            if value is not None and not isinstance(value, kind):
                try:
                    object.__setattr__(self, name, kind(value))
                except ValueError:
                    choices = ", ".join(kind)
                    raise UsageError(f"choose one of {choices}", parameter=name, value=value) from None
        if self.joints is not None and len(set(self.joints)) != len(self.joints):
            raise UsageError("a joint may be named once", parameter="joints", value=self.joints)
        if self.kind is Kind.demos and self.order is not None:
            raise UsageError("applies to feature traces, not demonstrations", parameter="order", value=str(self.order))
        if not self.trim >= 0:
            raise UsageError("must be 0 or more", parameter="trim", value=self.trim)


@dataclass(frozen=True)
class CorrectionOptions:
    """Which topics hold what, and how a push is told apart: torque minus ``baseline`` above ``epsilon``
    on some joint. ``baseline`` None: the session annotation's ``torque_baseline``, else zeros."""

    topic: str | None = None
    plan_topic: str = PLAN_TOPIC
    annotations: str = ANNOTATION_TOPIC
    baseline: tuple[float, ...] | None = None
    epsilon: tuple[float, ...] = AUTHORS_EPSILON
    fmt: Format | None = None
