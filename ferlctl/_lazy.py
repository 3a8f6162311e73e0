"""Lazy public names for package ``__init__`` modules: importing a package stays cheap (no torch)."""

from __future__ import annotations

import importlib
from typing import Any


def lazy(package: str, names: dict[str, str]) -> Any:
    """A module ``__getattr__`` that imports ``names[name]`` (a submodule of ``package``) on first use."""

    def __getattr__(name: str) -> Any:  # noqa: N807 - the module hook's required name
        if name not in names:
            msg = f"module {package!r} has no attribute {name!r}"
            raise AttributeError(msg)
        return getattr(importlib.import_module(f"{package}.{names[name]}"), name)

    return __getattr__
