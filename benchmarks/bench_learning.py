"""FERL feature learning on the real traces of ../shared/data/ferl (skipped when absent).

Per feature at 10 traces with the paper's hyper-parameters (batch 32, 100 epochs): training time
beside the authors' code (about 11 s per 1,000 tuples here: a per-sample Dataset and DataLoader),
an ensemble of 10 seeds, threads, how often subspace selection picks the subspace the ground
truth lives in, and MSE_norm beside the authors' figures.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from ferlctl.evaluate.metrics import score_feature
from ferlctl.evaluate.testset import make_testset
from ferlctl.features import LearnOptions, StatesData, learn_features, load_feature, select_subspaces, write_features
from ferlctl.features.learn import choose_traces
from ferlctl.groundtruth import SUBSPACE_OF, evaluate_gt
from ferlctl.kinematics.model import RobotModel
from ferlctl.kinematics.states import read_states

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "ferl"
FEATURES = {  # recording set -> (ground truth, scene, authors' MSE_norm at 10 traces)
    "laptop": ("laptop", "laptop.yaml", 0.006),
    "coffee": ("coffee", "laptop.yaml", 0.052),
    "proxemics": ("proxemics", "laptop.yaml", 0.089),
    "betweenobjects": ("between_objects", "between_objects.yaml", 0.81),
}
AUTHORS_SECONDS_PER_1000_TUPLES = 11.0


def _states(tmp: Path, feature: str, scene: str) -> StatesData:
    traces, states = tmp / f"{feature}.traces.parquet", tmp / f"{feature}.states.parquet"
    cli = [sys.executable, "-m", "ferlctl"]
    subprocess.run(
        [
            *cli,
            "ingest",
            str(SHARED / "ros2" / feature),
            "--scene",
            str(ROOT / "examples/scenes" / scene),
            "-o",
            str(traces),
        ],
        check=True,
        capture_output=True,
    )
    subprocess.run([*cli, "states", str(traces), "-o", str(states)], check=True, capture_output=True)
    return StatesData.from_states(read_states(states))


def _mse_norm(data: StatesData, options: LearnOptions, gt: str, tmp: Path, *, clip: bool) -> tuple[float, float]:
    objects = {n: tuple(v) for n, v in data.meta["traces"][0]["objects"].items()}
    test_x, layout = make_testset(RobotModel.load(), objects, 10_000, seed=0)
    truth = evaluate_gt(gt, torch.as_tensor(test_x), layout)
    above = torch.as_tensor(test_x[:, layout.columns.index(f"{layout.ee_frame}.z")] > 0)
    values = []
    for feature in learn_features(data, options):
        path = tmp / f"{gt}-{feature.member.seed}-{feature.groups[0]}"
        write_features(path, [feature], data, options, 1, {"ferlctl_version": "bench"})
        loaded = load_feature(path)
        idx = [layout.columns.index(c) for c in loaded.columns]
        values.append(
            score_feature(loaded, torch.as_tensor(test_x[:, idx]), truth, above, clip=clip)["all"]["mse_norm"]
        )
    return float(np.mean(values)), float(np.std(values, ddof=1) / np.sqrt(len(values)))


def run() -> None:
    """Print the learning figures."""
    if not (SHARED / "ros2").is_dir():
        print("skipped: ../shared/data/ferl is not present")
        return
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        datasets = {f: _states(tmp, f, scene) for f, (_, scene, _) in FEATURES.items()}
        print(f"{'feature':<16}{'tuples':>8}{'ferlctl':>10}{'authors (est.)':>16}{'speed-up':>10}")
        for name, data in datasets.items():
            options = LearnOptions(subspace=[SUBSPACE_OF[FEATURES[name][0]]], traces=10, seeds=(0,))
            start = time.perf_counter()
            (learned,) = learn_features(data, options)
            seconds = time.perf_counter() - start
            authors = len(learned.tuples) / 1000 * AUTHORS_SECONDS_PER_1000_TUPLES
            print(f"{name:<16}{len(learned.tuples):>8}{seconds:>9.2f}s{authors:>15.0f}s{authors / seconds:>9.0f}x")
        laptop = datasets["laptop"]
        for threads in (1, 2):
            torch.set_num_threads(threads)
            start = time.perf_counter()
            learn_features(laptop, LearnOptions(subspace=["positions"], traces=10, seeds=(0,)))
            print(f"laptop, 1 seed, {threads} thread(s): {time.perf_counter() - start:.2f} s")
        same = choose_traces(laptop, LearnOptions(traces=10), 0)
        for threads in (1, 2):
            torch.set_num_threads(threads)
            start = time.perf_counter()
            learn_features(laptop, LearnOptions(subspace=["positions"], trace_ids=same, seeds=tuple(range(10))))
            print(
                f"laptop, ensemble of 10 seeds on the same 10 traces, {threads} thread(s): "
                f"{time.perf_counter() - start:.2f} s"
            )
        start = time.perf_counter()
        learn_features(laptop, LearnOptions(subspace=["positions"], traces=10, seeds=tuple(range(10))))
        print(f"laptop, ensemble of 10 seeds, each its own 10 traces, 2 threads: {time.perf_counter() - start:.2f} s")
        torch.set_num_threads(1)
        for folds in (1, 2):
            label = "the paper's single split" if folds == 1 else "both halves held out in turn (default)"
            print(f"\nsubspace selection at 10 traces, 10 seeds, {label}: picks of the ground truth's subspace")
            total = 0
            for name, data in datasets.items():
                options = LearnOptions(traces=10, seeds=tuple(range(10)), selection_folds=folds)
                picks = select_subspaces(data, {s: choose_traces(data, options, s) for s in options.seeds}, options)
                right = sum(p.chosen == SUBSPACE_OF[FEATURES[name][0]] for p in picks)
                total += right
                print(f"  {name:<16}{right}/10 ({SUBSPACE_OF[FEATURES[name][0]]})")
            print(f"  overall {total}/40 ({total / 40:.0%}; the paper reports about 85%)")
        print("\nMSE_norm at 10 traces, 3 seeds, 10,000 uniform test states (mean +- s.e.)")
        print(f"{'feature':<16}{'known subspace':>18}{'clipped':>18}{'auto subspace':>18}{'authors':>10}")
        for name, data in datasets.items():
            gt, _, authors = FEATURES[name]
            known = LearnOptions(subspace=[SUBSPACE_OF[gt]], traces=10, seeds=(0, 1, 2))
            auto = LearnOptions(traces=10, seeds=(0, 1, 2))
            a = _mse_norm(data, known, gt, tmp, clip=False)
            c = _mse_norm(data, known, gt, tmp, clip=True)
            s = _mse_norm(data, auto, gt, tmp, clip=False)
            print(
                f"{name:<16}{a[0]:>10.3f} +- {a[1]:.3f}{c[0]:>10.3f} +- {c[1]:.3f}{s[0]:>10.3f} +- {s[1]:.3f}"
                f"{authors:>10.3f}"
            )
