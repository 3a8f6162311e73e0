"""examples/experiments.mk is incremental in parameters too (issue 13): a rerun does nothing,
SEEDS and RECORDING changes rebuild exactly the targets they affect."""

from __future__ import annotations

import pytest

from .helpers import DATA, ferl_commands, make

pytestmark = [pytest.mark.slow, pytest.mark.shared]


@pytest.mark.skipif(not (DATA / "ros2" / "laptop").is_dir(), reason="needs ../shared/data/ferl")
def test_rerun_seeds_recording(tmp_path):
    runs = tmp_path / "runs"
    base = [
        "-f",
        "examples/experiments.mk",
        f"RUNS={runs}",
        "GT=laptop",
        "TRACES=2",
        "EPOCHS=2",
        "SUBSPACE=positions",
        "TESTSET_N=200",
    ]
    ros2 = f"RECORDING={DATA}/ros2/laptop"
    first = ferl_commands(make(*base, ros2, "SEEDS=0"))
    assert sorted(first) == sorted(
        [
            "ingest laptop/traces.parquet",
            "states laptop/states.parquet",
            "learn-feature traces-2/seed-0",
            "testset laptop/testset.parquet",
            "evaluate laptop/report",
        ]
    )
    again = make(*base, ros2, "SEEDS=0")
    assert "Nothing to be done" in again
    assert not ferl_commands(again)

    # SEEDS=0 -> 0-1: one new training and the report, nothing else
    seeds = ferl_commands(make(*base, ros2, "SEEDS=0-1"))
    assert seeds == ["learn-feature traces-2/seed-1", "evaluate laptop/report"]
    report = runs / "laptop" / "report" / "report.json"
    assert '"n": 2' in report.read_text()
    assert ferl_commands(make(*base, ros2, "SEEDS=0-1")) == []

    # another recording of the same traces: ingest and everything after it, but not the test set
    # (make -n records no parameter, so the real run afterwards still sees the ros2 stamp)
    dry = ferl_commands(make("-n", *base, f"RECORDING={DATA}/ros1/laptop", "SEEDS=0-1"))
    assert dry == [
        "ingest laptop/traces.parquet",
        "states laptop/states.parquet",
        "learn-feature traces-2/seed-0",
        "learn-feature traces-2/seed-1",
        "evaluate laptop/report",
    ]
    assert "Nothing to be done" in make(*base, ros2, "SEEDS=0-1")
