"""``ferlctl teach``: the paper's user-study interface, a page where a person drags the arm to give feature
traces, saved as real recordings, and sees the feature learned from them."""

from __future__ import annotations

from ferlctl._lazy import lazy

__all__ = [
    "DEFAULT_TASKS",
    "FeatureView",
    "Served",
    "Task",
    "TeachApp",
    "TeachSession",
    "check_port",
    "load_meshes",
    "make_tasks",
    "serve",
    "solve_ik",
]
__getattr__ = lazy(
    __name__,
    {
        "DEFAULT_TASKS": "tasks",
        "FeatureView": "learning",
        "Served": "server",
        "Task": "tasks",
        "TeachApp": "app",
        "TeachSession": "session",
        "check_port": "server",
        "load_meshes": "meshes",
        "make_tasks": "tasks",
        "serve": "server",
        "solve_ik": "ik",
    },
)
