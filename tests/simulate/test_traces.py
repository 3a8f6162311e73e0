"""The simulated teacher: real recordings that ingest reads, deterministic per seed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from ferlctl.groundtruth import BUILTIN
from ferlctl.kinematics.layout import RawStateBuilder
from ferlctl.kinematics.model import RobotModel
from tests.conftest import run_cli
from tests.evaluate.helpers import SCENE


@pytest.mark.parametrize(
    "fmt", [pytest.param("ros1", marks=pytest.mark.slow), pytest.param("ros2", marks=pytest.mark.slow), "mcap"]
)
def test_simulated_teacher_writes_recordings_ingest_reads(tmp_path: Path, fmt: str) -> None:
    out = tmp_path / ("sim.bag" if fmt == "ros1" else "sim" if fmt == "ros2" else "sim.mcap")
    result = run_cli(
        "simulate", "traces", "--gt", "laptop", "--scene", SCENE, "-n", "4", "--format", fmt, "--seed", "5", "-o", out
    )
    assert result.code == 0, result.stderr
    traces = tmp_path / "t.parquet"
    ingested = run_cli("ingest", out, "--scene", SCENE, "-o", traces)
    assert ingested.code == 0, ingested.stderr
    meta = json.loads(pq.read_table(traces).schema.metadata[b"ferlctl.dataset"])
    assert meta["order"] == "decreasing"
    assert meta["order_source"] == "annotations"
    assert meta["trace_count"] == 4
    states = tmp_path / "s.parquet"
    assert run_cli("states", traces, "-o", states).code == 0
    table = pq.read_table(states).to_pandas()
    layout = RawStateBuilder(RobotModel.load(), ["human", "laptop"]).layout
    for _, trace in table.groupby("trace"):
        value = BUILTIN["laptop"](torch.tensor(trace[layout.columns].to_numpy()), layout).numpy()
        assert value[0] > 0.7 * 0.3  # starts where the feature is high (bump height 0.3)
        assert value[-1] < 0.05 * 0.3  # ends near 0
        assert np.mean(np.diff(value) <= 1e-9) > 0.8  # mostly monotonic, with a few human slips


def test_simulation_is_deterministic(tmp_path: Path) -> None:
    for name in ("a.mcap", "b.mcap"):
        assert (
            run_cli("simulate", "traces", "--gt", "coffee", "-n", "3", "--seed", "2", "-o", tmp_path / name).code == 0
        )
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()
    from mcap.reader import make_reader

    with (tmp_path / "a.mcap").open("rb") as handle:
        (record,) = [m for m in make_reader(handle).iter_metadata() if m.name == "ferlctl"]
    assert record.metadata["ground_truth"] == "coffee"
    assert record.metadata["seed"] == "2"


def test_moved_objects_reach_the_states_through_the_annotations(tmp_path: Path) -> None:
    from ferlctl.kinematics.states import build_states
    from ferlctl.recordings import IngestOptions, ingest
    from ferlctl.scene import load_scene
    from ferlctl.simulate.traces import simulate_recording

    scene_file = tmp_path / "moving.yaml"
    scene_file.write_text(
        "objects:\n  human: [-0.2, -0.5, 0.6]\n  laptop: [-0.8, 0.0, 0.0]\n"
        "per_trace:\n  laptop:\n    x: [-0.8, -0.5]\n    y: [-0.3, 0.3]\n"
    )
    scene = load_scene(scene_file)
    model = RobotModel.load()
    recording = simulate_recording(tmp_path / "sim.mcap", model, scene, "laptop", 4, seed=1)
    laptops = [o["laptop"] for o in recording.objects]
    assert len(set(laptops)) == 4
    assert all(-0.8 <= x <= -0.5 and -0.3 <= y <= 0.3 for x, y, _ in laptops)
    # ingest with the scene file a lab would pass: the annotations' positions win, trace by trace
    result = ingest([recording.path], IngestOptions(scene=scene))
    meta = {"dataset": result.dataset, "traces": result.traces}
    states = build_states(result.table, meta, model, scene, where="sim")
    table = states.table.to_pandas()
    layout = RawStateBuilder(model, ["human", "laptop"]).layout
    for k, trace in table.groupby("trace"):
        laptop = trace[["laptop.x", "laptop.y", "laptop.z"]].to_numpy()
        assert (laptop == np.array(laptops[int(k)])).all()
        assert (trace["human.x"] == -0.2).all()
        value = BUILTIN["laptop"](torch.tensor(trace[layout.columns].to_numpy()), layout).numpy()
        assert value[0] > 0.8 * 0.3  # starts above its own laptop, wherever it stands
        assert value[-1] < 0.05 * 0.3


def test_the_teacher_leaves_the_laptop_in_every_direction_not_only_sideways() -> None:
    from ferlctl.simulate.traces import TeacherStyle, simulate_traces
    from ferlctl.vocabulary import Moves

    model = RobotModel.load()
    objects = {"human": (-0.2, -0.5, 0.6), "laptop": (-0.8, 0.0, 0.0)}
    builder = RawStateBuilder(model, list(objects))
    xy = [builder.layout.columns.index(f"{model.ee_frame}.{a}") for a in "xy"]

    def exits(moves: Moves) -> np.ndarray:
        traces = simulate_traces(model, objects, "laptop", 10, seed=0, style=TeacherStyle(moves=moves))
        ends = [builder.build(t[[0, -1]], np.array(list(objects.values())))[:, xy] for t in traces]
        return np.array([end[1] - end[0] for end in ends])

    # a hand moves the EE away radially; steepest descent in joint angles swings the base: sideways only
    toward_base = [int(np.sum(np.abs(d[:, 0]) > np.abs(d[:, 1]))) for d in (exits(Moves.task), exits(Moves.joint))]
    assert toward_base[0] >= 4  # 6 of 10 for this seed
    assert toward_base[1] <= 1  # 1 of 10


def test_the_teacher_starts_where_it_is_asked_and_rates_its_traces() -> None:
    """Each trace begins at its start; where the feature is already 0 the person still moves (3 states, rated 0)."""
    from ferlctl.scene import load_scene
    from ferlctl.simulate.traces import TeacherStyle, rate_traces, simulate_traces

    model, objects = RobotModel.load(), load_scene(SCENE).objects
    style = TeacherStyle(min_steps=2, candidates=2048)
    builder = RawStateBuilder(model, list(objects))
    q = np.random.default_rng(3).uniform(0, 2 * np.pi, (400, 7))
    obj = torch.tensor([objects[n] for n in objects])
    value = BUILTIN["laptop"](builder(torch.as_tensor(q), obj), builder.layout).numpy()
    starts = q[[int(np.argmax(value)), int(np.argmin(value))]]  # one near the laptop, one where laptop is 0
    traces = simulate_traces(model, objects, "laptop", 0, seed=1, style=style, starts=starts)
    assert [t[0].tolist() for t in traces] == starts.tolist()
    assert len(traces[0]) > 3
    assert len(traces[1]) == 3
    assert np.linalg.norm(np.diff(traces[1], axis=0), axis=1).min() > 1e-3  # moves: ingest's trimming keeps it
    (high, end), (zero, zero_end) = rate_traces(model, objects, "laptop", traces, seed=1, style=style)
    assert high >= 0.5
    assert end == 0.0
    assert zero == zero_end == 0.0
    assert high * 10 == round(high * 10)  # the paper's 0-10 scale
