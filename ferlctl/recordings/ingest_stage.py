"""The ingest stage: recordings -> one Parquet dataset of traces (joint states, one row per state)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

import ferlctl.recordings.segment as seg
from ferlctl.errors import RecordingError, UsageError
from ferlctl.progress import SILENT
from ferlctl.recordings.joints import extract_joints, is_joint_topic
from ferlctl.recordings.registry import expand_inputs, open_recording
from ferlctl.vocabulary import Kind, Order, TimeBasis

if TYPE_CHECKING:
    from ferlctl.progress import Progress
    from ferlctl.recordings.joints import JointSamples
    from ferlctl.recordings.options import IngestOptions
    from ferlctl.recordings.recording import Readout, Recording

STRING_TYPE = "std_msgs/msg/String"
SCHEMA_VERSION = 1


@dataclass
class IngestResult:
    """The rows, dataset facts, per-trace facts and notes (salvage reports, choices made)."""

    table: pa.Table
    dataset: dict[str, Any]
    traces: list[dict[str, Any]]
    inputs: list[Path]
    notes: list[str] = field(default_factory=list)


def _pick_topic(recording: Recording, options: IngestOptions) -> str:
    if not any(info.count for info in recording.topics.values()):
        msg = f"{recording.path}: holds no readable messages"
        raise RecordingError(msg)
    if options.topic is not None:
        if options.topic not in recording.topics:
            listed = ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(recording.topics.items()))
            msg = f"{recording.path}: no topic {options.topic}; it has {listed or 'no topics'}"
            raise RecordingError(msg)
        return options.topic
    candidates = sorted(t for t, info in recording.topics.items() if is_joint_topic(info))
    if len(candidates) == 1:
        return candidates[0]
    if not candidates:
        listed = ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(recording.topics.items()))
        msg = f"{recording.path}: no joint-state topic found; name one with `topic` (and `fields`) among: {listed}"
    else:
        msg = f"{recording.path}: several joint topics, pick one with `topic`: {', '.join(candidates)}"
    raise UsageError(msg)


def _annotation_topic(recording: Recording, options: IngestOptions) -> str | None:
    if options.segments is not None:
        return None
    if options.annotations is not None:
        if options.annotations not in recording.topics:
            msg = f"{recording.path}: no annotation topic {options.annotations}"
            raise RecordingError(msg)
        return options.annotations
    found = [
        t for t, i in recording.topics.items() if i.msgtype == STRING_TYPE and t.endswith("/annotations") and i.count
    ]
    return found[0] if len(found) == 1 else None


def check_times(times: np.ndarray, where: str, basis: str) -> None:
    """Stamps must strictly increase: a duplicate or a step back is named with its message index."""
    steps = np.diff(times)
    if (steps <= 0).any():
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        problem = "duplicated" if steps[i - 1] == 0 else "out of order"
        msg = f"{where}: {basis} timestamps {problem} at message {i} ({int(times[i - 1])} then {int(times[i])} ns)"
        raise RecordingError(msg)


def _segments(
    recording: Recording, times: np.ndarray, options: IngestOptions, annotation: str | None, readout: Readout
) -> tuple[list[seg.Segment], list[int]]:
    """The recording's traces, and the source traces dropped because the damage may have touched them."""
    where = str(recording.path)
    if options.segments is not None:
        return seg.from_csv(options.segments, times, readout.losses)
    if annotation is not None:
        topic = readout.data[annotation]
        decoded = (topic.decode_one(raw) for raw in topic.raws)
        texts = [str(m["data"] if isinstance(m, dict) else m.data) for m in decoded]
        events = [(int(t), text) for t, text in zip(topic.log_times, texts, strict=True)]
        return seg.from_annotations(events, times, where, readout.losses)
    return seg.whole_recording(times, readout.losses), []


def _salvage_entry(
    recording: Recording, readout: Readout, dropped: list[int], kept: seg.Segment | None
) -> dict[str, Any]:
    """What the damage cost one recording, as notes and as an entry of the dataset's ``salvage`` list.

    ``kept``: for a recording read whole, the stretch of samples kept.
    """
    name = recording.path.name
    recording.notes.extend(loss.describe() for loss in readout.losses)
    recording.notes.extend(f"{name}: trace {k} may have lost messages to the damage; dropped" for k in dropped)
    entry: dict[str, Any] = {
        "source": str(recording.path),
        "damage": [{"file": loss.file, "offset": loss.offset, "problem": loss.problem} for loss in readout.losses],
        "dropped_traces": dropped,
        "notes": list(recording.notes),
    }
    if kept is not None:
        recording.notes.append(f"{name}: kept samples {kept.start} to {kept.stop - 1}, the longest undamaged stretch")
        entry["kept_samples"] = [kept.start, kept.stop]
    return entry


def ingest(
    inputs: list[Path],
    options: IngestOptions,
    progress: Progress = SILENT,
) -> IngestResult:
    """Read, segment, trim and validate every recording; raise a FerlError on any bad input."""
    recordings = expand_inputs(inputs)
    if options.segments is not None and len(recordings) > 1:
        msg = f"{options.segments} describes one recording, but {len(recordings)} were given"
        raise UsageError(msg, parameter="segments", value=str(options.segments))
    columns: dict[str, list[np.ndarray]] = {"trace": [], "step": [], "log_time_ns": [], "header_time_ns": []}
    joint_rows: list[np.ndarray] = []
    traces: list[dict[str, Any]] = []
    notes: list[str] = []
    names: list[str] | None = None
    topics_used: set[tuple[str, str]] = set()
    have_header = True
    salvage: list[dict[str, Any]] = []
    for index, path in enumerate(recordings):
        recording = open_recording(path, options.fmt, salvage=options.salvage)
        topic = _pick_topic(recording, options)
        annotation = _annotation_topic(recording, options)
        wanted = [topic] + ([annotation] if annotation else [])
        total = sum(recording.topics[t].count for t in wanted)
        progress.start(path.name, total)
        readout = recording.read(wanted, progress)
        data = readout.data
        samples = extract_joints(data[topic], path, fields=options.fields, units=options.units)
        topics_used.add((topic, data[topic].info.msgtype))
        if options.time is TimeBasis.header:
            if samples.header_times is None:
                msg = f"{path}: {topic} messages carry no header stamp; use the log time (`time`)"
                raise UsageError(msg)
            times = samples.header_times
        else:
            times = samples.log_times
        check_times(times, f"{path}: {topic}", options.time)
        have_header = have_header and samples.header_times is not None
        selected = _select_joints(samples, options.joints, path)
        if names is None:
            names = [samples.names[i] for i in selected]
        elif names != [samples.names[i] for i in selected]:
            msg = f"{path}: joints {[samples.names[i] for i in selected]} differ from the first recording's {names}"
            raise RecordingError(msg)
        segments, dropped = _segments(recording, times, options, annotation, readout)
        if readout.losses or recording.notes:
            whole = options.segments is None and annotation is None
            salvage.append(_salvage_entry(recording, readout, dropped, segments[0] if whole else None))
        notes.extend(recording.notes)
        for segment in segments:
            q = samples.positions[segment.start : segment.stop][:, selected]
            lead, trail = seg.trim_stationary(q, options.trim)
            keep = slice(segment.start + lead, segment.stop - trail)
            count = keep.stop - keep.start
            where = f"{path}: trace {segment.source_trace}"
            if count < 2:
                msg = f"{where} has a single state{' after trimming' if lead or trail else ''}; a trace needs two"
                raise RecordingError(msg)
            trace_id = len(traces)
            columns["trace"].append(np.full(count, trace_id, dtype=np.int32))
            columns["step"].append(np.arange(count, dtype=np.int32))
            columns["log_time_ns"].append(samples.log_times[keep])
            columns["header_time_ns"].append(
                samples.header_times[keep] if samples.header_times is not None else np.zeros(count, np.int64)
            )
            joint_rows.append(samples.positions[keep][:, selected])
            objects = {**(options.scene.objects if options.scene else {}), **segment.objects}
            traces.append(
                {
                    "trace": trace_id,
                    "source": str(path),
                    "source_index": index,
                    "source_trace": segment.source_trace,
                    "states": count,
                    "start_ns": int(times[keep.start]),
                    "end_ns": int(times[keep.stop - 1]),
                    "duration_s": float(times[keep.stop - 1] - times[keep.start]) / 1e9,
                    "start_label": segment.start_label,
                    "end_label": segment.end_label,
                    "trimmed_start": lead,
                    "trimmed_end": trail,
                    "objects": {k: list(v) for k, v in objects.items()},
                    "_order": segment.order,
                }
            )
    assert names is not None
    if not traces:
        msg = f"no trace of {', '.join(str(p) for p in recordings)} survived the damage intact"
        raise RecordingError(msg)
    stated = {t.pop("_order") for t in traces} - {None}
    if len(stated) > 1:
        msg = "the annotations state both increasing and decreasing traces; ingest them separately"
        raise RecordingError(msg)
    if options.order is not None and stated and stated != {options.order}:
        notes.append(f"the given order {options.order} overrides the annotations' {stated.pop()}")
    order_source: str | None = "option" if options.order else "annotations" if stated else "default"
    order: Order | None = options.order or (Order(stated.pop()) if stated else Order.increasing)
    if options.kind is Kind.demos:  # a demonstration goes from start to goal: no teaching direction
        order, order_source = None, None
    scene_names = list(options.scene.objects) if options.scene else []
    object_names = list(dict.fromkeys([*scene_names, *(n for t in traces for n in t["objects"])]))
    table = _table(columns, joint_rows, names, have_header=have_header)
    dataset = {
        "schema": "ferlctl.traces",
        "schema_version": SCHEMA_VERSION,
        "kind": options.kind,
        "order": order,
        "order_source": order_source,
        "joints": names,
        "units": "rad",
        "time_basis": options.time,
        "topics": sorted(f"{t} ({m})" for t, m in topics_used),
        "trim_threshold_rad": options.trim,
        "objects": object_names,
        "trace_count": len(traces),
        "state_count": table.num_rows,
    }
    if salvage:
        dataset["salvage"] = salvage
    extra = [options.segments] if options.segments else []
    extra += [Path(options.scene.source)] if options.scene and options.scene.source else []
    return IngestResult(table, dataset, traces, recordings + extra, notes)


def _select_joints(samples: JointSamples, joints: list[str] | None, path: Path) -> list[int]:
    if joints is None:
        return list(range(len(samples.names)))
    missing = [j for j in joints if j not in samples.names]
    if missing:
        msg = f"{path}: joint(s) {', '.join(missing)} not recorded (it has {', '.join(samples.names)})"
        raise RecordingError(msg)
    return [samples.names.index(j) for j in joints]


def _table(
    columns: dict[str, list[np.ndarray]], joint_rows: list[np.ndarray], names: list[str], *, have_header: bool
) -> pa.Table:
    arrays: dict[str, pa.Array] = {
        key: pa.array(np.concatenate(parts)) for key, parts in columns.items() if key != "header_time_ns"
    }
    header = np.concatenate(columns["header_time_ns"])
    arrays["header_time_ns"] = pa.array(header, mask=np.full(len(header), not have_header))
    positions = np.concatenate(joint_rows)
    for j, name in enumerate(names):
        arrays[name] = pa.array(positions[:, j])
    return pa.table(arrays)
