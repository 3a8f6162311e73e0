"""Kinematics: URDF -> differentiable chain, the raw-state layout and builder, the states artefact."""

from __future__ import annotations

from ferlctl._lazy import lazy

__all__ = [
    "RawStateBuilder",
    "RobotModel",
    "StateLayout",
    "States",
    "build_states",
    "check_against",
    "load_recorded_frames",
    "read_states",
]
__getattr__ = lazy(
    __name__,
    {
        "RawStateBuilder": "layout",
        "RobotModel": "model",
        "StateLayout": "layout",
        "States": "states",
        "build_states": "states",
        "check_against": "check",
        "load_recorded_frames": "check",
        "read_states": "states",
    },
)
