"""Simulated teachers that write real recordings: feature traces (corrections and demonstrations to come)."""

from __future__ import annotations

from ferlctl._lazy import lazy

__all__ = [
    "PusherStyle",
    "TeacherStyle",
    "simulate_corrections",
    "simulate_push",
    "simulate_recording",
    "simulate_traces",
    "teach",
]
__getattr__ = lazy(
    __name__,
    {
        "TeacherStyle": "traces",
        "simulate_recording": "traces",
        "simulate_traces": "traces",
        "PusherStyle": "corrections",
        "simulate_corrections": "corrections",
        "simulate_push": "corrections",
        "teach": "corrections",
    },
)
