"""Options several commands share, the parsing of CLI strings, and how parameters are spelled as flags.

Defaults come from the library's option dataclasses; only the spelling lives here.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ferlctl.errors import UsageError
from ferlctl.features.options import DEFAULT_CANDIDATES
from ferlctl.recordings.options import FieldSpec

if TYPE_CHECKING:
    from collections.abc import Sequence

#: Library parameter names whose flag is not ``--<name with dashes>``.
FLAG_OF = {"fmt": "--format", "count": "-n", "repeat": "--equivalence-repeat", "pairs_file": "--pairs"}


def flag(parameter: str) -> str:
    """How the CLI spells a library parameter."""
    return FLAG_OF.get(parameter, "--" + parameter.replace("_", "-"))


def render_value(value: object) -> str:
    """A parameter's value as a user would type it."""
    if isinstance(value, list | tuple):
        return ",".join(map(str, value))
    return str(value)


def render_message(text: str) -> str:
    """Library text with its `parameter` mentions spelled as flags."""
    return re.sub(r"`([a-z][a-z_]*)`", lambda m: flag(m.group(1)), text)


def parameters(arguments: dict[str, Any], *, exclude: tuple[str, ...] = ()) -> dict[str, Any]:
    """A command's options as the user gave them, for provenance (paths as text; inputs and output left out)."""
    skipped = {"output", *exclude}
    return {k: str(v) if isinstance(v, Path) else v for k, v in arguments.items() if k not in skipped}


def csv_list(text: str | None) -> list[str] | None:
    """``a,b,c`` as a list (None stays None)."""
    return [p.strip() for p in text.split(",") if p.strip()] if text else None


def parse_int_list(text: str | None, parameter: str) -> list[int] | None:
    """``3,5,8`` as integers."""
    if not text:
        return None
    try:
        return [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise UsageError("give comma-separated whole numbers", parameter=parameter, value=text) from None


def parse_floats(text: str | None, parameter: str) -> tuple[float, ...] | None:
    """``0.9,17.2,...`` as floats (None stays None)."""
    if text is None:
        return None
    try:
        return tuple(float(t) for t in text.split(","))
    except ValueError:
        raise UsageError("give comma-separated numbers", parameter=parameter, value=text) from None


#: Largest seed numpy and torch both take.
MAX_SEED = 2**32 - 1
#: The most members one run trains (the paper's ensembles have 10; each member is a network to train).
MAX_MEMBERS = 10_000


def seed_value(seed: int) -> int:
    """A ``seed`` option's callback: a seed numpy and torch both take, else a one-line usage error."""
    if not 0 <= seed <= MAX_SEED:
        raise UsageError(f"seeds run from 0 to {MAX_SEED}", parameter="seed", value=seed)
    return seed


def seed_option(text: str) -> Any:
    """A command's ``seed`` option, checked as it is parsed."""
    return typer.Option(metavar="SEED", callback=seed_value, help=text)


def parse_seeds(text: str) -> tuple[int, ...]:
    """``0``, ``0,3,5`` or ``0-9``."""
    seeds: list[int] = []
    try:
        for part in filter(None, (p.strip() for p in text.split(","))):
            lo, _, hi = part.partition("-")
            if hi and int(hi) < int(lo):
                raise UsageError(f"the range {part} runs backwards", parameter="seeds", value=text)
            if len(seeds) + (int(hi) - int(lo) + 1 if hi else 1) > MAX_MEMBERS:
                raise UsageError(f"at most {MAX_MEMBERS} seeds (members) in one run", parameter="seeds", value=text)
            seeds += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    except ValueError:
        raise UsageError("use 0, 0,3,5 or 0-9", parameter="seeds", value=text) from None
    if any(not 0 <= s <= MAX_SEED for s in seeds):
        raise UsageError(f"seeds run from 0 to {MAX_SEED}", parameter="seeds", value=text)
    if not seeds or len(set(seeds)) != len(seeds):
        raise UsageError("give distinct seeds", parameter="seeds", value=text)
    return tuple(seeds)


def parse_fields(text: str | None) -> list[FieldSpec] | None:
    """``joint1=j2s7s300_joint_1,joint2,...`` (a bare field keeps its own name)."""
    if text is None:
        return None
    specs = []
    for item in filter(None, (part.strip() for part in text.split(","))):
        source, _, name = item.partition("=")
        specs.append(FieldSpec(source.strip(), (name or source).strip()))
    if not specs:
        raise UsageError("no field names given", parameter="fields", value=text)
    return specs


def parse_subspace(text: str) -> list[str]:
    """``positions`` or ``positions+ee_rotation``: the column groups of one subspace."""
    groups = [g.strip() for g in text.split("+") if g.strip()]
    if not groups:
        raise UsageError("empty subspace", parameter="subspace", value=text)
    return groups


#: In a candidate list, the default candidates.
DEFAULT_WORD = "default"


def parse_candidates(text: str) -> tuple[tuple[str, ...], ...]:
    """Comma-separated subspaces, e.g. ``positions,ee_rotation,positions+ee_rotation``; ``default`` stands for
    the default candidates, so ``default,ee_distances`` adds one to them."""
    if not text:
        return DEFAULT_CANDIDATES
    parsed: list[tuple[str, ...]] = []
    for item in text.split(","):
        parsed += DEFAULT_CANDIDATES if item.strip() == DEFAULT_WORD else [tuple(parse_subspace(item))]
    return tuple(dict.fromkeys(parsed))


RobotOption = Annotated[
    str | None, typer.Option("--robot", metavar="NAME", help="Embedded robot (default j2s7s300, the Kinova JACO2).")
]
UrdfOption = Annotated[Path | None, typer.Option("--urdf", metavar="FILE", help="URDF file of another robot.")]
BaseOption = Annotated[str | None, typer.Option("--base", metavar="LINK", help="Root link of the chain (with --ee).")]
EeOption = Annotated[
    str | None, typer.Option("--ee", metavar="LINK", help="End-effector link (default: the last movable frame).")
]
SceneOption = Annotated[
    Path | None, typer.Option("--scene", metavar="FILE", help="Scene YAML with named objects (xyz, metres).")
]
OutputFile = Annotated[Path, typer.Option("-o", "--output", metavar="FILE", help="File to write.")]
TracesOption = Annotated[int | None, typer.Option("--traces", metavar="K", help="Sample K traces per seed.")]
TraceIdsOption = Annotated[
    str | None, typer.Option("--trace-ids", metavar="IDS", help="Comma-separated trace ids to train on.")
]
SeedsOption = Annotated[
    str, typer.Option("--seeds", metavar="SEEDS", help="Seed(s): 0, 0,3,5 or 0-9; several train as one ensemble.")
]
ThreadsOption = Annotated[
    int | None,
    typer.Option("--threads", metavar="N", help="torch threads (default 1; given without --jobs: one process)."),
]
JobsOption = Annotated[
    int | None,
    typer.Option(
        "--jobs", metavar="N", help="Worker processes for an ensemble's members (default: one per core for 4+ seeds)."
    ),
]
ForceOption = Annotated[
    bool, typer.Option("--force", help="Replace an existing ferlctl artefact of another kind at the output.")
]


def claim(output: Path, kind: str, inputs: Sequence[Path | None], *, force: bool = False) -> None:
    """Refuse an output that would destroy an input or the user's files; say what it replaces.

    Commands call it before importing torch (about 2 s), so a missing input or a refused output answers at once.
    """
    from ferlctl.cli import display
    from ferlctl.outputs import claim_output

    replaced = claim_output(output, kind, [p for p in inputs if p is not None], force=force)
    if replaced:
        display.on_success(f"replaced the existing {replaced}")


def typed_ground_truth(name: str | None) -> str | None:
    """A ground truth the person typed: ``module:function`` may then be imported (one a file names may not)."""
    if name is not None:
        from ferlctl.groundtruth import admit_typed

        admit_typed(name)
    return name
