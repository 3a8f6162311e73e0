"""ferlctl suggest-starts and simulate traces --starts on the small real chain: picks, figure, reruns, errors."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from ferlctl.artefacts import provenance, write_table
from ferlctl.evaluate import testset
from ferlctl.features.store import load_features
from ferlctl.features.suggest import normalised_values, read_starts
from ferlctl.features.traces import training_traces
from ferlctl.kinematics.model import RobotModel
from ferlctl.kinematics.states import read_states
from ferlctl.outputs import artefact_kind
from ferlctl.recordings import IngestOptions, ingest
from ferlctl.scene import load_scene
from ferlctl.simulate.traces import simulate_recording
from tests.cli.conftest import SCENE
from tests.conftest import assert_user_error, run_cli, validate_artefact


@pytest.fixture(scope="module")
def candidates(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """What `ferlctl testset --above-table -n 300` writes, made in-process (the CLI is tested elsewhere)."""
    path = tmp_path_factory.mktemp("candidates") / "candidates.parquet"
    drawn = testset.testset_states(RobotModel.load(), load_scene(SCENE).objects, 300, seed=4, above_table=True)
    write_table(path, drawn.table, {**drawn.metadata, "provenance": provenance("testset", [], {})})
    return path


def test_suggested_starts_are_ranked_drawn_and_taught_from(
    chain: dict[str, Path], candidates: Path, tmp_path: Path
) -> None:
    out = tmp_path / "starts.parquet"
    args = ("suggest-starts", chain["ensemble"], "--candidates", candidates, "-k", "3", "-o", out)
    result = run_cli(*args)
    assert result.code == 0, result.stderr
    doc = validate_artefact(out, "starts.schema.json")
    table = pq.read_table(out).to_pandas()
    assert list(table["rank"]) == [1, 2, 3]
    assert table["candidate"].nunique() == 3
    taught = np.concatenate(training_traces(load_features([chain["ensemble"]])[0]) or [])
    assert len(taught) == doc["starts"]["away_from_traces"]["states"]  # type: ignore[index]  # the members' traces, once each
    best_path = tmp_path / "best.parquet"
    best = run_cli(*args[:-2], "--anywhere", "-o", best_path)
    assert best.code == 0, best.stderr
    anywhere = validate_artefact(best_path, "starts.schema.json")
    assert anywhere["starts"]["away_from_traces"] is None  # type: ignore[index]
    assert pq.read_table(best_path).column("score")[0].as_py() == anywhere["starts"]["scores"]["score"]["max"]  # type: ignore[index]

    def gap(path: Path) -> float:  # the first pick's distance to the nearest training state
        first = pq.read_table(path).to_pandas()[["ee.x", "ee.y", "ee.z"]].to_numpy()[0]
        return float(np.linalg.norm(taught - first, axis=1).min())

    assert gap(out) >= gap(best_path)
    assert "farthest from the ensemble's training traces first" in (tmp_path / "starts.html").read_text()
    assert "the best first" in best_path.with_suffix(".html").read_text()
    assert "data:image/png;base64," in (tmp_path / "starts.html").read_text()
    assert artefact_kind(tmp_path / "starts.html") == "ferlctl.starts-figure"  # so a rerun may replace it
    recording = tmp_path / "asked.mcap"  # what `simulate traces --starts OUT -n 2` does (the CLI: the slow test)
    model, scene = RobotModel.load(), load_scene(SCENE)
    simulate_recording(recording, model, scene, "laptop", 2, seed=0, starts=read_starts(out, model.joint_names, 2))
    traces = ingest([recording], IngestOptions(scene=scene))
    assert len(traces.traces) == 2
    assert all(0 <= t["start_label"] <= 1 and t["end_label"] == 0 for t in traces.traces)  # rated by the teacher
    frame = traces.table.to_pandas()
    joints = list(traces.dataset["joints"])
    first = frame[(frame.trace == 1) & (frame.step == 0)][joints].to_numpy()
    assert first == pytest.approx(table[joints].iloc[[1]].to_numpy())  # rank 2 starts trace 1


def test_ensembles_on_other_inputs_join_one_committee(chain: dict[str, Path], candidates: Path, tmp_path: Path) -> None:
    other = tmp_path / "ee"  # the same traces, another subspace
    learn = ("--subspace", "ee_position", "--epochs", "2", "--seeds", "0-1", "-o", other)
    assert run_cli("learn-feature", chain["states"], *learn).code == 0
    out = tmp_path / "both.parquet"
    result = run_cli("suggest-starts", chain["ensemble"], other, "--candidates", candidates, "-k", "2", "-o", out)
    assert result.code == 0, result.stderr
    committee = validate_artefact(out, "starts.schema.json")
    assert len(committee["starts"]["members"]) == 4  # type: ignore[index]
    assert {Path(i["path"]) for i in committee["provenance"]["inputs"]} == {chain["ensemble"], other, candidates}  # type: ignore[index]
    taught = training_traces(load_features([chain["ensemble"]])[0]) or []
    assert committee["starts"]["away_from_traces"] == {"states": sum(map(len, taught))}  # type: ignore[index]  # once
    picks = pq.read_table(out).to_pandas()
    alone = normalised_values(load_features([chain["ensemble"]]), read_states(candidates)).std(axis=0)
    assert not np.allclose(picks["disagreement"], alone[picks["candidate"]])  # the other inputs' members count
    twice = ("suggest-starts", chain["ensemble"], chain["ensemble"] / "seed-0", "--candidates", candidates)
    assert_user_error(run_cli(*twice, "-o", tmp_path / "twice.parquet"), 1, "seed-0", "named twice")


@pytest.mark.slow
def test_reruns_and_bad_requests(chain: dict[str, Path], candidates: Path, tmp_path: Path) -> None:
    out = tmp_path / "s.parquet"
    args = ("suggest-starts", chain["ensemble"], "--candidates", candidates, "-k", "2", "-o", out)
    assert run_cli(*args).code == 0
    again = run_cli(*args)  # both outputs are ferlctl's own: replaced
    assert again.code == 0
    assert "replaced the existing" in again.stderr, again.stderr
    taught = run_cli(
        "simulate", "traces", "--gt", "laptop", "--scene", SCENE, "--starts", out, "-o", tmp_path / "a.mcap"
    )
    assert taught.code == 0, taught.stderr
    assert "2 simulated laptop traces" in taught.stdout
    assert "start and end rated" in taught.stdout
    out.unlink()
    (tmp_path / "s.html").unlink()

    moved = tmp_path / "moved"  # an ensemble whose training states are no longer where it read them
    shutil.copytree(chain["ensemble"], moved)
    for document in moved.glob("seed-*/feature.json"):
        feature = json.loads(document.read_text())
        feature["provenance"]["inputs"][0]["path"] = str(tmp_path / "gone.parquet")
        document.write_text(json.dumps(feature))
    away = run_cli("suggest-starts", moved, "--candidates", candidates, "-o", tmp_path / "m.parquet")
    assert away.code == 0, away.stderr
    assert "spread from each other only" in away.stdout
    assert validate_artefact(tmp_path / "m.parquet", "starts.schema.json")["starts"]["away_from_traces"] is None  # type: ignore[index]

    member = chain["ensemble"] / "seed-0"
    single = run_cli("suggest-starts", member, "--candidates", candidates, "-o", out)
    assert_user_error(single, 1, "cannot disagree with itself", "--seeds")
    too_many = run_cli("suggest-starts", chain["ensemble"], "--candidates", candidates, "-k", "301", "-o", out)
    assert_user_error(too_many, 2, "-k 301", "300 candidate states")
    pq.write_table(pa.table({"x": [1.0]}), tmp_path / "plain.parquet")
    simulate = ("simulate", "traces", "--gt", "laptop", "--scene", SCENE, "-o", tmp_path / "r.mcap", "--starts")
    assert_user_error(run_cli(*simulate, tmp_path / "plain.parquet"), 1, "plain.parquet", "not a ferlctl starts")
    assert_user_error(run_cli(*simulate, candidates, "-n", "301"), 2, "-n 301", "choose between 1 and 300")
    assert not [p.name for p in (out, tmp_path / "s.html", tmp_path / "r.mcap") if p.exists()]
