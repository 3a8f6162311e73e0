"""The back-end table: detection by content, intact input read by the field's libraries, damage by our scanners."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ferlctl.errors import RecordingError
from ferlctl.recordings import IngestOptions, detect_format, ingest, mcap_file, open_recording, ros1, rosbag2
from ferlctl.recordings.registry import BACKENDS
from ferlctl.recordings.writers import write_correction, write_mcap, write_ros1, write_rosbag2
from ferlctl.vocabulary import Format
from tests.recordings.helpers import NAMES, make_session

#: Each container kind, how to write it, the library that must read it intact, and the module whose
#: ``_scan`` opens our own scanner.
CASES = {
    "ros1": (lambda p, s: write_ros1(p / "r.bag", s), "rosbags.rosbag1", ros1),
    "ros1-bz2": (lambda p, s: write_ros1(p / "r.bag", s, compression="bz2", chunk_size=2048), "rosbags.rosbag1", ros1),
    "ros1-lz4": (lambda p, s: write_ros1(p / "r.bag", s, compression="lz4", chunk_size=2048), "rosbags.rosbag1", ros1),
    "ros2-sqlite3": (lambda p, s: write_rosbag2(p / "r2", s, storage="sqlite3"), "rosbags.rosbag2", rosbag2),
    "ros2-mcap": (lambda p, s: write_rosbag2(p / "r2", s, storage="mcap"), "rosbags.rosbag2", rosbag2),
    "mcap": (lambda p, s: write_mcap(p / "r.mcap", s, chunk_size=2048), "mcap", mcap_file),
    "mcap-json": (lambda p, s: write_mcap(p / "r.mcap", s, encoding="json", compression="lz4"), "mcap", mcap_file),
}


def _write(tmp_path: Path, case: str) -> Path:
    CASES[case][0](tmp_path, make_session())
    return next(p for p in tmp_path.iterdir() if p.name.startswith("r"))


def test_one_backend_per_format_in_the_table() -> None:
    assert sorted(b.format for b in BACKENDS) == sorted(Format)


@pytest.mark.parametrize("case", list(CASES))
def test_intact_input_is_read_by_the_library_never_by_the_scanner(
    tmp_path: Path, case: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _write(tmp_path, case)
    scanned = ingest([path], IngestOptions(salvage=True))  # salvage: always our scanner
    library, module = CASES[case][1:]

    def no_scanner(*_args: object) -> None:
        pytest.fail("the scanner read an intact recording")

    monkeypatch.setattr(module, "_scan", no_scanner)
    recording = open_recording(path)
    assert recording.library == library
    result = ingest([path], IngestOptions())
    assert result.table.equals(scanned.table)
    assert result.traces == scanned.traces
    assert result.dataset == scanned.dataset
    assert detect_format(path) is recording.format


@pytest.mark.parametrize("case", ["ros1", "mcap", "ros2-mcap"])
def test_salvage_and_damage_go_to_the_scanner(tmp_path: Path, case: str) -> None:
    path = _write(tmp_path, case)
    assert open_recording(path, salvage=True).library is None
    storage = next(path.glob("*.mcap")) if path.is_dir() else path
    storage.write_bytes(storage.read_bytes()[: storage.stat().st_size * 2 // 3])
    with pytest.raises(RecordingError, match=r"set `salvage`"):
        ingest([path], IngestOptions())
    assert ingest([path], IngestOptions(salvage=True)).dataset["salvage"]


def test_a_library_that_loses_messages_hands_over_to_the_scanner(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Rows filed under a topic the metadata does not list are invisible to rosbags: our SQL reader then
    reads the storage and says what it found."""
    import sqlite3

    path = _write(tmp_path, "ros2-sqlite3")
    with sqlite3.connect(next(path.glob("*.db3"))) as db:
        db.execute("UPDATE topics SET name = '/renamed' WHERE name = '/joint_states'")
    calls: list[tuple[object, ...]] = []
    scan = rosbag2._scan
    monkeypatch.setattr(rosbag2, "_scan", lambda *args: calls.append(args) or scan(*args))
    recording = open_recording(path)
    assert recording.library == "rosbags.rosbag2"
    with pytest.raises(
        RecordingError, match=r"read 0 messages on /joint_states but the recording states \d+; it is damaged"
    ):
        recording.read(["/joint_states"])
    assert len(calls) == 1
    assert recording.library is None


def test_correction_recordings_are_read_by_the_same_libraries(tmp_path: Path) -> None:
    from ferlctl.recordings.writers import CorrectionSession

    times = 1_000_000_000 + np.arange(20, dtype=np.int64) * 100_000_000
    session = CorrectionSession(NAMES, times, np.zeros((20, 7)), np.ones((20, 7)), [])
    for fmt, name, library in ((Format.ros1, "c.bag", "rosbags.rosbag1"), (Format.mcap, "c.mcap", "mcap")):
        write_correction(tmp_path / name, session, fmt)
        assert open_recording(tmp_path / name).library == library
    write_correction(tmp_path / "c2", session, Format.ros2)
    assert open_recording(tmp_path / "c2").library == "rosbags.rosbag2"
