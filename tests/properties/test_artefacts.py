"""Damaged artefacts of every kind given to the commands that read them: the promise holds for each.

A property is one reader (a command on one artefact kind, one file of it, one family of mutations).
Each example copies the session's valid artefact into a fresh folder, damages the copy, runs the command
in-process and judges the run (tests/properties/promise.py). The quick profile runs a few examples of
each in ``make test``; ``make fuzz`` runs the long one, with the slow readers too.
"""

from __future__ import annotations

import re
import tempfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import given, seed
from hypothesis import strategies as st

from tests.properties.chain import LEARN, SCENE, Chain
from tests.properties.mutations import (
    ACCEPT,
    EITHER,
    REFUSE,
    Mutation,
    column_mutations,
    copy_artefact,
    json_mutations,
    metadata_mutations,
    weight_mutations,
)
from tests.properties.profiles import SEED
from tests.properties.promise import run_and_judge

Strategy = Callable[[Path], st.SearchStrategy[Mutation]]
#: (the session's artefacts, the damaged copy, the output) -> the command's arguments.
Command = Callable[[Chain, Path, Path], tuple[object, ...]]


def _parquet(path: Path) -> st.SearchStrategy[Mutation]:
    return st.one_of(metadata_mutations(path), column_mutations(path))


@dataclass(frozen=True)
class Reader:
    """A command that reads one artefact kind, and which file of the artefact the mutations damage."""

    artefact: str
    file: str
    mutations: Strategy
    command: Command
    output: str | None
    suffix: str = ".parquet"
    slow: bool = False
    #: Artefacts the damaged one names by a relative path, copied beside it.
    beside: tuple[str, ...] = ()
    #: Files the command writes next to its output (suffixes of the output's name), allowed on success.
    pages: tuple[str, ...] = ()
    #: The damaged artefact is the command's output: the command reads it to decide whether it may replace it
    #: (a damaged earlier output may be replaced or refused; neither a traceback nor a mix).
    replaces: bool = False


def _show(chain: Chain, artefact: Path, out: Path) -> tuple[object, ...]:
    return ("show", artefact)


def _plan_irl_reward(chain: Chain, artefact: Path, out: Path) -> tuple[object, ...]:
    """Plan the chain's pairs under an IRL reward folder's REWARD.json (one iteration: the read is the test)."""
    return (
        "plan",
        artefact / "REWARD.json",
        "--scene",
        SCENE,
        "--pairs",
        chain.path("pairs"),
        "--iterations",
        "1",
        "-o",
        out,
    )


READERS: dict[str, Reader] = {
    "states<-traces": Reader("traces", "", _parquet, lambda c, a, o: ("states", a, "-o", o), "states"),
    "learn-feature<-states": Reader(
        "states", "", _parquet, lambda c, a, o: ("learn-feature", a, *LEARN, "-o", o), "feature", ""
    ),
    "apply<-states": Reader("states", "", _parquet, lambda c, a, o: ("apply", c.path("feature"), a, "-o", o), "values"),
    "apply<-testset": Reader(
        "testset", "", _parquet, lambda c, a, o: ("apply", c.path("feature"), a, "-o", o), "values"
    ),
    "plan<-pairs": Reader(
        "pairs",
        "",
        _parquet,
        lambda c, a, o: ("plan", c.path("reward"), "--scene", SCENE, "--pairs", a, "--iterations", "1", "-o", o),
        "trajectories",
    ),
    "show<-feature.json": Reader("feature", "feature.json", json_mutations, _show, None),
    "apply<-feature.json": Reader(
        "feature", "feature.json", json_mutations, lambda c, a, o: ("apply", a, c.path("states"), "-o", o), "values"
    ),
    "reward-init<-feature.json": Reader(
        "feature",
        "feature.json",
        json_mutations,
        lambda c, a, o: ("reward", "init", "--term", f"{a}=1", "-o", o),
        "reward",
        ".json",
    ),
    "show<-ensemble": Reader("ensemble", "seed-1/feature.json", json_mutations, _show, None),
    "learn-feature<-subspace": Reader(
        "subspace",
        "",
        json_mutations,
        lambda c, a, o: ("learn-feature", c.path("states"), "--subspace-from", a, "--epochs", "1", "-o", o),
        "feature",
        "",
    ),
    "reward-show<-reward": Reader(
        "reward", "", json_mutations, lambda c, a, o: ("reward", "show", a), None, beside=("feature",)
    ),
    "plan<-reward": Reader(
        "reward",
        "",
        json_mutations,
        lambda c, a, o: ("plan", a, "--scene", SCENE, "--pairs", c.path("pairs"), "--iterations", "1", "-o", o),
        "trajectories",
        beside=("feature",),
    ),
    "states->states": Reader(
        "states", "", _parquet, lambda c, a, o: ("states", c.path("traces"), "-o", o), "states", replaces=True
    ),
    "reward-init->reward": Reader(
        "reward",
        "",
        json_mutations,
        lambda c, a, o: ("reward", "init", "--term", "table=1", "-o", o),
        "reward",
        ".json",
        replaces=True,
    ),
    "show<-weights": Reader("feature", "weights.safetensors", weight_mutations, _show, None),
    "apply<-weights": Reader(
        "feature",
        "weights.safetensors",
        weight_mutations,
        lambda c, a, o: ("apply", a, c.path("testset"), "-o", o),
        "values",
    ),
    "show<-ensemble-weights": Reader("ensemble", "seed-0/weights.safetensors", weight_mutations, _show, None),
    # slow: their artefacts or commands take seconds each (simulated sessions, IRL, suggest, reports)
    "suggest-starts<-ensemble": Reader(
        "ensemble",
        "seed-1/weights.safetensors",
        weight_mutations,
        lambda c, a, o: ("suggest-starts", a, "--candidates", c.path("testset"), "-k", "2", "-o", o),
        "starts",
        slow=True,
        pages=(".html",),
    ),
    "suggest-starts<-testset": Reader(
        "testset",
        "",
        _parquet,
        lambda c, a, o: ("suggest-starts", c.path("ensemble"), "--candidates", a, "-k", "2", "-o", o),
        "starts",
        slow=True,
        pages=(".html",),
    ),
    "evaluate<-testset": Reader(
        "testset",
        "",
        _parquet,
        lambda c, a, o: ("evaluate", c.path("feature"), "--gt", "laptop", "--testset", a, "-o", o),
        "report",
        "",
        slow=True,
    ),
    "evaluate->report": Reader(
        "report",
        "report.json",
        json_mutations,
        lambda c, a, o: ("evaluate", c.path("feature"), "--gt", "laptop", "--testset", c.path("testset"), "-o", o),
        "report",
        "",
        slow=True,
        replaces=True,
    ),
    "simulate-traces<-starts": Reader(
        "starts",
        "",
        _parquet,
        lambda c, a, o: ("simulate", "traces", "--gt", "laptop", "--scene", SCENE, "--starts", a, "-o", o),
        "recording",
        ".mcap",
        slow=True,
    ),
    "simulate-traces<-plans": Reader(
        "plans",
        "",
        _parquet,
        lambda c, a, o: ("simulate", "traces", "--gt", "laptop", "--scene", SCENE, "--starts", a, "-n", "2", "-o", o),
        "recording",
        ".mcap",
        slow=True,
    ),
    "learn-reward<-demos": Reader(
        "demos",
        "",
        _parquet,
        lambda c, a, o: (
            "learn-reward",
            a,
            "--feature",
            "table",
            "--feature",
            c.path("feature"),
            "--scene",
            SCENE,
            "--iterations",
            "1",
            "-o",
            o,
        ),
        "reward",
        ".json",
        slow=True,
    ),
    "irl<-demos": Reader(
        "demos",
        "",
        _parquet,
        lambda c, a, o: ("irl", a, "--known", "table", "--scene", SCENE, "--iterations", "1", "-o", o),
        None,
        "",
        slow=True,
    ),
    "correct<-corrections": Reader(
        "corrections",
        "",
        _parquet,
        lambda c, a, o: (
            "correct",
            c.path("pushes") / "initial.json",
            a,
            "--scene",
            SCENE,
            "--expand",
            c.path("feature"),
            "-o",
            o,
        ),
        "reward",
        ".json",
        slow=True,
    ),
    "reward-show<-irl": Reader(
        "irl", "irl/irl.json", json_mutations, lambda c, a, o: ("reward", "show", a / "REWARD.json"), None, slow=True
    ),
    "plan<-irl-weights": Reader(
        "irl",
        "irl/weights.safetensors",
        weight_mutations,
        _plan_irl_reward,
        "trajectories",
        slow=True,
    ),
    "plan<-irl-reward": Reader(
        "irl",
        "REWARD.json",
        json_mutations,
        _plan_irl_reward,
        "trajectories",
        slow=True,
    ),
}


INTACT = Mutation("intact", ACCEPT, lambda path: None)


def _run(
    reader_name: str, chain: Chain, scratch: Path, draw: Callable[[st.SearchStrategy[Mutation]], Mutation]
) -> None:
    """Copy the reader's artefact, damage the copy with a drawn mutation, run the command, judge the run."""
    reader = READERS[reader_name]
    source = chain.path(reader.artefact)
    workdir = Path(tempfile.mkdtemp(dir=scratch))
    artefact = workdir / source.name
    copy_artefact(source, artefact)
    for other in reader.beside:
        copy_artefact(chain.path(other), workdir / chain.path(other).name)
    damaged = artefact / reader.file if reader.file else artefact
    mutation = draw(reader.mutations(damaged))
    if reader.replaces and mutation.expect == REFUSE:
        mutation = Mutation(mutation.what, EITHER, mutation.apply)
    mutation.apply(damaged)
    output = artefact if reader.replaces else workdir / f"out{reader.suffix}"
    args = reader.command(chain, artefact, output)
    run_and_judge(
        args,
        mutation=mutation,
        artefact=artefact,
        workdir=workdir,
        output=output if reader.output is not None or reader.suffix == "" else None,
        output_kind=reader.output,
        inputs=[a for a in args if isinstance(a, Path) and a.exists() and a != output],
        test=reader_name,
        beside=tuple(output.with_suffix(suffix) for suffix in reader.pages),
        replaced=reader.replaces,
    )


@pytest.mark.parametrize(
    "reader_name", [pytest.param(n, marks=[pytest.mark.slow] if r.slow else []) for n, r in READERS.items()]
)
def test_an_intact_artefact_is_read(reader_name: str, chain: Chain, scratch: Path) -> None:
    """The harness itself: every reader takes the valid artefact (so a refusal of a damaged one is the damage's)."""
    _run(reader_name, chain, scratch, lambda strategy: INTACT)


def _property(name: str) -> Callable[..., None]:
    """The property of one reader, with a seed of its own (one seed for all would draw the same mutations)."""
    reader = READERS[name]

    @seed(SEED + zlib.crc32(name.encode()))
    @given(data=st.data())
    def test(chain: Chain, scratch: Path, data: st.DataObject) -> None:
        _run(name, chain, scratch, lambda strategy: data.draw(strategy, label="mutation"))

    test.__doc__ = f"{name}: a damaged artefact is read whole or refused by name; nothing else changes."
    return pytest.mark.slow(test) if reader.slow else test


for _name in READERS:
    globals()["test_" + re.sub(r"\W+", "_", _name.replace("<-", "_reads_").replace("->", "_replaces_"))] = _property(
        _name
    )
