"""Cutting one recording into traces (whole file, annotation events, or a segments CSV) and trimming."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ferlctl.errors import RecordingError
from ferlctl.inputs import read_user_text
from ferlctl.recordings.recording import EARLIEST, LATEST
from ferlctl.scene import Objects, parse_objects
from ferlctl.vocabulary import Order

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from ferlctl.recordings.recording import Loss


@dataclass
class Segment:
    """Samples ``start:stop`` of a recording form trace ``source_trace``; labels and objects optional."""

    source_trace: int
    start: int
    stop: int
    start_label: float | None = None
    end_label: float | None = None
    objects: Objects = field(default_factory=dict)
    order: Order | None = None


#: The most traces one recording may hold, by annotations or a segments CSV (a teaching session has tens; 10^5
#: tiny traces ingest in about 30 s and under 1 GB, and every later stage keeps a record per trace).
MAX_SEGMENTS = 100_000


def _label(value: object, what: str, where: str) -> float | None:
    if value in (None, ""):
        return None
    try:
        label = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        msg = f"{where}: {what} {value!r} is not a number"
        raise RecordingError(msg) from None
    if not 0.0 <= label <= 1.0:
        msg = f"{where}: {what} {label} is outside [0, 1]"
        raise RecordingError(msg)
    return label


def _order(value: object, where: str) -> Order | None:
    if value is None:
        return None
    if value in set(Order):
        return Order(str(value))
    msg = f"{where}: annotation order {value!r} is neither increasing nor decreasing"
    raise RecordingError(msg)


def _select(times: np.ndarray, start_ns: int, end_ns: int, trace: int, where: str) -> tuple[int, int]:
    """Indices of the samples with start_ns <= t <= end_ns (inclusive bounds)."""
    if end_ns < start_ns:
        msg = f"{where}: trace {trace} ends ({end_ns}) before it starts ({start_ns})"
        raise RecordingError(msg)
    lo = int(np.searchsorted(times, start_ns, side="left"))
    hi = int(np.searchsorted(times, end_ns, side="right"))
    if hi <= lo:
        msg = f"{where}: trace {trace} [{start_ns}, {end_ns}] ns holds no joint samples"
        raise RecordingError(msg)
    return lo, hi


def _damaged(losses: Sequence[Loss], start_ns: int, end_ns: int) -> bool:
    return any(loss.overlaps(start_ns, end_ns) for loss in losses)


def whole_recording(times: np.ndarray, losses: Sequence[Loss] = ()) -> list[Segment]:
    """The whole recording as one trace; after damage, its longest stretch that no loss interrupts."""
    if not losses or not len(times):
        return [Segment(0, 0, len(times))]
    gap = np.zeros(len(times) + 1, dtype=bool)  # gap[i]: a loss may lie between samples i - 1 and i
    for loss in losses:
        lo = int(np.searchsorted(times, loss.after_ns, side="left"))
        hi = int(np.searchsorted(times, loss.before_ns, side="right"))
        gap[max(lo, 1) : min(hi, len(times) - 1) + 1] = True
    cuts = np.concatenate([[0], np.flatnonzero(gap[1:-1]) + 1, [len(times)]])
    longest = int(np.argmax(np.diff(cuts)))
    return [Segment(0, int(cuts[longest]), int(cuts[longest + 1]))]


def from_annotations(
    events: list[tuple[int, str]], times: np.ndarray, where: str, losses: Sequence[Loss] = ()
) -> tuple[list[Segment], list[int]]:
    """Traces from ``{"event": "trace_start"|"trace_end", "trace": k}`` JSON events (log time, text).

    After damage (``losses``), traces that a loss may have touched (an event lost, samples lost)
    are dropped and listed.
    """
    starts: dict[int, tuple[int, dict[str, object]]] = {}
    ends: dict[int, tuple[int, dict[str, object]]] = {}
    for stamp, text in events:
        try:
            event = json.loads(text)
        except json.JSONDecodeError:
            msg = f"{where}: annotation at {stamp} ns is not JSON: {text[:60]!r}"
            raise RecordingError(msg) from None
        if not isinstance(event, dict) or event.get("event") not in {"trace_start", "trace_end"}:
            continue  # other annotations (comments, markers) are not ours
        if not isinstance(event.get("trace"), int):
            msg = f"{where}: annotation at {stamp} ns lacks an integer 'trace'"
            raise RecordingError(msg)
        book = starts if event["event"] == "trace_start" else ends
        if event["trace"] in book:
            msg = f"{where}: trace {event['trace']} has two {event['event']} events"
            raise RecordingError(msg)
        book[event["trace"]] = (stamp, event)
        if len(book) > MAX_SEGMENTS:
            msg = f"{where}: more than {MAX_SEGMENTS:,} traces in its annotations, more than one recording may hold"
            raise RecordingError(msg)
    spans = {k: (starts[k][0] if k in starts else EARLIEST, ends[k][0] if k in ends else LATEST) for k in starts | ends}
    dropped = sorted(k for k, (t0, t1) in spans.items() if _damaged(losses, t0, t1))
    for k in dropped:
        starts.pop(k, None)
        ends.pop(k, None)
    for trace in sorted(set(starts) ^ set(ends)):
        have, lack = ("start", "end") if trace in starts else ("end", "start")
        msg = (
            f"{where}: trace {trace} has a {have} without an {lack}"
            if lack == "end"
            else (f"{where}: trace {trace} has an {have} without a {lack}")
        )
        raise RecordingError(msg)
    if not starts and not dropped:
        msg = f"{where}: the annotations hold no complete trace_start/trace_end pair"
        raise RecordingError(msg)
    segments = []
    for trace in sorted(starts, key=lambda k: starts[k][0]):
        (t0, start), (t1, end) = starts[trace], ends[trace]
        lo, hi = _select(times, t0, t1, trace, where)
        raw_objects = start.get("objects") or end.get("objects")
        objects = parse_objects(raw_objects, f"{where} trace {trace}") if raw_objects else {}
        segments.append(
            Segment(
                trace,
                lo,
                hi,
                _label(start.get("start_label", end.get("start_label")), "start_label", where),
                _label(end.get("end_label", start.get("end_label")), "end_label", where),
                objects,
                order=_order(start.get("order"), where),
            )
        )
    return segments, dropped


def from_csv(path: Path, times: np.ndarray, losses: Sequence[Loss] = ()) -> tuple[list[Segment], list[int]]:
    """Traces from ``trace,start_ns,end_ns[,start_label,end_label][,<obj>_x,<obj>_y,<obj>_z...]``.

    After damage (``losses``), rows whose span a loss may have touched are dropped and listed.
    """
    text = read_user_text(path, "segments file", error=RecordingError)  # bounded, UTF-8, never a device
    rows = list(csv.DictReader(io.StringIO(text, newline="")))
    if len(rows) > MAX_SEGMENTS:
        msg = f"{path}: {len(rows):,} segments, more than one recording's traces can be ({MAX_SEGMENTS:,} at most)"
        raise RecordingError(msg)
    if not rows or not {"trace", "start_ns", "end_ns"} <= set(rows[0]):
        msg = f"{path}: a segments CSV needs the columns trace,start_ns,end_ns"
        raise RecordingError(msg)
    object_names = sorted({c[:-2] for c in rows[0] if c.endswith(("_x", "_y", "_z"))})
    segments = []
    dropped = []
    seen: set[int] = set()
    for line, row in enumerate(rows, start=2):
        where = f"{path}:{line}"
        try:
            trace, start_ns, end_ns = int(row["trace"]), int(row["start_ns"]), int(row["end_ns"])
        except (TypeError, ValueError):
            msg = f"{where}: trace, start_ns and end_ns must be integers"
            raise RecordingError(msg) from None
        if trace in seen:
            msg = f"{where}: trace {trace} is listed twice"
            raise RecordingError(msg)
        seen.add(trace)
        if _damaged(losses, start_ns, end_ns):
            dropped.append(trace)
            continue
        lo, hi = _select(times, start_ns, end_ns, trace, where)
        objects = parse_objects(
            {n: [row[f"{n}_x"], row[f"{n}_y"], row[f"{n}_z"]] for n in object_names if row.get(f"{n}_x")},
            where,
        )
        segments.append(
            Segment(
                trace,
                lo,
                hi,
                _label(row.get("start_label"), "start_label", where),
                _label(row.get("end_label"), "end_label", where),
                objects,
            )
        )
    return segments, dropped


def trim_stationary(positions: np.ndarray, threshold: float) -> tuple[int, int]:
    """How many leading and trailing samples to drop: those whose step to the neighbour is < threshold.

    A person holding the arm still before and after the motion leaves near-zero joint-space steps.
    Returns (0, 0) when the threshold is 0 and (n - 1, 0) when nothing moves.
    """
    if threshold <= 0 or len(positions) < 2:
        return 0, 0
    moving = np.linalg.norm(np.diff(positions, axis=0), axis=1) >= threshold
    if not moving.any():
        return len(positions) - 1, 0
    lead = int(np.argmax(moving))
    trail = int(np.argmax(moving[::-1]))
    return lead, trail
