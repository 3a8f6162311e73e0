"""FERL feature learning on the real traces of ../shared/data/ferl (skipped when absent).

Speed on the laptop traces at 10 traces with the paper's hyper-parameters (batch 32, 100 epochs),
beside the plain PyTorch loop of :mod:`benchmarks.plain_loop` on the same tuples (timed over 2
epochs for one feature and 1 epoch per ensemble member, scaled to 100: an epoch costs the same
throughout): one feature's training in-process, and whole ``ferlctl`` processes for one feature and
for the 10-seed ensemble, which include starting Python, importing torch and (the ensemble)
selecting the subspace, none of which the baseline pays. The other features train at the same
rate per tuple, so they are left out of the speed rows. Then quality: how often automatic subspace
selection picks the ground truth's subspace, and MSE_norm at 10 traces (3 seeds, known subspace)
beside the paper's figures (reported there, not measured here).
"""

from __future__ import annotations

import itertools
import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.plain_loop import seconds_per_epoch
from benchmarks.table import Row
from ferlctl import runtime
from ferlctl.artefacts import provenance
from ferlctl.evaluate.metrics import score_feature
from ferlctl.evaluate.testset import make_testset
from ferlctl.features import LearnOptions, StatesData, learn_features, load_feature, select_subspaces, write_features
from ferlctl.features.learn import choose_traces
from ferlctl.features.options import DEFAULT_CANDIDATES
from ferlctl.features.tuples import build_tuples
from ferlctl.groundtruth import SUBSPACE_OF, evaluate_gt, in_subspace
from ferlctl.kinematics.model import RobotModel
from ferlctl.kinematics.states import read_states

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "ferl"
FEATURES = {  # recording set -> (ground truth, scene, the paper's MSE_norm at 10 traces)
    "laptop": ("laptop", "laptop.yaml", 0.006),
    "coffee": ("coffee", "laptop.yaml", 0.052),
    "proxemics": ("proxemics", "laptop.yaml", 0.089),
    "betweenobjects": ("between_objects", "between_objects.yaml", 0.81),
}
CLI = [sys.executable, "-m", "ferlctl"]
WRAPPED = [sys.executable, "-m", "benchmarks.critical_path"]
BASELINE = "plain PyTorch loop (DataLoader + Adam), same tuples"
PAPER_PICKS = "paper, 36-D study (reported)"
PAPER_CANDIDATES: tuple[tuple[str, ...], ...] = (("positions",), ("ee_rotation",))
PAPER_MSE = "paper, authors' code (reported, unclipped)"


def _states(tmp: Path, feature: str, scene: str) -> Path:
    traces, states = tmp / f"{feature}.traces.parquet", tmp / f"{feature}.states.parquet"
    recording = str(SHARED / "ros2" / feature)
    subprocess.run(
        [*CLI, "ingest", recording, "--scene", str(ROOT / "examples/scenes" / scene), "-o", str(traces)],
        check=True,
        capture_output=True,
    )
    subprocess.run([*CLI, "states", str(traces), "-o", str(states)], check=True, capture_output=True)
    return states


def _process(*args: object) -> dict[str, float]:
    """Wall, CPU and CPU critical path (see :mod:`benchmarks.critical_path`) of one ferlctl command."""
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.json"
        start = time.perf_counter()
        done = subprocess.run([*WRAPPED, report, *map(str, args)], check=False, capture_output=True, cwd=ROOT)
        wall = time.perf_counter() - start
        if done.returncode:
            raise RuntimeError(done.stderr.decode())
        return {**json.loads(report.read_text()), "wall": wall}


def _plain(data: StatesData, seed: int, options: LearnOptions, epochs: int) -> float:
    """Seconds of the plain loop for the full epochs, timed over ``epochs``."""
    _, x = data.columns(list(options.subspace or ["positions"]))
    specs = data.specs(choose_traces(data, options, seed))
    tuples = build_tuples(specs, data.order, repeat=options.repeat, weight=options.equivalence_weight)
    return seconds_per_epoch(x, tuples, options.config, epochs, seed) * options.config.epochs


def _matmul_rate(members: int, units: int) -> float:
    """FLOP/s of one core on the training's largest kernel: ``members`` stacked (2B x units) @ (units x units)."""
    rows = 64  # a batch of 32 tuples is 64 states
    a, b = torch.randn(members, rows, units), torch.randn(members, units, units)
    best = math.inf
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(200):
            torch.bmm(a, b)
        best = min(best, (time.perf_counter() - start) / 200)
    return 2 * members * rows * units * units / best


def _floor(inputs: int, tuples: list[int], options: LearnOptions) -> tuple[float, float, float]:
    """(seconds, FLOP, FLOP/s per core): the ensemble's multiply-adds at this machine's matmul rate on every core.

    Per member and step of 2B rows: forward and weight gradients of every layer, and the input gradient
    of every layer but the first.
    """
    config, rows = options.config, 2 * options.config.batch
    widths = [inputs] + [config.units] * config.layers + [1]
    layer = [fan_in * fan_out for fan_in, fan_out in itertools.pairwise(widths)]
    per_step = 2 * rows * (2 * sum(layer) + sum(layer[1:]))
    flop = sum(math.ceil(n / config.batch) for n in tuples) * config.epochs * per_step
    rate = _matmul_rate(len(tuples), config.units)
    return flop / (rate * runtime.cores()), flop, rate


def _import_seconds() -> float:
    """CPU seconds a Python process spends importing torch (beyond starting Python), best of 3."""

    def cpu(code: str) -> float:
        start = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, "-c", code], check=True)
        end = resource.getrusage(resource.RUSAGE_CHILDREN)
        return end.ru_utime + end.ru_stime - start.ru_utime - start.ru_stime

    return min(cpu("import torch") - cpu("pass") for _ in range(3))


def _one_floor(laptop: StatesData, options: LearnOptions, tuples: int) -> Row:
    """What one feature cannot go below on one core: importing torch, and its final network's multiply-adds
    (sequential steps: one network, one core) at this machine's matmul rate; selection and the check add to it."""
    _, x = laptop.columns(["positions"])
    seconds, flop, rate = _floor(x.shape[1], [tuples], options)
    importing = _import_seconds()
    seconds *= runtime.cores()  # one network's steps run on one core
    figure = "learn-feature laptop, 10 traces, 1 seed: floor (import torch + the final network's arithmetic)"
    note = f"import {importing:.2f} s + {flop / 1e9:.0f} GFLOP at {rate / 1e9:.1f} GFLOP/s, one core ({seconds:.2f} s)"
    return Row("learning", figure, importing + seconds, "s", note=note)


def _speed(laptop: StatesData, states: Path, tmp: Path) -> list[Row]:
    """Laptop at 10 traces: one feature's training, whole processes for one feature and the 10-seed ensemble."""
    options = LearnOptions(subspace=["positions"], traces=10, seeds=(0,))
    plain_one = _plain(laptop, 0, options, 2)
    start = time.process_time()
    (learned,) = learn_features(laptop, options)
    training = time.process_time() - start
    figure = f"learn-feature laptop, 10 traces, 1 seed: training ({len(learned.tuples):,} tuples)"
    rows = [Row("learning", figure, training, "s", BASELINE, plain_one, "in-process, one thread")]
    rows.append(_one_floor(laptop, options, len(learned.tuples)))
    one_runs: tuple[tuple[str, tuple[object, ...]], ...] = (
        ("defaults (selection, trace check)", ()),
        ("--subspace positions", ("--subspace", "positions")),
    )
    for label, extra in one_runs:
        one = _process("learn-feature", states, "--traces", 10, *extra, "-o", tmp / "one", "--force")
        figure = f"learn-feature laptop, 10 traces, 1 seed, {label}: whole process"
        note = f"CPU critical path; wall {one['wall']:.1f} s"
        rows.append(Row("learning", figure, one["critical"], "s", BASELINE, plain_one, note))
    ensemble = LearnOptions(subspace=["positions"], traces=10, seeds=tuple(range(10)))
    plain_ten = sum(_plain(laptop, seed, ensemble, 1) for seed in ensemble.seeds)
    _, x = laptop.columns(["positions"])
    counts = [len(build_tuples(laptop.specs(choose_traces(laptop, ensemble, s)), laptop.order)) for s in ensemble.seeds]
    seconds, flop, rate = _floor(x.shape[1], counts, ensemble)
    figure = "learn-feature laptop, 10 seeds x 10 traces, positions: the training's arithmetic alone, every core busy"
    note = f"{flop / 1e9:.0f} GFLOP at the matmul rate here, {rate / 1e9:.1f} GFLOP/s per core x {runtime.cores()}"
    rows.append(Row("learning", figure, seconds, "s", note=note))
    base = "plain loop, the 10 members in turn"
    for label, extra in (("a worker per core (default)", ()), ("one process, --jobs 1", ("--jobs", 1))):
        run = _process("learn-feature", states, "--traces", 10, "--seeds", "0-9", *extra, "-o", tmp / "ten", "--force")
        figure = f"learn-feature laptop, 10 seeds x 10 traces: whole process, {label}"
        note = f"with subspace selection (the loop without); CPU {run['cpu']:.1f} s, wall {run['wall']:.1f} s"
        rows.append(Row("learning", figure, run["critical"], "s", base, plain_ten, note))
    return rows


def _mse_norms(data: StatesData, options: LearnOptions, gt: str, tmp: Path) -> dict[str, float]:
    """Mean MSE_norm of the options' seeds on 10,000 uniform test states, unclipped and clipped."""
    objects = {n: tuple(v) for n, v in data.meta["traces"][0]["objects"].items()}
    test_x, layout = make_testset(RobotModel.load(), objects, 10_000, seed=0)
    truth = evaluate_gt(gt, torch.as_tensor(test_x), layout)
    above = torch.as_tensor(test_x[:, layout.columns.index(f"{layout.ee_frame}.z")] > 0)
    values: dict[str, list[float]] = {"unclipped": [], "clipped": []}
    for feature in learn_features(data, options):
        path = tmp / f"{gt}-{feature.member.seed}-{feature.groups[0]}"
        write_features(path, [feature], data, options, 1, provenance("learn-feature", [], {"benchmark": "learning"}))
        loaded = load_feature(path)
        x = torch.as_tensor(test_x[:, [layout.columns.index(c) for c in loaded.columns]])
        for clip, key in ((False, "unclipped"), (True, "clipped")):
            values[key].append(score_feature(loaded, x, truth, above, clip=clip)["all"]["mse_norm"])
    return {key: float(np.mean(v)) for key, v in values.items()}


def _quality(datasets: dict[str, StatesData], tmp: Path) -> list[Row]:
    """Subspace picks (the paper's two candidates, then the defaults; both selection settings) and MSE_norm with
    the known subspace, unclipped and clipped. A pick is right when it is of the ground truth's subspace."""
    rows = []
    settings = (
        (PAPER_CANDIDATES, 1, "the paper's 2 candidates, its single split"),
        (PAPER_CANDIDATES, 2, "the paper's 2 candidates, both halves held out in turn"),
        (DEFAULT_CANDIDATES, 2, "the default candidates and folds"),
    )
    for candidates, folds, label in settings:
        right = 0
        for name, data in datasets.items():
            options = LearnOptions(traces=10, seeds=tuple(range(10)), selection_folds=folds, candidates=candidates)
            picks = select_subspaces(data, {s: choose_traces(data, options, s) for s in options.seeds}, options)
            right += sum(in_subspace(p.chosen, FEATURES[name][0]) for p in picks)
        figure = f"subspace selection picks the ground truth's, 4 features x 10 seeds, {label}"
        rows.append(Row("learning", figure, 100 * right / 40, "%", PAPER_PICKS, 85.0, higher_is_better=True))
    for name, data in datasets.items():
        gt, _, paper = FEATURES[name]
        scores = _mse_norms(data, LearnOptions(subspace=[SUBSPACE_OF[gt]], traces=10, seeds=(0, 1, 2)), gt, tmp)
        for label, value in scores.items():
            figure = f"MSE_norm {name}, 10 traces, 3 seeds, {label}"
            rows.append(Row("learning", figure, value, "", PAPER_MSE, paper, higher_is_better=False))
    return rows


def run() -> list[Row]:
    """The learning rows: speed, then quality."""
    if not (SHARED / "ros2").is_dir():
        print("learning: skipped, ../shared/data/ferl is not present")
        return []
    runtime.set_threads(1)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        paths = {f: _states(tmp, f, scene) for f, (_, scene, _) in FEATURES.items()}
        datasets = {f: StatesData.from_states(read_states(p)) for f, p in paths.items()}
        rows = _speed(datasets["laptop"], paths["laptop"], tmp)
        runtime.set_workers(runtime.ensemble_compute(None, None, 10)[0])  # the quality runs as ferlctl would
        try:
            return rows + _quality(datasets, tmp)
        finally:
            runtime.set_workers(1)
