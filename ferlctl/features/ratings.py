"""Start/end ratings of feature traces on the paper's 0-10 scale: a ratings CSV, and a simulated rater.

The protocol asks the person to rate where each trace starts and ends (0: the feature is absent,
10: as strong as it gets); learning takes rating / 10 as the trace's start and end labels. A
ratings CSV is ``trace,start_rating,end_rating`` (trace ids of the states artefact; a blank rating
leaves that end unlabelled), so a lab can write one by hand after recording. ``ferlctl rate``
writes the same file from a ground truth (the simulated rater of the batch study), with a first
comment line ``# ferlctl.ratings {...}`` holding its provenance; readers skip ``#`` lines.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.artefacts import atomic_path
from ferlctl.errors import ArtefactError
from ferlctl.groundtruth import evaluate_gt
from ferlctl.inputs import read_user_text

if TYPE_CHECKING:
    from pathlib import Path

    from ferlctl.kinematics.states import States

#: The paper's rating scale: 0..10, label = rating / 10.
SCALE = 10
RATINGS_KIND = "ferlctl.ratings"
MARK = f"# {RATINGS_KIND} "
COLUMNS = ("trace", "start_rating", "end_rating")


@dataclass(frozen=True)
class Rating:
    """One trace's ratings (None: not rated)."""

    trace: int
    start: float | None
    end: float | None

    @property
    def labels(self) -> tuple[float | None, float | None]:
        """The ratings as learning labels in [0, 1]."""
        return (None if self.start is None else self.start / SCALE, None if self.end is None else self.end / SCALE)


def simulated_ratings(states: States, gt: str) -> list[Rating]:
    """A rater who reads the ground truth at each trace's first and last state, normalised by its maximum
    over all the states, and rounds it to the 0-10 scale."""
    values = evaluate_gt(gt, torch.as_tensor(states.x), states.layout).double().numpy()
    order = np.lexsort((states.step, states.trace))
    ids, firsts = np.unique(states.trace[order], return_index=True)
    lasts = np.append(firsts[1:], len(order)) - 1
    ratings = np.clip(np.rint(values[order] * SCALE), 0, SCALE)
    return [Rating(int(t), float(ratings[i]), float(ratings[j])) for t, i, j in zip(ids, firsts, lasts, strict=True)]


def write_ratings(path: Path, ratings: list[Rating], provenance: dict[str, Any]) -> None:
    """The ratings CSV, atomically, its provenance on the first (comment) line."""

    def cell(value: float | None) -> str:
        return "" if value is None else f"{value + 0.0:g}"  # + 0.0: a rounded -0.0 is written 0

    with atomic_path(path) as tmp, tmp.open("w", newline="") as handle:
        handle.write(MARK + json.dumps({"scale": SCALE, "provenance": provenance}, sort_keys=True) + "\n")
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(COLUMNS)
        writer.writerows([r.trace, cell(r.start), cell(r.end)] for r in ratings)


def read_ratings(path: Path) -> list[Rating]:
    """Ratings from a CSV (``#`` lines skipped); one-line errors name the file and line."""
    text = read_user_text(path, "ratings file", error=ArtefactError)  # bounded, UTF-8, never a device or FIFO
    lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1) if not line.lstrip().startswith("#")]
    reader = csv.reader(io.StringIO("\n".join(line for _, line in lines)))
    try:  # a quoted cell may span lines: each row is numbered by the file line it ends on
        rows = [(lines[reader.line_num - 1][0], row) for row in reader]
    except csv.Error as err:
        msg = f"{path}:{lines[reader.line_num - 1][0]}: not a valid CSV row ({err})"
        raise ArtefactError(msg) from None
    if not rows or tuple(c.strip() for c in rows[0][1]) != COLUMNS:
        msg = f"{path}: a ratings CSV starts with the header {','.join(COLUMNS)}"
        raise ArtefactError(msg)
    ratings: list[Rating] = []
    seen: set[int] = set()
    for line, row in rows[1:]:
        if not any(c.strip() for c in row):
            continue
        where = f"{path}:{line}"
        if len(row) != len(COLUMNS):
            msg = f"{where}: expected {len(COLUMNS)} values ({','.join(COLUMNS)}), found {len(row)}"
            raise ArtefactError(msg)
        try:
            trace = int(row[0])
        except ValueError:
            msg = f"{where}: trace {row[0]!r} is not a whole number"
            raise ArtefactError(msg) from None
        if trace in seen:
            msg = f"{where}: trace {trace} is rated twice"
            raise ArtefactError(msg)
        seen.add(trace)
        ratings.append(Rating(trace, _rating(row[1], "start_rating", where), _rating(row[2], "end_rating", where)))
    return ratings


def _rating(text: str, what: str, where: str) -> float | None:
    if not text.strip():
        return None
    try:
        value = float(text)
    except ValueError:
        msg = f"{where}: {what} {text.strip()!r} is not a number"
        raise ArtefactError(msg) from None
    if not 0.0 <= value <= SCALE:
        msg = f"{where}: {what} {value:g} is outside the 0-{SCALE} scale"
        raise ArtefactError(msg)
    return value
