"""Integrity: a replacement killed at any instant leaves the old or the new output whole, and a flipped bit
in a Parquet artefact or in a feature's weights is refused (or provably not read)."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from ferlctl.artefacts import provenance, read_table, write_table
from ferlctl.errors import ArtefactError

FILES = 200
#: A child that replaces one folder artefact over and over, generation after generation, each folder whole.
WRITER = f"""
import sys
from pathlib import Path
from ferlctl.artefacts import atomic_directory
target = Path(sys.argv[1])
generation = 1
print("ready", flush=True)
while True:
    with atomic_directory(target) as tmp:
        for i in range({FILES}):
            (tmp / f"part-{{i}}").write_text(str(generation))
        (tmp / "feature.json").write_text('{{"schema": "ferlctl.test-folder"}}')
    generation += 1
"""


def whole_generation(folder: Path) -> int:
    """The generation a folder holds, asserting it is complete and of one generation."""
    assert (folder / "feature.json").is_file(), sorted(p.name for p in folder.parent.iterdir())
    values = {(folder / f"part-{i}").read_text() for i in range(FILES)}
    assert len(values) == 1, values
    return int(values.pop())


def test_a_replacement_killed_at_random_instants_leaves_one_whole_output(tmp_path: Path) -> None:
    from ferlctl.outputs import claim_output

    target = tmp_path / "feature"
    target.mkdir()
    for i in range(FILES):
        (target / f"part-{i}").write_text("0")
    (target / "feature.json").write_text('{"schema": "ferlctl.test-folder"}')
    rng = random.Random(2026)
    in_window = 0
    for kill in range(30):
        child = subprocess.Popen([sys.executable, "-c", WRITER, str(target)], stdout=subprocess.PIPE, text=True)
        assert child.stdout is not None
        assert child.stdout.readline() == "ready\n"
        if kill % 2:  # right after the old output was set aside: the instant that lost both before
            for _ in range(10**6):
                if any(name.endswith(".aside") for name in os.listdir(tmp_path)):
                    break
        for _ in range(rng.randrange(0, 40 if kill % 2 else 400)):  # a seeded number of further looks
            entries = os.listdir(tmp_path)
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
        entries = os.listdir(tmp_path)
        in_window += any(name.endswith(".aside") for name in entries)
        claim_output(target, "ferlctl.test-folder", [])  # the next run: restores or clears what the writer left
        whole_generation(target)
        assert os.listdir(tmp_path) == ["feature"], entries
    assert in_window > 0  # some kills landed between setting the old one aside and deleting it


def pairs_like(rows: int = 500) -> tuple[pa.Table, dict[str, object]]:
    """A pairs artefact of random numbers (its schema is small), big enough for many pages."""
    rng = np.random.default_rng(0)
    joints = [f"q{j}" for j in range(3)]
    table = pa.table(
        {
            "pair": pa.array(np.arange(rows, dtype=np.int32)),
            **{f"{end}.{j}": pa.array(rng.uniform(-1, 1, rows)) for end in ("start", "goal") for j in joints},
            "distance": pa.array(rng.uniform(0, 1, rows)),
        }
    )
    entry = {
        "schema": "ferlctl.pairs",
        "schema_version": 1,
        "joints": joints,
        "units": "rad",
        "count": rows,
        "convention": "test",
    }
    return table, {"pairs": entry, "provenance": provenance("pairs", [], {})}


def flip(path: Path, bit: int) -> None:
    data = bytearray(path.read_bytes())
    data[bit // 8] ^= 1 << (bit % 8)
    path.write_bytes(bytes(data))


def test_a_flipped_bit_in_a_parquet_artefact_is_refused_or_not_read(tmp_path: Path) -> None:
    table, meta = pairs_like()
    original = tmp_path / "s.parquet"
    write_table(original, table, meta)
    reference, reference_meta = read_table(original, "pairs", "pairs")
    size = original.stat().st_size
    rng = random.Random(31)
    refusals: list[str] = []
    for n in range(200):
        copy = tmp_path / f"flip-{n}.parquet"
        copy.write_bytes(original.read_bytes())
        flip(copy, rng.randrange(size * 8))
        try:
            got, got_meta = read_table(copy, "pairs", "pairs")
        except ArtefactError as err:
            refusals.append(str(err))
            continue
        assert got.equals(reference), n  # else the bit was in bytes nobody reads
        assert got_meta == reference_meta, n
    assert all(text.startswith(f"{tmp_path}/flip-") and "\n" not in text for text in refusals)
    refused = len(refusals)
    assert refused > 150, refused


@pytest.fixture(scope="module")
def feature(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real FEATURE_DIR learned by the CLI (1 epoch)."""
    from tests.cli.conftest import BAG
    from tests.conftest import run_cli

    tmp = tmp_path_factory.mktemp("feature")
    assert run_cli("ingest", BAG, "-o", tmp / "t.parquet").code == 0
    assert run_cli("states", tmp / "t.parquet", "-o", tmp / "s.parquet").code == 0
    learn = ("learn-feature", tmp / "s.parquet", "--subspace", "positions", "--epochs", "1", "-o", tmp / "f")
    assert run_cli(*learn).code == 0
    return tmp / "f"


def test_a_flipped_bit_in_a_features_weights_is_refused(feature: Path, tmp_path: Path) -> None:
    from ferlctl.features.store import WEIGHTS_FILE, load_feature

    document = json.loads((feature / "feature.json").read_text())
    assert len(document["weights_sha256"]) == 64
    load_feature(feature)
    size = (feature / WEIGHTS_FILE).stat().st_size
    rng = random.Random(7)
    for n in range(40):
        copy = tmp_path / f"f{n}"
        copy.mkdir()
        (copy / "feature.json").write_bytes((feature / "feature.json").read_bytes())
        (copy / WEIGHTS_FILE).write_bytes((feature / WEIGHTS_FILE).read_bytes())
        flip(copy / WEIGHTS_FILE, rng.randrange(size * 8))
        with pytest.raises(ArtefactError, match=WEIGHTS_FILE):
            load_feature(copy)
