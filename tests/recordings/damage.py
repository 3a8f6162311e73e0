"""Fault injection: damage real recordings and judge what ``ingest`` makes of them.

Used by ``test_damage.py`` (a fixed seeded sample) and, as ``python -m tests.recordings.damage``,
by ``make fuzz`` (a longer sweep). Every run must end in a result or a FerlError; a result must
either equal the undamaged traces or state its losses in notes and in ``dataset["salvage"]``,
and every trace it keeps must be an undamaged one.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ferlctl.errors import FerlError
from ferlctl.recordings import IngestOptions, ingest
from ferlctl.recordings.writers import Session, write_mcap, write_ros1, write_rosbag2
from tests.recordings.helpers import NAMES

if TYPE_CHECKING:
    from ferlctl.recordings.ingest_stage import IngestResult

#: Container variants: how to write one, and whether it checksums its data (flips are detectable).
Writer = Callable[[Path, Session, bool], Path]
CONTAINERS: dict[str, tuple[Writer, bool]] = {
    "ros1": (lambda d, s, a: _ros1(d, s, a, "none"), False),
    "ros1-bz2": (lambda d, s, a: _ros1(d, s, a, "bz2"), True),
    "ros1-lz4": (lambda d, s, a: _ros1(d, s, a, "lz4"), False),
    "ros2-sqlite3": (lambda d, s, a: _rosbag2(d, s, a, "sqlite3"), False),
    "ros2-mcap": (lambda d, s, a: _rosbag2(d, s, a, "mcap"), False),
    "mcap-none-4k": (lambda d, s, a: _mcap(d, s, a, "none", 4096), True),
    "mcap-lz4-4k": (lambda d, s, a: _mcap(d, s, a, "lz4", 4096), True),
    "mcap-zstd-4k": (lambda d, s, a: _mcap(d, s, a, "zstd", 4096), True),
    "mcap-zstd-1chunk": (lambda d, s, a: _mcap(d, s, a, "zstd", 1 << 20), True),
    "mcap-none-1chunk": (lambda d, s, a: _mcap(d, s, a, "none", 1 << 20), True),
}
MODES = ("annotations", "segments", "whole")
DAMAGES = ("truncate", "flip", "zero")


def _ros1(folder: Path, session: Session, annotations: bool, compression: str) -> Path:
    write_ros1(folder / "r.bag", session, annotations=annotations, compression=compression, chunk_size=8192)
    return folder / "r.bag"


def _rosbag2(folder: Path, session: Session, annotations: bool, storage: str) -> Path:
    write_rosbag2(folder / "r2", session, annotations=annotations, storage=storage)
    return folder / "r2"


def _mcap(folder: Path, session: Session, annotations: bool, compression: str, chunk_size: int) -> Path:
    write_mcap(folder / "r.mcap", session, annotations=annotations, compression=compression, chunk_size=chunk_size)
    return folder / "r.mcap"


def session(traces: int = 8) -> Session:
    """Traces long enough to span several chunks, with labels and holds."""
    rng = np.random.default_rng(11)
    paths = [np.cumsum(rng.normal(0, 0.05, (int(rng.integers(25, 45)), 7)), axis=0) for _ in range(traces)]
    return Session(paths, NAMES, hold=3, start_labels=[1.0] * traces, end_labels=[0.0] * traces)


def storage_file(recording: Path) -> Path:
    """The file that holds the messages: the recording itself, or a rosbag2 folder's storage."""
    if recording.is_dir():
        return next(p for p in sorted(recording.iterdir()) if p.suffix in {".mcap", ".db3"})
    return recording


def damage(recording: Path, kind: str, rng: np.random.Generator) -> str:
    """Damage the storage of ``recording`` in place; returns what was done."""
    target = storage_file(recording)
    data = bytearray(target.read_bytes())
    at = int(rng.integers(0, len(data)))
    if kind == "truncate":
        del data[at:]
    elif kind == "flip":
        data[at] ^= 1 << int(rng.integers(0, 8))
    else:
        at -= at % 512  # sector-aligned, as a failing disk zeroes
        data[at : at + 4096] = bytes(len(data[at : at + 4096]))
    target.write_bytes(bytes(data))
    return f"{kind}@{at}"


def segments_csv(folder: Path, sess: Session) -> Path:
    """The segments file of ``sess``: one row per trace, bounds as the annotations give them."""
    _times, _, events = sess.timeline()
    starts = [t for t, e in events if "trace_start" in e]
    ends = [t for t, e in events if "trace_end" in e]
    path = folder / "segments.csv"
    rows = "".join(f"{k},{s},{e}\n" for k, (s, e) in enumerate(zip(starts, ends, strict=True)))
    path.write_text("trace,start_ns,end_ns\n" + rows)
    return path


def options_for(mode: str, folder: Path, sess: Session, *, salvage: bool) -> IngestOptions:
    """Ingest options of one mode: annotations (default), a segments CSV, or the whole recording."""
    if mode == "segments":
        return IngestOptions(segments=segments_csv(folder, sess), salvage=salvage)
    if mode == "whole":
        return IngestOptions(salvage=salvage, trim=0.0)
    return IngestOptions(salvage=salvage)


@dataclass
class Verdict:
    """One run: its outcome class and, for a failure, why."""

    outcome: str  # intact, salvaged, refused, undetectable, or BUG
    detail: str = ""


def traces_of(result: IngestResult) -> dict[int, np.ndarray]:
    """Joint rows per source trace of a result."""
    table = result.table.to_pandas()
    rows = {k: g[NAMES].to_numpy() for k, g in table.groupby("trace", sort=True)}
    return {int(t["source_trace"]): rows[t["trace"]] for t in result.traces}


def _contiguous_part(part: np.ndarray, whole: np.ndarray) -> bool:
    for start in np.flatnonzero((whole == part[0]).all(axis=1)).tolist():
        if np.array_equal(whole[start : start + len(part)], part):
            return True
    return False


def judge(baseline: dict[int, np.ndarray], run: Callable[[], IngestResult], *, checked: bool, mode: str) -> Verdict:
    """Run one damaged ingest and classify it; anything not a FerlError is a bug."""
    try:
        result = run()
    except FerlError as err:
        if "\n" in err.message:
            return Verdict("BUG", f"multi-line error: {err.message!r}")
        return Verdict("refused", err.message)
    except Exception:
        return Verdict("BUG", traceback.format_exc(limit=-3))
    got = traces_of(result)
    if got.keys() == baseline.keys() and all(np.array_equal(got[k], baseline[k]) for k in got):
        return Verdict("intact")
    lost = "salvage" in result.dataset and bool(result.notes)
    if mode == "whole":
        faithful = all(_contiguous_part(g, baseline[0]) for g in got.values())
    else:
        faithful = all(k in baseline and np.array_equal(g, baseline[k]) for k, g in got.items())
    if lost and faithful:
        return Verdict("salvaged", "; ".join(result.notes))
    if not checked and not lost:
        return Verdict("undetectable", "changed values in a container without checksums")
    return Verdict("BUG", f"traces differ (notes: {result.notes}, salvage: {result.dataset.get('salvage')})")


def sweep(
    root: Path, containers: list[str], runs: int, seed: int, report: Callable[[str], None] = print
) -> Counter[str]:
    """``runs`` damaged ingests per container, cycling damage kinds, modes and salvage."""
    sess = session()
    tally: Counter[str] = Counter()
    rng = np.random.default_rng(seed)
    for name in containers:
        write, checked = CONTAINERS[name]
        cleans, baselines = {}, {}
        for mode in MODES:
            folder = root / name / mode
            folder.mkdir(parents=True)
            cleans[mode] = write(folder, sess, mode != "whole")
            baselines[mode] = traces_of(ingest([cleans[mode]], options_for(mode, folder, sess, salvage=False)))
        for i in range(runs):
            kind, mode, salvage = DAMAGES[i % 3], MODES[(i // 3) % 3], bool((i // 9) % 2)
            work = root / name / f"run{i}"
            work.mkdir()
            clean = cleans[mode]
            victim = work / clean.name
            (shutil.copytree if clean.is_dir() else shutil.copyfile)(clean, victim)
            what = damage(victim, kind, rng)
            options = options_for(mode, work, sess, salvage=salvage)
            verdict = judge(baselines[mode], partial(ingest, [victim], options), checked=checked, mode=mode)
            tally[f"{name} {verdict.outcome}"] += 1
            tally[verdict.outcome] += 1
            if verdict.outcome == "BUG":
                report(f"BUG {name} {what} mode={mode} salvage={salvage}: {verdict.detail}")
            shutil.rmtree(work)
    return tally


def main() -> None:
    """The ``make fuzz`` sweep: many damaged copies of every container kind."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=180, help="damaged ingests per container")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--containers", default=",".join(CONTAINERS))
    parser.add_argument("--workdir", type=Path, default=Path("build/fuzz"))
    args = parser.parse_args()
    shutil.rmtree(args.workdir, ignore_errors=True)
    tally = sweep(args.workdir, args.containers.split(","), args.runs, args.seed)
    for key, count in sorted(tally.items()):
        print(f"{key}: {count}")
    sys.exit(1 if tally["BUG"] else 0)


if __name__ == "__main__":
    main()
