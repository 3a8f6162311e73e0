"""ferlctl ingest on the real FERL recordings and on recordings the fixtures write with rosbags/mcap."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ferlctl.recordings import IngestOptions, ingest
from ferlctl.recordings.writers import Session, write_mcap, write_ros1, write_rosbag2
from tests.conftest import assert_user_error, load_arrays, run_cli, validate_artefact

NAMES = [f"j2s7s300_joint_{i}" for i in range(1, 8)]
FEATURES = ["betweenobjects", "coffee", "laptop", "proxemics"]


def joints_by_trace(path: Path) -> list[np.ndarray]:
    table = pq.read_table(path).to_pandas()
    return [g[NAMES].to_numpy() for _, g in table.groupby("trace", sort=True)]


# --- the real recordings ------------------------------------------------------------------------


@pytest.mark.parametrize("feature", FEATURES)
def test_ros1_bags_reproduce_the_arrays_to_float32(shared: Path, tmp_path: Path, feature: str) -> None:
    out = tmp_path / "t.parquet"
    result = run_cli("ingest", shared / "ros1" / feature, "-o", out)
    assert result.code == 0, result.stderr
    expected = [a[:, :7] for a in load_arrays(f"traces_{feature}")]
    got = joints_by_trace(out)
    assert [len(g) for g in got] == [len(e) for e in expected]
    for g, e in zip(got, expected, strict=True):
        assert np.all(np.abs(g - e) <= 2.0**-23 * np.abs(e))
    doc = validate_artefact(out, "traces.schema.json")
    assert all(t["trimmed_start"] == 5 and t["trimmed_end"] == 5 for t in doc["traces"])  # type: ignore[union-attr]


@pytest.mark.parametrize("feature", FEATURES)
def test_rosbag2_with_annotations_is_exact_and_matches_segments_csv(shared: Path, feature: str) -> None:
    result = ingest([shared / "ros2" / feature], IngestOptions())
    expected = [a[:, :7] for a in load_arrays(f"traces_{feature}")]
    table = result.table.to_pandas()
    got = [g[NAMES].to_numpy() for _, g in table.groupby("trace")]
    assert len(got) == len(expected)
    assert all(np.array_equal(g, e) for g, e in zip(got, expected, strict=True))
    with (shared / "ros2" / feature / "segments.csv").open() as handle:
        bounds = [(int(r["start_ns"]), int(r["end_ns"])) for r in csv.DictReader(handle)]
    assert [(t["start_ns"], t["end_ns"]) for t in result.traces] == bounds
    assert all(t["trimmed_start"] == 0 == t["trimmed_end"] for t in result.traces)
    # header stamps equal the log times in these recordings (10 Hz from 1.6e18 ns)
    assert (table["header_time_ns"] == table["log_time_ns"]).all()


@pytest.mark.parametrize("case", ["tablelaptop_case1", "tablelaptop_case2"])
def test_plain_mcap_demonstrations_with_segments_csv(shared: Path, tmp_path: Path, case: str) -> None:
    out = tmp_path / "d.parquet"
    csv_path = shared / "mcap" / f"{case}.segments.csv"
    result = run_cli("ingest", shared / "mcap" / f"{case}.mcap", "--segments", csv_path, "--kind", "demos", "-o", out)
    assert result.code == 0, result.stderr
    expected = load_arrays(f"demos_{case}")
    got = joints_by_trace(out)
    assert len(got) == len(expected) == 20
    assert all(np.array_equal(g, e) for g, e in zip(got, expected, strict=True))
    meta = validate_artefact(out, "traces.schema.json")
    assert meta["dataset"]["kind"] == "demos"  # type: ignore[index]
    provenance = meta["provenance"]
    assert {Path(i["path"]).name for i in provenance["inputs"]} == {f"{case}.mcap", csv_path.name}  # type: ignore[index]


# --- generated recordings: every format x segmentation -----------------------------------------


def make_session(seed: int = 0, traces: int = 3, labels: bool = True) -> Session:
    rng = np.random.default_rng(seed)
    paths = [
        np.cumsum(rng.normal(0, 0.05, (int(rng.integers(5, 12)), 7)), axis=0) + rng.uniform(0, 6, 7)
        for _ in range(traces)
    ]
    return Session(
        paths,
        NAMES,
        hold=4,
        start_labels=[0.9, None, 1.0][:traces] if labels else [],
        end_labels=[None, 0.1, 0.0][:traces] if labels else [],
        objects=[{"laptop": [-0.6, 0.1, 0.0]}, None, None][:traces],
    )


WRITERS = {
    "ros1": lambda p, s: write_ros1(p / "r.bag", s),
    "ros1-angles": lambda p, s: write_ros1(
        p / "r.bag", s, topic="/j2s7s300_driver/out/joint_angles", joint_angles=True
    ),
    "ros2-mcap": lambda p, s: write_rosbag2(p / "r2", s, storage="mcap"),
    "ros2-sqlite3": lambda p, s: write_rosbag2(p / "r2", s, storage="sqlite3"),
    "mcap-cdr": lambda p, s: write_mcap(p / "r.mcap", s, encoding="cdr"),
    "mcap-json": lambda p, s: write_mcap(p / "r.mcap", s, encoding="json"),
}


def written(tmp_path: Path, kind: str, session: Session) -> Path:
    WRITERS[kind](tmp_path, session)
    return next(p for p in tmp_path.iterdir() if p.name.startswith("r"))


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


def test_fields_of_any_embedded_type_with_explicit_units(tmp_path: Path) -> None:
    session = make_session(seed=7, traces=1, labels=False)
    write_ros1(tmp_path / "r.bag", session, topic="/arm/angles", joint_angles=True, annotations=False)
    out = tmp_path / "o.parquet"
    # no driver namespace: auto units still know JointAngles, the names stay the field names
    result = run_cli("ingest", tmp_path / "r.bag", "--fields", "joint2=b,joint1=a", "-o", out)
    assert result.code == 0, result.stderr
    table = pq.read_table(out).to_pandas()
    assert np.allclose(table[["b", "a"]].to_numpy(), session.traces[0][:, [1, 0]], rtol=2e-7)
    as_rad = run_cli("ingest", tmp_path / "r.bag", "--units", "rad", "-o", out)
    assert as_rad.code == 0
    assert np.allclose(pq.read_table(out).to_pandas()["joint1"], np.degrees(session.traces[0][:, 0]), rtol=2e-7)


# --- bad input ---------------------------------------------------------------------------------


def test_truncated_mcap_refused_then_salvaged(tmp_path: Path) -> None:
    session = make_session(seed=1, traces=3)
    session.traces = [np.repeat(t, 300, axis=0) + np.linspace(0, 1, 300 * len(t))[:, None] for t in session.traces]
    path = tmp_path / "r.mcap"
    write_mcap(path, session)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    out = tmp_path / "o.parquet"
    refused = run_cli("ingest", cut, "-o", out)
    assert_user_error(refused, 1, "cut.mcap", "truncated", "--salvage")
    assert not out.exists()
    salvaged = run_cli("ingest", cut, "--salvage", "-o", out)
    assert salvaged.code == 0, salvaged.stderr
    assert "salvaged" in salvaged.stderr
    assert "cut off" in salvaged.stderr
    got = joints_by_trace(out)
    assert 1 <= len(got) < 3
    assert all(np.array_equal(g, e) for g, e in zip(got, session.traces, strict=False))


def test_truncated_ros1_bag_salvaged_up_to_the_cut(tmp_path: Path) -> None:
    trace = np.cumsum(np.full((400, 7), 0.01), axis=0)
    path = tmp_path / "r.bag"
    write_ros1(path, Session([trace], NAMES, hold=0), annotations=False)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(path.read_bytes()[: int(path.stat().st_size * 0.6)])
    out = tmp_path / "o.parquet"
    assert_user_error(run_cli("ingest", cut, "-o", out), 1, "cut.bag", "--salvage")
    assert not out.exists()
    salvaged = run_cli("ingest", cut, "--salvage", "-o", out)
    assert salvaged.code == 0, salvaged.stderr
    got = pq.read_table(out).to_pandas()[NAMES].to_numpy()
    assert 0 < len(got) < 400
    assert np.array_equal(got, trace[: len(got)])
    assert "salvaged" in salvaged.stderr


def bad_case(tmp_path: Path, name: str) -> tuple[list[object], str]:
    """Build one bad input; return the extra CLI arguments and a fragment the error must contain."""
    session = make_session(seed=2, labels=False)
    if name == "garbage":
        (tmp_path / "r.bag").write_bytes(b"not a bag at all")
        return [tmp_path / "r.bag"], "unknown recording format"
    if name == "missing-topic":
        write_rosbag2(tmp_path / "r2", session)
        return [tmp_path / "r2", "--topic", "/nope"], "no topic /nope"
    if name == "missing-joint":
        write_rosbag2(tmp_path / "r2", session)
        return [tmp_path / "r2", "--joints", "j2s7s300_joint_1,elbow"], "elbow"
    if name == "nan":
        session.traces[1][2, 3] = np.nan
        write_mcap(tmp_path / "r.mcap", session)
        return [tmp_path / "r.mcap"], "non-finite"
    if name == "one-state":
        session.traces[1] = session.traces[1][:1]
        write_mcap(tmp_path / "r.mcap", session)
        return [tmp_path / "r.mcap"], "single state"
    if name == "label-out-of-range":
        session.start_labels = [1.5]
        write_mcap(tmp_path / "r.mcap", session)
        return [tmp_path / "r.mcap"], "outside [0, 1]"
    if name == "start-without-end":
        write_mcap(tmp_path / "r.mcap", session)
        times, _, _events = session.timeline()
        seg = tmp_path / "s.csv"
        seg.write_text(f"trace,start_ns,end_ns\n0,{times[-1] + 10**9},{times[-1] + 2 * 10**9}\n")
        return [tmp_path / "r.mcap", "--segments", seg], "holds no joint samples"
    if name == "unknown-units":
        from rosbags.rosbag1 import Writer
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        store = get_typestore(Stores.ROS1_NOETIC)
        store.register(get_types_from_msg("float64 a\nfloat64 b\n", "lab_msgs/msg/Arm"))
        with Writer(tmp_path / "r.bag") as writer:
            conn = writer.add_connection("/arm", "lab_msgs/msg/Arm", typestore=store)
            for i in range(3):
                msg = store.types["lab_msgs/msg/Arm"](a=float(i), b=0.0)
                writer.write(conn, 10**9 * (i + 1), store.serialize_ros1(msg, "lab_msgs/msg/Arm"))
        return [tmp_path / "r.bag", "--topic", "/arm", "--fields", "a,b"], "--units"
    raise AssertionError(name)


@pytest.mark.parametrize(
    ("name", "code"),
    [
        ("garbage", 1),
        ("missing-topic", 1),
        ("missing-joint", 1),
        ("nan", 1),
        ("one-state", 1),
        ("label-out-of-range", 1),
        ("start-without-end", 1),
        ("unknown-units", 2),
    ],
)
def test_bad_input_one_line_error_and_no_output(tmp_path: Path, name: str, code: int) -> None:
    args, fragment = bad_case(tmp_path, name)
    out = tmp_path / "out.parquet"
    result = run_cli("ingest", *args, "-o", out)
    assert_user_error(result, code, fragment)
    assert str(args[0]) in result.stderr or name.startswith("start")
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.parquet")]


def test_annotation_start_without_end_and_duplicate_stamps(tmp_path: Path) -> None:
    session = make_session(seed=4, labels=False)
    from ferlctl.recordings import segment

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
        truncated=True,
    )
    assert [(s.start, s.stop) for s in kept] == [(3, 7)]
    assert dropped == [1]
    from ferlctl.errors import RecordingError
    from ferlctl.recordings.dataset import check_times

    with pytest.raises(RecordingError, match="duplicated"):
        check_times(np.array([1, 2, 2, 3]), "x", "log")
    with pytest.raises(RecordingError, match="out of order"):
        check_times(np.array([1, 3, 2]), "x", "header")


def test_usage_errors_exit_2(tmp_path: Path) -> None:
    assert run_cli("ingest", tmp_path / "absent.bag", "-o", tmp_path / "o.parquet").code == 2
    assert run_cli("ingest", "-o", tmp_path / "o.parquet").code == 2
    assert run_cli("ingest", tmp_path, "--units", "furlongs", "-o", tmp_path / "o.parquet").code == 2


def test_version_and_help_are_quick_and_clean() -> None:
    from ferlctl import __version__

    result = run_cli("--version")
    assert result.code == 0
    assert __version__ in result.stdout
    helped = run_cli("ingest", "--help")
    assert helped.code == 0
    assert "--salvage" in helped.stdout


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_rosbag2_falls_back_to_the_storage_when_anyreader_yields_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, storage: str
) -> None:
    """rosbags yields no messages for some recordings whose QoS metadata disagrees with the storage."""
    from rosbags.highlevel import AnyReader

    session = make_session(seed=8)
    write_rosbag2(tmp_path / "r2", session, storage=storage)
    expected = ingest([tmp_path / "r2"], IngestOptions())
    monkeypatch.setattr(AnyReader, "messages", lambda *_args, **_kwargs: iter(()))
    recovered = ingest([tmp_path / "r2"], IngestOptions())
    assert recovered.table.equals(expected.table)
    assert [t["states"] for t in recovered.traces] == [len(t) for t in session.traces]
