"""The readers on the real FERL recordings of ../shared: every container reproduces the published arrays."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from ferlctl.recordings import IngestOptions, ingest
from tests.conftest import load_arrays, run_cli, validate_artefact
from tests.recordings.helpers import FEATURES, NAMES, joints_by_trace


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
