"""The house rules the restructure set: library text in domain terms, stage modules apart, public names."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "ferlctl"
FLAG = re.compile(r"[\"'][^\"']*--[a-z][a-z-]+")


def library_modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "cli" not in p.relative_to(PACKAGE).parts)


def test_library_text_never_spells_a_command_line_flag() -> None:
    offenders = [
        f"{path.relative_to(PACKAGE)}:{n}"
        for path in library_modules()
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if FLAG.search(line)
    ]
    assert not offenders, offenders


def test_stage_modules_do_not_import_the_app_and_only_the_cli_prints() -> None:
    for path in sorted((PACKAGE / "cli").glob("*.py")):
        if path.name in {"app.py", "__init__.py"}:
            continue
        imported = {node.module for node in ast.walk(ast.parse(path.read_text())) if isinstance(node, ast.ImportFrom)}
        assert "ferlctl.cli.app" not in imported, path.name
    for path in library_modules():
        calls = [
            node
            for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "print"
        ]
        assert not calls, path


PACKAGES = ["recordings", "kinematics", "features", "evaluate", "simulate", "planning", "reward", "teach"]


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_of_a_package_resolves(package: str) -> None:
    module = importlib.import_module(f"ferlctl.{package}")
    assert module.__all__
    for name in module.__all__:
        assert getattr(module, name) is not None, name
    with pytest.raises(AttributeError):
        _ = module.no_such_name


def test_importing_the_cli_does_not_import_torch() -> None:
    import subprocess
    import sys

    code = "import sys, ferlctl.cli.app; print('torch' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "False"
