"""The README and docs/ as written: every ``ferlctl`` line of their bash blocks runs, in a declared
order, from a checkout's root; together they cover every command; their relative links resolve."""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import typer.main

from ferlctl.cli.app import app
from tests.conftest import ROOT, SHARED, Result, as_a_terminal_job, run_cli

#: The pages whose blocks run, in order: a page may use what the README's tour and earlier pages wrote.
PAGES = (
    "README.md",
    "docs/ingest.md",
    "docs/states.md",
    "docs/features.md",
    "docs/evaluate.md",
    "docs/simulate.md",
    "docs/rewards.md",
    "docs/teach.md",
    "docs/batches.md",
    "docs/findings.md",
    "docs/benchmarks.md",
    "docs/architecture.md",
)
#: Commands that serve until Ctrl-C: the test starts them, waits for their URL, then stops them.
SERVED = {"teach"}
#: Every Markdown file whose relative links must resolve.
LINKED = (*PAGES, "experiments/README.md", *(f"schemas/{p.name}" for p in sorted((ROOT / "schemas").glob("*.md"))))

FENCE = re.compile(r"^```.*?^```", re.S | re.M)
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def page_commands(page: str) -> list[tuple[list[str], int]]:
    """The ``ferlctl`` lines of one page's bash blocks (continuations joined) and the exit each expects."""
    text = (ROOT / page).read_text()
    commands = []
    for block in re.findall(r"^```bash\n(.*?)^```", text, re.S | re.M):
        for line in block.replace("\\\n", " ").splitlines():
            command, _, comment = line.partition("#")
            words = shlex.split(command)
            if words[:1] == ["ferlctl"]:
                expected = re.search(r"exit (\d+)", comment)
                commands.append((words[1:], int(expected.group(1)) if expected else 0))
    return commands


def documented_commands() -> set[str]:
    """Every command the blocks run, as ``name`` or ``group name``."""
    groups = app_commands_by_group()
    names = set()
    for page in PAGES:
        for words, _ in page_commands(page):
            names.add(" ".join(words[:2]) if words[0] in groups else words[0])
    return names


def app_commands_by_group() -> dict[str, set[str]]:
    """The app's command groups and their subcommands (a plain command is not a key)."""
    root = typer.main.get_command(app)
    commands = getattr(root, "commands", {})
    return {name: set(sub.commands) for name, sub in commands.items() if hasattr(sub, "commands")}


def app_commands() -> set[str]:
    """Every command the app offers, as ``name`` or ``group name``."""
    root = typer.main.get_command(app)
    names = set()
    for name, command in getattr(root, "commands", {}).items():
        subcommands = getattr(command, "commands", None)
        names |= {f"{name} {sub}" for sub in subcommands} if subcommands is not None else {name}
    return names


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """The anchors of a Markdown file's headings (repeated headings get -1, -2, ... as on GitHub)."""
    found: set[str] = set()
    for heading in re.findall(r"^#+ (.*)$", FENCE.sub("", path.read_text()), re.M):
        base = anchor = slug(heading)
        count = 0
        while anchor in found:
            count += 1
            anchor = f"{base}-{count}"
        found.add(anchor)
    return found


def test_every_docs_page_runs_in_the_declared_order() -> None:
    assert {f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md")} == set(PAGES[1:])


def test_the_readme_runs_the_tour_of_the_stages() -> None:
    names = {words[0] for words, _ in page_commands("README.md")}
    assert {"ingest", "states", "learn-feature", "show", "testset", "evaluate"} <= names
    assert {"ingest", "states", "learn-feature", "evaluate", "plan", "correct"} <= documented_commands()


def test_the_docs_run_every_command_of_the_app() -> None:
    offered = app_commands()
    assert {"ingest", "simulate traces", "reward init"} <= offered  # the app was read
    assert offered - documented_commands() == set()


def test_the_readme_states_the_two_commands_and_stays_a_front_door() -> None:
    text = (ROOT / "README.md").read_text()
    assert "make demo" in text
    assert "make test" in text
    assert len(text.splitlines()) <= 300


def test_relative_links_resolve() -> None:
    broken = []
    for page in LINKED:
        path = ROOT / page
        for target in LINK.findall(FENCE.sub("", path.read_text())):
            if re.match(r"[a-z]+:", target):
                continue
            file, _, anchor = target.partition("#")
            linked = (path.parent / file).resolve() if file else path
            if not linked.exists():
                broken.append(f"{page}: {target} (no such file)")
            elif anchor and linked.suffix == ".md" and anchor not in anchors(linked):
                broken.append(f"{page}: {target} (no such heading)")
    assert broken == []


@pytest.mark.slow
def test_every_documented_command_runs_as_written(tmp_path: Path) -> None:
    if not (SHARED / "arrays").is_dir():
        pytest.skip("../shared/data/ferl is not present")
    checkout = tmp_path / "checkout"
    checkout.mkdir()
    (checkout / "examples").symlink_to(ROOT / "examples")
    (tmp_path / "shared").symlink_to(SHARED.parents[1])
    for page in PAGES:
        for words, expected in page_commands(page):
            result = serve_and_stop(words, checkout) if words[0] in SERVED else run_cli(*words, cwd=checkout)
            assert result.code == expected, (page, words, result.stderr)
            assert "Traceback" not in result.stderr, (page, words)


def serve_and_stop(words: list[str], cwd: Path) -> Result:
    """Run a serving command until it prints its URL, then Ctrl-C it as a person would; its exit and output."""
    env = {**os.environ, "COLUMNS": "200", "PATH": "/usr/bin:/bin"}
    with subprocess.Popen(
        [sys.executable, "-m", "ferlctl", *words],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=as_a_terminal_job(),  # noqa: PLW1509 - the child only sets dispositions
    ) as proc:
        assert proc.stdout is not None
        seen = []
        for line in proc.stdout:  # ends when the process exits, so a failed start cannot hang the test
            seen.append(line)
            if "http://" in line:
                proc.send_signal(signal.SIGINT)
                break
        try:
            out, err = proc.communicate(timeout=120)
        finally:  # a server that outlives its Ctrl-C fails the test instead of hanging it
            proc.kill()
    return Result(proc.returncode, "".join(seen) + out, err)
