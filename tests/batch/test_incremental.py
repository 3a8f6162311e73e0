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

    # SEEDS=0 -> 0-1: one ensemble run of N = 2 (GRAIN=ensemble, the default) and the report, nothing
    # else; its seed 0 is the same network, bit for bit, as the run of seed 0 alone
    alone = (runs / "laptop" / "traces-2" / "seed-0" / "weights.safetensors").read_bytes()
    seeds = ferl_commands(make(*base, ros2, "SEEDS=0-1"))
    assert seeds == ["learn-feature laptop/traces-2", "evaluate laptop/report"]
    assert (runs / "laptop" / "traces-2" / "seed-0" / "weights.safetensors").read_bytes() == alone
    report = runs / "laptop" / "report" / "report.json"
    assert '"n": 2' in report.read_text()
    assert ferl_commands(make(*base, ros2, "SEEDS=0-1")) == []
    # one run per seed (GRAIN=seed, a cluster's unit): a new seed trains alone
    assert ferl_commands(make(*base, ros2, "SEEDS=0-2", "GRAIN=seed")) == [
        "learn-feature traces-2/seed-2",
        "evaluate laptop/report",
    ]
    assert ferl_commands(make(*base, ros2, "SEEDS=0-2")) == []  # the grain is not a parameter of the numbers

    # another recording of the same traces: ingest and everything after it, but not the test set
    # (make -n records no parameter, so the real run afterwards still sees the ros2 stamp)
    dry = ferl_commands(make("-n", *base, f"RECORDING={DATA}/ros1/laptop", "SEEDS=0-2"))
    assert dry == [
        "ingest laptop/traces.parquet",
        "states laptop/states.parquet",
        "learn-feature laptop/traces-2",
        "evaluate laptop/report",
    ]
    assert "Nothing to be done" in make(*base, ros2, "SEEDS=0-2")
