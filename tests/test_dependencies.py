"""Every third-party module the package imports is a declared runtime dependency (a plain install runs it)."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from importlib.metadata import packages_distributions

from tests.test_architecture import PACKAGE

ROOT = PACKAGE.parent


def declared_distributions() -> set[str]:
    """The normalised names of ``[project].dependencies`` in pyproject.toml."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return {re.split(r"[<>=!~\[ ;]", spec)[0].lower().replace("_", "-") for spec in project["dependencies"]}


def imported_top_level_modules() -> dict[str, str]:
    """Each third-party top-level module imported anywhere in ferlctl (functions included), with one place."""
    found: dict[str, str] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top != "ferlctl" and top not in sys.stdlib_module_names:
                    found.setdefault(top, f"{path.relative_to(ROOT)}:{node.lineno}")
    return found


def test_every_imported_module_comes_from_a_declared_runtime_dependency() -> None:
    declared = declared_distributions()
    providers = packages_distributions()
    undeclared = {
        module: where
        for module, where in imported_top_level_modules().items()
        if not {d.lower().replace("_", "-") for d in providers.get(module, [])} & declared
    }
    assert not undeclared, f"imported but not declared in [project].dependencies: {undeclared}"


def test_no_pandas_through_pyarrow_in_the_package() -> None:
    """pandas is a dev extra: ``Table.to_pandas`` would break a plain install."""
    if "pandas" in declared_distributions():
        return
    users = [str(p.relative_to(ROOT)) for p in PACKAGE.rglob("*.py") if "to_pandas(" in p.read_text()]
    assert not users, users
