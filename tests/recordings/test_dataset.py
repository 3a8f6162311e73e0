"""The ingest stage in the library: segmentation, trimming, joints by name, fields, fallbacks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ferlctl.recordings import IngestOptions, ingest
from ferlctl.recordings.writers import Session, write_mcap
from tests.conftest import run_cli, validate_artefact
from tests.recordings.helpers import NAMES, WRITERS, make_session, written


@pytest.mark.parametrize("kind", list(WRITERS))
def test_annotations_segment_and_carry_labels_and_objects(tmp_path: Path, kind: str) -> None:
    session = make_session()
    result = ingest([written(tmp_path, kind, session)], IngestOptions())
    table = result.table.to_pandas()
    got = [g[NAMES].to_numpy() for _, g in table.groupby("trace")]
    tol = 2.0**-22 if kind == "ros1-angles" else 0.0
    assert len(got) == 3
    for g, e in zip(got, session.traces, strict=True):
        assert g.shape == e.shape
        assert np.all(np.abs(g - e) <= tol * np.abs(e))
    assert [t["start_label"] for t in result.traces] == [0.9, None, 1.0]
    assert [t["end_label"] for t in result.traces] == [None, 0.1, 0.0]
    assert result.traces[0]["objects"] == {"laptop": [-0.6, 0.1, 0.0]}
    assert result.traces[1]["objects"] == {}
    assert result.dataset["objects"] == ["laptop"]


@pytest.mark.parametrize("kind", ["ros1", "ros2-sqlite3", "mcap-json"])
def test_segments_csv_with_object_overrides_and_scene(tmp_path: Path, kind: str) -> None:
    session = make_session(seed=3, labels=False)
    recording = written(tmp_path, kind, session)
    _times, _, events = session.timeline()
    starts = [t for t, e in events if "trace_start" in e]
    ends = [t for t, e in events if "trace_end" in e]
    seg = tmp_path / "segs.csv"
    seg.write_text(
        "trace,start_ns,end_ns,start_label,end_label,laptop_x,laptop_y,laptop_z\n"
        f"0,{starts[0]},{ends[0]},1,0,-0.5,0.2,0.0\n1,{starts[1]},{ends[1]},,,,,\n"
    )
    scene = tmp_path / "scene.yaml"
    scene.write_text("objects:\n  human: [-0.2, -0.5, 0.6]\n  laptop: [-0.8, 0.0, 0.0]\n")
    out = tmp_path / "o.parquet"
    result = run_cli("ingest", recording, "--segments", seg, "--scene", scene, "-o", out)
    assert result.code == 0, result.stderr
    meta = validate_artefact(out, "traces.schema.json")
    traces = meta["traces"]
    assert [t["states"] for t in traces] == [len(session.traces[0]), len(session.traces[1])]  # type: ignore[index]
    assert traces[0]["objects"] == {"human": [-0.2, -0.5, 0.6], "laptop": [-0.5, 0.2, 0.0]}  # type: ignore[index]
    assert traces[1]["objects"]["laptop"] == [-0.8, 0.0, 0.0]  # type: ignore[index]
    assert (traces[0]["start_label"], traces[0]["end_label"]) == (1.0, 0.0)  # type: ignore[index]


def test_one_trace_per_file_in_sorted_order_and_trimming(tmp_path: Path) -> None:
    session = make_session(seed=5)
    for k, trace in enumerate(session.traces):
        write_mcap(tmp_path / f"t{2 - k}.mcap", Session([trace], NAMES, hold=6), annotations=False)
    result = ingest([tmp_path], IngestOptions())
    assert [Path(t["source"]).name for t in result.traces] == ["t0.mcap", "t1.mcap", "t2.mcap"]
    lengths = [len(t) for t in reversed(session.traces)]
    assert [t["states"] for t in result.traces] == lengths
    assert all((t["trimmed_start"], t["trimmed_end"]) == (6, 6) for t in result.traces)
    untrimmed = ingest([tmp_path], IngestOptions(trim=0.0))
    assert [t["states"] for t in untrimmed.traces] == [n + 12 for n in lengths]


def test_joints_matched_by_name_not_position(tmp_path: Path) -> None:
    """A recording whose messages list the joints in a different order still yields the same columns."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    q = np.arange(21, dtype=float).reshape(3, 7) / 10
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        for i, row in enumerate(q):
            order = np.roll(np.arange(7), i)  # a different name order in every message
            header = types["std_msgs/msg/Header"](
                stamp=types["builtin_interfaces/msg/Time"](sec=i, nanosec=0), frame_id=""
            )
            msg = types["sensor_msgs/msg/JointState"](
                header=header,
                name=[NAMES[j] for j in order],
                position=row[order],
                velocity=np.empty(0),
                effort=np.empty(0),
            )
            writer.write(conn, (i + 1) * 10**9, store.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    result = ingest([tmp_path / "bag"], IngestOptions(trim=0))
    assert np.array_equal(result.table.to_pandas()[NAMES].to_numpy(), q)
    picked = ingest([tmp_path / "bag"], IngestOptions(trim=0, joints=["j2s7s300_joint_3", "j2s7s300_joint_1"]))
    assert picked.dataset["joints"] == ["j2s7s300_joint_3", "j2s7s300_joint_1"]
    assert np.array_equal(picked.table.to_pandas()[["j2s7s300_joint_3", "j2s7s300_joint_1"]].to_numpy(), q[:, [2, 0]])
    header = ingest([tmp_path / "bag"], IngestOptions(trim=0, time="header"))
    assert header.traces[0]["start_ns"] == 0


def test_annotation_start_without_end_and_duplicate_stamps(tmp_path: Path) -> None:
    session = make_session(seed=4, labels=False)
    from ferlctl.recordings import segment
    from ferlctl.recordings.recording import Loss

    times = session.timeline()[0]
    with pytest.raises(Exception, match="start without an end"):
        segment.from_annotations([(int(times[3]), json.dumps({"event": "trace_start", "trace": 0}))], times, "x")
    kept, dropped = segment.from_annotations(
        [
            (int(times[3]), json.dumps({"event": "trace_start", "trace": 0})),
            (int(times[6]), json.dumps({"event": "trace_end", "trace": 0})),
            (int(times[8]), json.dumps({"event": "trace_start", "trace": 1})),
        ],
        times,
        "x",
        [Loss("r", 100, "cut", int(times[9]))],
    )
    assert [(s.start, s.stop) for s in kept] == [(3, 7)]
    assert dropped == [1]
    from ferlctl.errors import RecordingError
    from ferlctl.recordings.ingest_stage import check_times

    with pytest.raises(RecordingError, match="duplicated"):
        check_times(np.array([1, 2, 2, 3]), "x", "log")
    with pytest.raises(RecordingError, match="out of order"):
        check_times(np.array([1, 3, 2]), "x", "header")
