"""Claiming an output: never what the run reads (directly or through another file), never the user's files.

A command claims its output before it computes: everything it reads is collected, the inputs it was
given and what they name (a reward's feature and IRL folders, an ensemble's members, the states,
traces, starts and pairs in provenance), all as real paths, and the output may not be, hold or lie
inside any of them. An existing output is replaced only when ferlctl wrote it and it holds no file
ferlctl did not write; another kind of artefact needs ``force``. The decision is taken under the
folder's lock and taken again when the new output moves in (:mod:`ferlctl.artefacts`), so two runs
of different kinds racing for one path never both succeed with one output lost.
"""

from __future__ import annotations

import fnmatch
import json
import os
import re
import stat
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ferlctl import runtime
from ferlctl.errors import ArtefactError

#: This process's claims: real output path -> (kind, force), checked again when the output moves in.
_claims: dict[Path, tuple[str, bool]] = {}
#: The files ferlctl writes in each kind of folder artefact (patterns on relative paths): any other file
#: there is the user's, and the folder is then not replaced.
OWN_FILES: dict[str, tuple[str, ...]] = {
    "ferlctl.feature": ("feature.json", "weights.safetensors"),
    "ferlctl.ensemble": ("seed-*/feature.json", "seed-*/weights.safetensors"),
    "ferlctl.report": ("report.json", "report.html"),
    "ferlctl.reward-report": ("report.json", "report.html"),
    "ferlctl.corrections-report": ("report.json", "report.html"),
    "ferlctl.reward": ("REWARD.json", "irl/irl.json", "irl/weights.safetensors", "seed-*/REWARD.json", "seed-*/irl/*"),
    "ferlctl.corrections": ("corrections.json", "initial.json", "truth.json", "correction-*"),
}
#: The JSON documents a folder artefact is described by (the first one found names its kind).
_DOCUMENTS = ("feature.json", "report.json", "corrections.json", "REWARD.json", "irl.json")


def claim_key(target: Path) -> Path:
    """How an output is known among claims: its folder's real path and its own name."""
    return Path(os.path.realpath(Path(target).parent)) / Path(target).name


def special_kind(mode: int) -> str:
    """What a non-regular file is, in a phrase."""
    kinds = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))
    return next((name for test, name in (*kinds, (stat.S_ISSOCK, "a socket")) if test(mode)), "a special file")


def _mode(path: Path) -> int | None:
    """``stat`` mode of ``path`` (links followed), None when nothing is there; other refusals are one line."""
    try:
        return os.stat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as err:
        msg = f"{path}: {err.strerror or err}"
        raise ArtefactError(msg) from None


def regular_files(folder: Path) -> list[Path]:
    """Every file below ``folder`` (links followed), sorted; a FIFO, socket, device or broken link is an error
    naming it, found with ``stat`` alone (opening a FIFO would block)."""
    files: list[Path] = []
    for entry in sorted(folder.rglob("*")):
        mode = _mode(entry)
        if mode is not None and stat.S_ISREG(mode):
            files.append(entry)
        elif mode is None or not stat.S_ISDIR(mode):
            what = "a broken link" if mode is None else special_kind(mode)
            msg = f"{entry}: {what} inside the input {folder}, not a regular file; remove it"
            raise ArtefactError(msg)
    return files


def artefact_kind(path: Path) -> str | None:
    """What ferlctl artefact ``path`` is (its schema or stage), or None when ferlctl did not write it.

    Only regular files and folders are opened (a FIFO or a device would block or never end)."""
    mode = _mode(path)
    try:
        if mode is not None and stat.S_ISDIR(mode):
            return _directory_kind(path)
        if mode is None or not stat.S_ISREG(mode):
            return None
        if path.suffix == ".json":
            schema = json.loads(path.read_text()).get("schema")
            return str(schema) if isinstance(schema, str) and schema.startswith("ferlctl.") else None
        if path.suffix == ".html":  # a page that states its kind in its head
            found = re.search(rb'<meta name="ferlctl-artefact" content="(ferlctl\.[a-z.-]+)"', path.read_bytes()[:4096])
            return found.group(1).decode() if found else None
        if path.suffix == ".csv":  # a ratings CSV names its kind on its first (comment) line
            with path.open() as handle:
                first = handle.readline()
            return first[2:].split()[0] if first.startswith("# ferlctl.") else None
        if path.suffix == ".parquet":
            stage = _provenance(path).get("stage")
            return f"ferlctl.{stage}" if stage else None
        with path.open("rb") as handle:
            return "ferlctl.recording" if b"ferlctl_version" in handle.read(1 << 16) else None
    except (OSError, ValueError, AttributeError, RecursionError, pa.ArrowException):
        return None


def _directory_kind(path: Path) -> str | None:
    if (path / "metadata.yaml").is_file():  # a rosbag2 recording ferlctl simulated
        text = (path / "metadata.yaml").read_text()
        return "ferlctl.recording" if "ferlctl_version" in text else None
    for name in _DOCUMENTS[:4]:
        if (path / name).is_file():
            schema = json.loads((path / name).read_text()).get("schema")
            return str(schema) if isinstance(schema, str) and schema.startswith("ferlctl.") else None
    entries = list(path.iterdir())
    if entries and all(e.name.startswith("seed-") and (e / "feature.json").is_file() for e in entries):
        return "ferlctl.ensemble"
    if entries and all(e.name.startswith("seed-") and (e / "REWARD.json").is_file() for e in entries):
        return _directory_kind(entries[0])  # one reward per seed: the kind of its members
    return "ferlctl.empty" if not entries else None


def foreign_files(folder: Path, kind: str) -> list[str]:
    """Files below a folder artefact of ``kind`` that ferlctl does not write there (relative paths)."""
    patterns = OWN_FILES.get(kind)
    if patterns is None or not folder.is_dir() or folder.is_symlink():
        return []
    found = (p.relative_to(folder).as_posix() for p in sorted(folder.rglob("*")) if not p.is_dir())
    return [name for name in found if not any(fnmatch.fnmatchcase(name, pattern) for pattern in patterns)]


def _provenance(path: Path) -> dict[str, object]:
    """The provenance record a Parquet artefact's footer holds ({} when none)."""
    metadata = pq.read_schema(path).metadata or {}
    record = json.loads(metadata.get(b"ferlctl.provenance", b"{}"))
    return record if isinstance(record, dict) else {}


def _named(path: Path) -> list[Path]:
    """The paths an artefact names as what it was made from or reads: its provenance inputs, a reward's
    term folders, an ensemble's members (relative paths tried against the artefact's folder and the
    working directory)."""
    mode = _mode(path)
    documents: list[Path] = []
    if mode is not None and stat.S_ISDIR(mode):
        documents = [path / n for n in _DOCUMENTS if (path / n).is_file()]
        documents += sorted(p for n in ("feature.json", "REWARD.json") for p in path.glob(f"seed-*/{n}"))
    elif mode is not None and stat.S_ISREG(mode) and path.suffix in (".json", ".parquet"):
        documents = [path]
    named: list[tuple[Path, str]] = []
    for document in documents:
        try:
            record = _provenance(document) if document.suffix == ".parquet" else json.loads(document.read_text())
        except (OSError, ValueError, RecursionError, pa.ArrowException):
            continue  # unreadable here: the command's own reader says so in its words
        if not isinstance(record, dict):
            continue
        origin = record.get("provenance", {}) if document.suffix == ".json" else record
        lists = [record.get("terms"), origin.get("inputs") if isinstance(origin, dict) else None]
        items = [i for entries in lists if isinstance(entries, list) for i in entries if isinstance(i, dict)]
        named += [(document.parent, i["path"]) for i in items if isinstance(i.get("path"), str)]
    candidates = [base / text for base, text in named] + [Path(text) for _, text in named]
    return [p for p in candidates if _mode(p) is not None]


def read_closure(inputs: list[Path]) -> list[tuple[Path, Path]]:
    """(as named, real path) of every input and of everything the inputs name, transitively, each once.

    A direct input must be a regular file or a folder (whose files are regular): a FIFO or a device is an
    error naming it."""
    seen: dict[Path, Path] = {}
    pending = list(inputs)
    direct = len(pending)
    while pending:
        source = pending.pop(0)
        mode = _mode(source)
        if direct > 0:
            direct -= 1
            if mode is not None and stat.S_ISDIR(mode):
                regular_files(source)
            elif mode is not None and not stat.S_ISREG(mode):
                msg = f"{source}: {special_kind(mode)}, not a regular file; inputs are files or folders"
                raise ArtefactError(msg)
        real = Path(os.path.realpath(source))
        if real in seen.values():
            continue
        seen[source] = real
        pending += _named(source)
    return list(seen.items())


def _overlaps(output: Path, source: Path) -> bool:
    return output == source or source in output.parents or output in source.parents


def replaceable(output: Path, kind: str, force: bool) -> str | None:
    """Whether a ``kind`` artefact may be written at ``output`` now: what it replaces (None: nothing).

    Refused: a stream or device; an existing path ferlctl did not write; a folder artefact holding files
    ferlctl did not write; another kind of ferlctl artefact unless ``force``."""
    mode = _mode(output)
    if mode is None and not os.path.lexists(output):
        return None
    if mode is None or not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        what = "a broken link" if mode is None else special_kind(mode)
        msg = f"{output}: {what}, not a file or folder an artefact can replace; give a file name"
        raise ArtefactError(msg)
    found = artefact_kind(output)
    what = "folder" if stat.S_ISDIR(mode) else "file"
    if found is None:
        msg = f"{output}: an existing {what} that ferlctl did not write; refusing to replace it"
        raise ArtefactError(msg)
    if found == "ferlctl.empty":
        return None
    foreign = foreign_files(output, found)
    if foreign:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        msg = f"{output}: also holds files ferlctl did not write ({shown}); move them out to replace it"
        raise ArtefactError(msg)
    if found != kind and not force:
        held, wanted = found.removeprefix("ferlctl."), kind.removeprefix("ferlctl.")
        msg = f"{output}: holds a {held}, not a {wanted}; replacing it needs `force`"
        raise ArtefactError(msg)
    return f"{found.removeprefix('ferlctl.')} {output}"


def claim_output(output: Path, kind: str, inputs: list[Path], *, force: bool = False) -> str | None:
    """Check that ``output`` may be written as a ``kind`` artefact; returns what it will replace, if anything.

    Refused: an output that is, holds or lies inside anything the run reads (real paths, indirect inputs
    included); a stream; an existing path ferlctl did not write; another kind of ferlctl artefact unless
    ``force``; a parent that is a file or not writable. Leftovers of killed runs are restored or cleared.
    """
    output = Path(output)
    real = Path(os.path.realpath(output))
    if any(
        p.parts[1:2] in (("dev",), ("proc",)) and _mode(output) is not None
        for p in (Path(os.path.abspath(output)), real)
    ):
        msg = f"{output}: a stream or device, not a file an artefact can be written to; give a file name"
        raise ArtefactError(msg)
    for source, real_source in read_closure(inputs):
        if _overlaps(real, real_source) or _overlaps(claim_key(output), real_source):
            msg = f"{output}: is, holds or lies inside the input {source}; choose another output"
            raise ArtefactError(msg, parameter="output", value=str(output))
    parent = claim_key(output).parent
    while _mode(parent) is None and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        msg = f"{output}: cannot be created, {parent} is a file"
        raise ArtefactError(msg)
    if not os.access(parent, os.W_OK | os.X_OK):
        msg = f"{output}: cannot write in {parent} (permission denied)"
        raise ArtefactError(msg)
    with runtime.folder_lock(parent):
        runtime.clear_leftovers(output)
        replaced = replaceable(output, kind, force)
        _claims[claim_key(output)] = (kind, force)
    return replaced


def claimed(target: Path) -> tuple[str, bool] | None:
    """This process's claim on ``target`` (kind, force), if it made one."""
    return _claims.get(claim_key(target))
