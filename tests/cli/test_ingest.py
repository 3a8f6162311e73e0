"""ferlctl ingest as a user runs it: units, salvage, bad input, usage errors, help."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ferlctl.recordings.writers import Session, write_mcap, write_ros1
from tests.conftest import assert_user_error, run_cli
from tests.recordings.helpers import NAMES, bad_case, joints_by_trace, make_session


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
    assert "skipped damage at byte" in salvaged.stderr
    assert "dropped" in salvaged.stderr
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
    assert "skipped damage" in salvaged.stderr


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
