"""Simulated teachers that write real recordings: feature traces (corrections and demonstrations to come)."""

from __future__ import annotations

from ferlctl._lazy import lazy

__all__ = ["TeacherStyle", "simulate_recording", "simulate_traces"]
__getattr__ = lazy(
    __name__,
    {
        "TeacherStyle": "traces",
        "simulate_recording": "traces",
        "simulate_traces": "traces",
    },
)
