"""Fault injection: truncations, flipped bytes and zeroed regions in every container kind.

A seeded sample here (library, and a subset through the CLI); ``make fuzz`` runs the long sweep.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from ferlctl.errors import RecordingError, UsageError
from ferlctl.recordings import IngestOptions, IngestResult, ingest
from ferlctl.recordings.writers import write_mcap, write_ros1
from tests.conftest import assert_user_error, run_cli
from tests.recordings import damage
from tests.recordings.helpers import NAMES, make_session


@pytest.mark.parametrize("container", list(damage.CONTAINERS))
def test_seeded_damage_never_escapes_and_never_loses_silently(tmp_path: Path, container: str) -> None:
    tally = damage.sweep(tmp_path, [container], runs=18, seed=5, report=pytest.fail)
    assert tally["BUG"] == 0
    assert tally["refused"] > 0  # the damage was seen


def _cut_mcap(tmp_path: Path, **kwargs: object) -> tuple[Path, bytes]:
    write_mcap(tmp_path / "r.mcap", damage.session(), **kwargs)  # type: ignore[arg-type]
    return tmp_path / "r.mcap", (tmp_path / "r.mcap").read_bytes()


def test_flipped_chunk_is_one_line_naming_file_and_byte(tmp_path: Path) -> None:
    path, data = _cut_mcap(tmp_path, compression="none", chunk_size=4096)
    broken = bytearray(data)
    broken[len(data) // 3] ^= 0x10
    path.write_bytes(bytes(broken))
    with pytest.raises(RecordingError, match=r"r\.mcap: corrupt chunk at byte \d+ \(checksum mismatch\)"):
        ingest([path], IngestOptions())
    salvaged = ingest([path], IngestOptions(salvage=True))
    assert salvaged.dataset["salvage"][0]["damage"][0]["problem"].endswith("checksum mismatch")
    assert any("may have lost messages" in n for n in salvaged.notes)
    clean = damage.session()
    for trace in salvaged.traces:
        rows = salvaged.table.to_pandas().query(f"trace == {trace['trace']}")[NAMES].to_numpy()
        assert np.array_equal(rows, clean.traces[trace["source_trace"]])
    assert 0 < len(salvaged.traces) < len(clean.traces)


def test_zeroed_region_in_one_chunk_mcap_says_damaged_not_unpaired(tmp_path: Path) -> None:
    path, data = _cut_mcap(tmp_path)
    path.write_bytes(data[:2000] + bytes(4096) + data[6096:])
    with pytest.raises(RecordingError, match="corrupt chunk at byte") as err:
        ingest([path], IngestOptions())
    assert "without" not in str(err.value)
    with pytest.raises(RecordingError, match=r"holds no readable messages|survived"):
        ingest([path], IngestOptions(salvage=True))


def test_salvage_with_segments_drops_cut_and_shortened_traces(tmp_path: Path) -> None:
    sess = damage.session()
    _path, data = _cut_mcap(tmp_path, chunk_size=4096)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    csv = damage.segments_csv(tmp_path, sess)
    result = ingest([cut], IngestOptions(segments=csv, salvage=True))
    kept = [t["source_trace"] for t in result.traces]
    assert kept == list(range(len(kept)))
    assert 0 < len(kept) < len(sess.traces)
    assert result.dataset["salvage"][0]["dropped_traces"] == list(range(len(kept), len(sess.traces)))
    got = joints_by_trace_of(result)
    assert all(np.array_equal(g, sess.traces[k]) for g, k in zip(got, kept, strict=True))


def joints_by_trace_of(result: IngestResult) -> list[np.ndarray]:
    """Joint rows of each trace of an IngestResult."""
    table = result.table.to_pandas()
    return [g[NAMES].to_numpy() for _, g in table.groupby("trace", sort=True)]


def test_salvage_of_a_whole_bag_cut_midway_keeps_the_intact_stretch(tmp_path: Path) -> None:
    sess = damage.session(traces=1)
    write_ros1(tmp_path / "r.bag", sess, annotations=False, chunk_size=2048)
    data = (tmp_path / "r.bag").read_bytes()
    (tmp_path / "r.bag").write_bytes(data[: len(data) // 2])
    result = ingest([tmp_path / "r.bag"], IngestOptions(salvage=True, trim=0))
    whole = np.concatenate([np.repeat(sess.traces[0][:1], 3, 0), sess.traces[0], np.repeat(sess.traces[0][-1:], 3, 0)])
    got = joints_by_trace_of(result)[0]
    assert 0 < len(got) < len(whole)
    assert np.array_equal(got, whole[: len(got)])
    assert result.dataset["salvage"][0]["kept_samples"] == [0, len(got)]


def test_ros1_without_suffix_is_read_by_content_and_salvage_claims_nothing(tmp_path: Path) -> None:
    session = make_session(seed=3)
    write_ros1(tmp_path / "sim", session)
    plain = ingest([tmp_path / "sim"], IngestOptions(fmt="ros1"))
    salvaged = ingest([tmp_path / "sim"], IngestOptions(salvage=True))
    assert len(plain.traces) == len(salvaged.traces) == 3
    assert salvaged.notes == []
    assert "salvage" not in salvaged.dataset


def test_same_input_twice_is_refused(tmp_path: Path) -> None:
    write_ros1(tmp_path / "a.bag", make_session(seed=1))
    with pytest.raises(UsageError, match="named twice"):
        ingest([tmp_path / "a.bag", tmp_path / "a.bag"], IngestOptions())
    with pytest.raises(UsageError, match="named twice"):
        ingest([tmp_path, tmp_path / "a.bag"], IngestOptions())


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("", "malformed rosbag2 metadata"),
        ("rosbag2_bagfile_information:\n  version: 99\n  relative_file_paths: []\n", "version 99"),
    ],
)
def test_bad_rosbag2_metadata_is_one_line(tmp_path: Path, text: str, fragment: str) -> None:
    from ferlctl.recordings.writers import write_rosbag2

    write_rosbag2(tmp_path / "r2", make_session(seed=2))
    (tmp_path / "r2" / "metadata.yaml").write_text(text)
    with pytest.raises(RecordingError, match=fragment):
        ingest([tmp_path / "r2"], IngestOptions())


def test_cli_damage_subset_exits_cleanly_and_writes_only_on_success(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    sess = damage.session()
    outcomes = set()
    for name in ("ros1-bz2", "ros2-mcap", "mcap-lz4-4k"):
        write, _checked = damage.CONTAINERS[name]
        (tmp_path / name).mkdir()
        clean = write(tmp_path / name, sess, True)
        for i, kind in enumerate(damage.DAMAGES):
            victim = tmp_path / f"{name}-{i}" / clean.name
            victim.parent.mkdir()
            (shutil.copytree if clean.is_dir() else shutil.copyfile)(clean, victim)
            damage.damage(victim, kind, rng)
            out = tmp_path / f"{name}-{i}.parquet"
            args = ["ingest", victim, "-o", out] + (["--salvage"] if i % 2 else [])
            result = run_cli(*args)
            outcomes.add(result.code)
            assert result.code in {0, 1, 2}, result.stderr
            assert "Traceback" not in result.stderr
            assert out.exists() == (result.code == 0)
            if result.code:
                assert_user_error(result, result.code, victim.name)
            elif "note:" in result.stderr:
                assert "skipped damage" in result.stderr or "lost" in result.stderr
    assert 1 in outcomes


def test_topic_beside_service_events_and_a_type_defined_only_in_the_recording(tmp_path: Path) -> None:
    from mcap.writer import Writer

    from ferlctl.recordings.options import FieldSpec

    path = tmp_path / "r.mcap"
    with path.open("wb") as handle:
        writer = Writer(handle)
        writer.start(profile="ros2", library="test")
        service = writer.register_schema("lab_srvs/srv/Reset_Event", "ros2msg", b"int64 a\n---\nint64 b\n")
        arm = writer.register_schema("lab_msgs/msg/Arm", "ros2msg", b"float64 a\nfloat64 b\n")
        events = writer.register_channel("/reset/_service_event", "cdr", service)
        arms = writer.register_channel("/arm", "cdr", arm)
        for i in range(4):
            payload = b"\x00\x01\x00\x00" + np.array([i, 2.0 * i]).tobytes()
            writer.add_message(arms, log_time=(i + 1) * 10**9, data=payload, publish_time=0)
            writer.add_message(events, log_time=(i + 1) * 10**9 + 1, data=bytes(12), publish_time=0)
        writer.finish()  # type: ignore[no-untyped-call]
    fields = [FieldSpec("a", "a"), FieldSpec("b", "b")]
    result = ingest([path], IngestOptions(topic="/arm", fields=fields, units="rad", trim=0))
    assert result.table.to_pandas()[["a", "b"]].to_numpy().tolist() == [[i, 2.0 * i] for i in range(4)]
    with pytest.raises(RecordingError, match="definition of lab_srvs/srv/Reset_Event does not parse"):
        ingest([path], IngestOptions(topic="/reset/_service_event", fields=fields, units="rad"))


def test_a_message_the_bulk_decoder_refuses_goes_to_the_deserializer(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from ferlctl.recordings.writers import _joint_state, _typestore

    store = _typestore()
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        for i in range(3):
            raw = store.serialize_cdr(_joint_state(store, NAMES, np.full(7, float(i)), i), "sensor_msgs/msg/JointState")
            writer.write(conn, (i + 1) * 10**9, bytes(raw) + bytes(12))  # trailing bytes: neither decoder's layout
    with pytest.raises(RecordingError, match="does not decode as sensor_msgs/msg/JointState"):
        ingest([tmp_path / "bag"], IngestOptions())


def test_cut_shared_rosbag2_salvages_the_same_traces_with_annotations_or_segments(shared: Path, tmp_path: Path) -> None:
    from tests.conftest import load_arrays

    folder = tmp_path / "coffee"
    shutil.copytree(shared / "ros2" / "coffee", folder)
    storage = damage.storage_file(folder)
    storage.chmod(0o644)
    storage.write_bytes(storage.read_bytes()[: int(storage.stat().st_size * 0.6)])
    expected = [a[:, :7] for a in load_arrays("traces_coffee")]
    by_annotations = ingest([folder], IngestOptions(salvage=True))
    by_segments = ingest([folder], IngestOptions(salvage=True, segments=folder / "segments.csv"))
    for result in (by_annotations, by_segments):
        got = joints_by_trace_of(result)
        assert 0 < len(got) < len(expected)
        assert all(np.array_equal(g, expected[t["source_trace"]]) for g, t in zip(got, result.traces, strict=True))
        assert any("lost" in note for note in result.notes)
    assert [t["source_trace"] for t in by_annotations.traces] == [t["source_trace"] for t in by_segments.traces]
