"""Every ferlctl command of the README runs as written, in order, from a checkout's root."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from tests.conftest import ROOT, SHARED, run_cli


def readme_commands() -> list[tuple[list[str], int]]:
    """The ``ferlctl`` lines of the README's bash blocks (continuations joined) and the exit each expects."""
    text = (ROOT / "README.md").read_text()
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        for line in block.replace("\\\n", " ").splitlines():
            command, _, comment = line.partition("#")
            words = shlex.split(command)
            if words[:1] == ["ferlctl"]:
                expected = re.search(r"exit (\d+)", comment)
                commands.append((words[1:], int(expected.group(1)) if expected else 0))
    return commands


def test_the_readme_names_the_commands_it_documents() -> None:
    names = {words[0] for words, _ in readme_commands()}
    assert {"ingest", "states", "learn-feature", "evaluate", "plan", "correct"} <= names


@pytest.mark.slow
def test_every_readme_command_runs_as_written(tmp_path: Path) -> None:
    if not (SHARED / "arrays").is_dir():
        pytest.skip("../shared/data/ferl is not present")
    checkout = tmp_path / "checkout"
    checkout.mkdir()
    (checkout / "examples").symlink_to(ROOT / "examples")
    (tmp_path / "shared").symlink_to(SHARED.parents[1])
    for words, expected in readme_commands():
        result = run_cli(*words, cwd=checkout)
        assert result.code == expected, (words, result.stderr)
        assert "Traceback" not in result.stderr
