"""Asking for informative traces (issue 14): do suggested starts teach a feature with fewer traces?

Per ground truth and seed, the simulated teacher first gives START traces of its own choosing (the
protocol: diverse starts where the feature is high). Then, in rounds of ROUND traces until TOTAL, an
ensemble of MEMBERS features is trained on the traces so far, ``suggest-starts`` picks the next starts
among CANDIDATES uniform configurations with the end effector above the table, and the teacher gives
traces from there (rating each start and end, as the paper allows for traces that cannot start at 1).
Arms: ``disagreement`` (the ensemble's spread) against ``random`` candidates, with the same teacher
noise, candidates and member seeds in both (common random numbers); plus the teacher's own TOTAL traces.
With COMMITTEE, ensembles on those subspaces are trained on the same traces each round and ask together with
the scored one (``suggest-starts ENSEMBLE OTHER...``).
Every count is scored by the mean raw MSE (clipped to [0, 1]) of the ensemble's members on TEST uniform
test states, the project's evaluation, by default on those with the end effector above the table (SCORE_ON):
below it table's truth (the height) is negative, where no [0, 1] feature can follow, a floor of 0.0116 that
no start can lower. Both subsets are recorded. Each step is the library call behind a ferlctl command
(simulate traces, ingest, states, learn-feature, suggest-starts), through real recordings and artefacts.

Rerun (one torch thread per job; a finished (ground truth, seed) is cached and not recomputed):

    PYTHONPATH=. .venv/bin/python experiments/suggest_study.py -o runs/suggest-study --jobs 2

It writes ``study.json`` (every MSE, per seed and count) and ``study.html`` (MSE vs traces, mean and
standard error over seeds, and the checks of issue 14).
"""

from __future__ import annotations

import argparse
import hashlib
import html
import json
import os
import shutil
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ferlctl.evaluate.pages import shell
from ferlctl.evaluate.pages.figures import img, png, pyplot
from ferlctl.evaluate.pages.markup import bullets, table
from ferlctl.evaluate.pages.numbers import mean_se, number
from ferlctl.evaluate.pages.output import write_page
from ferlctl.features.options import SuggestOptions

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "scenes" / "laptop.yaml"
#: own: the teacher picks each next start itself (a random state where the feature is high); diverse: the
#: teacher's own diverse starts for all N traces at once; the rest: suggest-starts with that score
ARMS = ("own", "diverse", "weighted", "disagreement", "confusion", "optimistic", "random")
SUBSETS = ("all", "above_table")  # score_feature's test-state subsets
CANDIDATE_SEED = 100  # + seed: the candidate starts of a seed, never the test set's draw
TEST_SEED = 0
CHECK_BY = 6  # the issue's check: the baselines' TOTAL-trace MSE reached with at most this many traces


#: settings added after earlier studies ran: at these values they are left out of the cache key, which keeps
#: the earlier results valid
KEYED_ONLY_WHEN_CHANGED = {"committee": ""}
#: suggest-starts settings: the teacher's own starts ignore them
UNUSED_BY_TEACHER = ("pool", "away_from_traces", "committee")


def named_subspaces(text: str) -> dict[str, str]:
    """``table=ee_position,laptop=ee_xy`` as {ground truth: subspace}; ValueError names an item without one."""
    named = {}
    for item in text.split(","):
        gt, equals, subspace = item.partition("=")
        if not (gt and equals and subspace):
            msg = f"{item!r} is not GROUND_TRUTH=SUBSPACE"
            raise ValueError(msg)
        named[gt] = subspace
    return named


@dataclass(frozen=True)
class Config:
    """What the study ran: recorded in study.json and the cache key."""

    gts: tuple[str, ...] = ("laptop", "proxemics", "table")  # cheapest first: table's traces are the longest
    seeds: tuple[int, ...] = tuple(range(10))
    start: int = 2
    round: int = 1
    total: int = 10
    members: int = 5
    epochs: int = 100
    candidates: int = 2000
    test: int = 10_000
    bootstrap: bool = False
    pool: float = SuggestOptions.pool
    away_from_traces: bool = SuggestOptions.away_from_traces  # False: suggest-starts --anywhere (the best first)
    committee: str = ""  # extra subspaces (joined by ,) whose ensembles join the asking one: a committee of inputs
    score_on: str = "above_table"  # or "all": the test states the checks use
    #: the ensembles' input (groups joined by +), or "auto": learn-feature's selection; per ground truth as
    #: "table=ee_position,laptop=ee_xy" (a ground truth not named gets "positions")
    subspace: str = "positions"
    arms: tuple[str, ...] = ARMS

    def subspace_of(self, gt: str) -> str:
        """The asking ensemble's input for one ground truth."""
        return named_subspaces(self.subspace).get(gt, "positions") if "=" in self.subspace else self.subspace

    def key(self, gt: str, seed: int, arm: str) -> str:
        """Cache name of one (ground truth, seed, arm) under the settings the arm uses, so that the baselines are
        shared by studies that vary only suggest-starts' settings."""
        # random candidates never spread from the traces, and one pick a round is the best whatever the pool
        unused_by_random = UNUSED_BY_TEACHER if self.round == 1 else ("away_from_traces", "committee")
        unused = {"own": UNUSED_BY_TEACHER, "diverse": UNUSED_BY_TEACHER, "random": unused_by_random}
        ignored = ("gts", "seeds", "arms", *unused.get(arm, ()))
        fields = {k: v for k, v in asdict(self).items() if k not in ignored}
        fields["subspace"] = self.subspace_of(gt)  # a run per ground truth is the same run however it was asked
        if arm in unused:  # the baselines never ask the (bootstrap) ensemble, and are scored without it
            fields["bootstrap"] = False
        for name, value in KEYED_ONLY_WHEN_CHANGED.items():
            if fields.get(name) == value:
                del fields[name]
        digest = hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:10]
        return f"{gt}-{seed}-{arm}-{digest}.json"


def _learn(recordings: list[Path], work: Path, config: Config, gt: str, test: dict[str, Any]) -> dict[str, Any]:
    """ingest -> states -> learn-feature (an ensemble) -> every member's MSE on the test states.

    With ``bootstrap`` the ensemble that suggests starts trains on resamples, and the MSE is that of a
    second ensemble on all the traces (what a lab would keep).
    """
    from ferlctl.artefacts import provenance, write_table
    from ferlctl.evaluate.metrics import score_feature
    from ferlctl.features import LearnOptions, StatesData, TrainConfig, learn_features, load_features, write_features
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.kinematics.states import build_states, read_states
    from ferlctl.recordings import IngestOptions, ingest
    from ferlctl.scene import load_scene

    scene, model = load_scene(SCENE), RobotModel.load()
    work.mkdir(parents=True, exist_ok=True)
    traces = ingest(recordings, IngestOptions(scene=scene))
    meta = {"dataset": traces.dataset, "traces": traces.traces}
    states = build_states(traces.table, meta, model, scene, where="study")
    states_path = work / "states.parquet"
    write_table(states_path, states.table, {**states.metadata, "provenance": provenance("states", recordings, {})})
    data = StatesData.from_states(read_states(states_path))

    def train(folder: Path, subspace: str, bootstrap: bool) -> Path:
        options = LearnOptions(
            subspace=None if subspace == "auto" else subspace.split("+"),
            seeds=tuple(range(config.members)),
            config=TrainConfig(epochs=config.epochs),
            bootstrap=bootstrap,
        )
        record = provenance("learn-feature", [states_path], {"subspace": subspace, "bootstrap": bootstrap})
        write_features(folder, learn_features(data, options), data, options, 1, record)
        return folder

    ensembles = {
        bootstrap: train(work / f"ensemble{'-bootstrap' if bootstrap else ''}", config.subspace_of(gt), bootstrap)
        for bootstrap in sorted({config.bootstrap, False})
    }
    committee = filter(None, config.committee.split(","))  # members on other inputs
    asking = [ensembles[config.bootstrap]]
    asking += [train(work / f"committee-{k}", subspace, config.bootstrap) for k, subspace in enumerate(committee)]
    x, truth, above, layout = test["x"], test["truth"], test["above"], test["layout"]
    scores = [  # on stored or derived columns (ee_distances)
        score_feature(feature, layout.picker(feature.columns)(x), truth, above, clip=True)
        for feature in load_features([ensembles[False]], clip=True)
    ]
    by_subset = {subset: float(np.mean([s[subset]["mse"] for s in scores])) for subset in SUBSETS}
    members = [s[config.score_on]["mse"] for s in scores]
    labels = [t.get("start_label") for t in data.meta["traces"]]
    return {"asking": asking, "by_subset": by_subset, "members": members, "start_labels": labels}


def _test_set(gt: str, config: Config) -> dict[str, Any]:
    import torch

    from ferlctl.evaluate.testset import make_testset
    from ferlctl.groundtruth import evaluate_gt
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.scene import load_scene

    x, layout = make_testset(RobotModel.load(), load_scene(SCENE).objects, config.test, seed=TEST_SEED)
    states = torch.as_tensor(x)
    truth = evaluate_gt(gt, states, layout)
    above = states[:, layout.columns.index(f"{layout.ee_frame}.z")] > 0
    return {
        "x": states,
        "truth": truth,
        "above": above,
        "layout": layout,
        "mse_zero": {"all": float((truth**2).mean()), "above_table": float((truth[above] ** 2).mean())},
    }


def run_arm(gt: str, seed: int, arm: str, config: Config) -> dict[str, Any]:
    """One ground truth, seed and arm: START traces of the teacher's own, then rounds of asked-for traces."""
    import torch

    from ferlctl.artefacts import provenance, write_table
    from ferlctl.evaluate.testset import testset_states
    from ferlctl.features.options import StartScore
    from ferlctl.features.suggest import read_starts, suggest_starts
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.scene import load_scene
    from ferlctl.simulate.traces import simulate_recording

    torch.set_num_threads(1)
    began = time.process_time()
    scene, model = load_scene(SCENE), RobotModel.load()
    test = _test_set(gt, config)
    work = Path(tempfile.mkdtemp(prefix=f"suggest-{gt}-{seed}-{arm}-"))
    try:
        candidates = work / "candidates.parquet"
        drawn = testset_states(model, scene.objects, config.candidates, seed=CANDIDATE_SEED + seed, above_table=True)
        write_table(candidates, drawn.table, {**drawn.metadata, "provenance": provenance("testset", [], {})})
        recordings = [simulate_recording(work / "start.mcap", model, scene, gt, config.start, seed=seed).path]
        learned = _learn(recordings, work / "start", config, gt, test)
        count = config.start
        members = {str(count): learned["members"]}
        by_subset = {subset: {str(count): learned["by_subset"][subset]} for subset in SUBSETS}
        while count < config.total:
            k = min(config.round, config.total - count)
            recording = work / f"round-{count}.mcap"
            if arm == "diverse":  # the protocol at once: count + k diverse starts, the paper's N-trace study
                recordings = [simulate_recording(recording, model, scene, gt, count + k, seed=seed).path]
            elif arm == "own":
                simulate_recording(recording, model, scene, gt, k, seed=1000 * seed + count)
            else:
                options = SuggestOptions(
                    k=k,
                    score=StartScore(arm),
                    pool=config.pool,
                    seed=1000 * seed + count,
                    away_from_traces=config.away_from_traces,
                )
                suggestion = suggest_starts(learned["asking"], candidates, options, {})
                starts_path = work / f"round-{count}.starts.parquet"
                write_table(starts_path, suggestion.table, suggestion.metadata)
                starts = read_starts(starts_path, model.joint_names)
                simulate_recording(recording, model, scene, gt, k, seed=1000 * seed + count, starts=starts)
            if arm != "diverse":
                recordings.append(recording)
            count += k
            learned = _learn(recordings, work / f"round-{count}", config, gt, test)
            members[str(count)] = learned["members"]
            for subset in SUBSETS:
                by_subset[subset][str(count)] = learned["by_subset"][subset]
        return {
            "gt": gt,
            "seed": seed,
            "arm": arm,
            "mse": by_subset[config.score_on],
            "members": members,
            "by_subset": by_subset,
            "start_labels": learned["start_labels"],
            "mse_zero": test["mse_zero"][config.score_on],
            "mse_zero_by_subset": test["mse_zero"],
            "cpu_s": time.process_time() - began,
        }
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _cached(out: Path, gt: str, seed: int, arm: str, config: Config) -> dict[str, Any]:
    path = out / "cache" / config.key(gt, seed, arm)
    if path.is_file():
        return dict(json.loads(path.read_text()))
    result = run_arm(gt, seed, arm, config)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=1, sort_keys=True))
    os.replace(tmp, path)
    return result


def _mean_se(values: list[float]) -> tuple[float, float]:
    array = np.asarray(values, dtype=float)
    return float(array.mean()), float(array.std(ddof=1) / np.sqrt(len(array))) if len(array) > 1 else 0.0


def _paired(runs: list[dict[str, Any]], baselines: list[dict[str, Any]], count: int) -> float:
    """How many standard errors an arm's MSE lies above the baseline's at a count, paired by seed (the two
    share first traces, teacher noise and candidates): > 2 is worse beyond chance (one-sided, about 5 %)."""
    difference = np.array([a["mse"][str(count)] - b["mse"][str(count)] for a, b in zip(runs, baselines, strict=True)])
    if len(difference) < 2:
        return 0.0
    spread = float(difference.std(ddof=1) / np.sqrt(len(difference)))
    return float(difference.mean()) / spread if spread > 0 else 0.0


def _seed(run: dict[str, Any]) -> int:
    return int(run["seed"])


BASELINES = ("own", "diverse", "random")  # what an asking arm is checked against, when run


def summarise(results: list[dict[str, Any]], config: Config) -> dict[str, Any]:
    """Per ground truth: mean and SE per arm and count, and the checks of issue 14 of every asking arm against
    every baseline: the first count where its mean reaches the baseline's at TOTAL, the counts where it is
    worse than the baseline at the same count, and in how many seeds it is lower."""
    summary: dict[str, Any] = {}
    for gt in config.gts:
        done = [{r["seed"] for r in results if r["gt"] == gt and r["arm"] == arm} for arm in config.arms]
        seeds = set.intersection(*done)  # seeds every arm finished (a partial rerun reports those)
        if not seeds:
            continue
        runs = {
            arm: sorted((r for r in results if r["gt"] == gt and r["arm"] == arm and r["seed"] in seeds), key=_seed)
            for arm in config.arms
        }
        counts = sorted(int(n) for n in runs[config.arms[0]][0]["mse"])
        arms = {arm: {str(n): _mean_se([r["mse"][str(n)] for r in rs]) for n in counts} for arm, rs in runs.items()}
        checks: dict[str, dict[str, Any]] = {}
        for arm in (a for a in config.arms if a not in BASELINES):
            for base in (b for b in BASELINES if b in config.arms):
                mean = {n: arms[arm][str(n)][0] for n in counts}
                target = arms[base][str(config.total)][0]
                checks.setdefault(arm, {})[base] = {
                    "target": target,
                    "reaches_it_at": next((n for n in counts if mean[n] <= target), None),
                    "worse_at": [n for n in counts[1:] if mean[n] > arms[base][str(n)][0]],
                    "significantly_worse_at": [n for n in counts[1:] if _paired(runs[arm], runs[base], n) > 2.0],
                    "seeds_lower": {
                        str(n): sum(
                            a["mse"][str(n)] < b["mse"][str(n)] for a, b in zip(runs[arm], runs[base], strict=True)
                        )
                        for n in counts[1:]
                    },
                }
        summary[gt] = {
            "subspace": config.subspace_of(gt),
            "seeds": len(seeds),
            "counts": counts,
            "arms": arms,
            "checks": checks,
            "mse_zero": float(np.mean([r["mse_zero"] for r in runs[config.arms[0]]])),
            "cpu_s": float(sum(r["cpu_s"] for rs in runs.values() for r in rs)),
        }
    return summary


COLOURS = {
    "own": "tab:blue",
    "diverse": "tab:cyan",
    "disagreement": "tab:orange",
    "weighted": "tab:red",
    "confusion": "tab:purple",
    "optimistic": "tab:brown",
    "random": "gray",
}
LABELS = {
    "own": "teacher's own random starts",
    "diverse": "teacher's own diverse starts, all at once",
    "disagreement": "suggested: disagreement",
    "weighted": "suggested: disagreement x mean",
    "confusion": "suggested: confusion",
    "optimistic": "suggested: mean + disagreement",
    "random": "random candidates",
}


def _figure(summary: dict[str, Any], config: Config) -> str:
    plt = pyplot()
    gts = list(summary)
    figure, axes = plt.subplots(1, len(gts), figsize=(5.2 * len(gts), 4.4), constrained_layout=True, squeeze=False)
    for ax, gt in zip(axes[0], gts, strict=True):
        s = summary[gt]
        for arm in config.arms:
            means = [s["arms"][arm][str(n)][0] for n in s["counts"]]
            errors = [s["arms"][arm][str(n)][1] for n in s["counts"]]
            ax.errorbar(s["counts"], means, yerr=errors, fmt="o-", color=COLOURS[arm], capsize=3, label=LABELS[arm])
        ax.axhline(s["mse_zero"], color="tab:green", linestyle="--", linewidth=1, label="predicting 0")
        for base in (b for b in BASELINES if b in config.arms):  # the targets the asked starts should reach
            target = s["arms"][base][str(config.total)][0]
            ax.axhline(target, color=COLOURS[base], linestyle=":", linewidth=1)
        ax.axvline(CHECK_BY, color="black", linestyle=":", linewidth=1, label=f"check: by {CHECK_BY} traces")
        ax.set_title(f"{gt} on {s['subspace']} ({s['seeds']} seeds)")
        ax.set_xlabel("traces in all")
        ax.set_ylabel(f"raw MSE (clipped, {config.score_on.replace('_', ' ')}), mean ± SE")
        ax.set_xticks(s["counts"])
        ax.set_yscale("log")
    handles, labels = axes[0][0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower center", ncol=min(4, len(labels)), fontsize=9)
    return png(figure)


def page(summary: dict[str, Any], config: Config) -> str:
    """study.html: the figure, the per-count table, the checks, and how it was run."""
    head = ["ground truth", "traces", *(LABELS[a] for a in config.arms)]
    rows = [
        [gt, str(n), *(mean_se(dict(zip(("mean", "sem"), s["arms"][a][str(n)], strict=True))) for a in config.arms)]
        for gt, s in summary.items()
        for n in s["counts"]
    ]
    checks = []
    for gt, s in summary.items():
        for arm, against in s["checks"].items():
            for base, c in against.items():
                lower = ", ".join(f"{n}: {k}" for n, k in c["seeds_lower"].items())
                checks.append(
                    f"<b>{gt} on {html.escape(s['subspace'])}, {LABELS[arm]}</b> against {LABELS[base]}: "
                    f"reaches its {config.total}-trace MSE ({number(c['target'])}) at "
                    f"{c['reaches_it_at'] or 'no count'} traces (target: at most {CHECK_BY}); worse "
                    f"(mean) at {c['worse_at'] or 'no count'}, beyond 2 SE of the paired differences at "
                    f"{c['significantly_worse_at'] or 'no count'}; seeds where it is lower, by count: {lower} (of "
                    f"{s['seeds']})."
                )
    cpu = ", ".join(f"{gt} {s['cpu_s'] / 60:.0f}" for gt, s in summary.items())
    settings = html.escape(json.dumps(asdict(config)))
    body = f"""<h1>Asking for informative traces: suggested starts against the teacher's own</h1>
<p>{html.escape(" ".join(__doc__.split(chr(10) + chr(10))[1].split()))}</p>
{img(_figure(summary, config), "MSE vs traces")}
<p>Dotted: each baseline's {config.total}-trace MSE in its colour, which the asked starts should reach by
{CHECK_BY} traces (the vertical line).</p>
<h2>Checks</h2>{bullets(checks)}
<h2>Raw MSE, mean ± SE over seeds</h2>
{table(head, rows)}
<h2>Settings</h2><p><code>{settings}</code>; CPU minutes: {cpu}.</p>
"""
    return shell.page("ferlctl: suggested trace starts", body, figures=1)


def _seeds(text: str) -> tuple[int, ...]:
    lo, _, hi = text.partition("-")
    return tuple(range(int(lo), int(hi) + 1)) if hi else tuple(int(s) for s in text.split(","))


def _subspace_error(subspace: str, flag: str = "--subspace") -> str | None:
    """Why ``flag`` names no subspace of the study's scene (None: it does), before any work starts."""
    if subspace == "auto":
        return None
    from ferlctl.errors import FeatureError
    from ferlctl.kinematics.layout import RawStateBuilder
    from ferlctl.kinematics.model import RobotModel
    from ferlctl.scene import load_scene

    layout = RawStateBuilder(RobotModel.load(), list(load_scene(SCENE).objects)).layout
    try:
        layout.select(subspace.split("+"))
    except FeatureError as err:
        return f"{flag} {subspace}: {err}"
    return None


def main() -> None:
    """Run (or resume) the study and write study.json and study.html."""
    defaults = Config()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, required=True, help="folder for study.json, study.html, cache/")
    parser.add_argument("--gts", default=",".join(defaults.gts))
    parser.add_argument("--seeds", default=f"0-{len(defaults.seeds) - 1}", help="0-9 or 0,3,5")
    parser.add_argument("--arms", default=",".join(defaults.arms), help="own and any of the suggest-starts scores")
    parser.add_argument("--jobs", type=int, default=1, help="processes (one torch thread each)")
    for name in ("start", "round", "total", "members", "epochs", "candidates", "test"):
        parser.add_argument(f"--{name}", type=int, default=getattr(defaults, name))
    parser.add_argument("--pool", type=float, default=defaults.pool)
    spread = parser.add_mutually_exclusive_group()
    spread.add_argument(
        "--away-from-traces",
        action="store_true",
        default=defaults.away_from_traces,
        help="suggest-starts --away-from-traces: picks spread from the traces (the default)",
    )
    spread.add_argument(
        "--anywhere",
        dest="away_from_traces",
        action="store_false",
        help="suggest-starts --anywhere: the best candidate first",
    )
    parser.add_argument("--committee", default="", help="extra subspaces, joined by ',', that join the asking ensemble")
    parser.add_argument("--bootstrap", action="store_true", help="members train on bootstrap resamples")
    parser.add_argument("--score-on", choices=SUBSETS, default=defaults.score_on, help="the test states checked")
    parser.add_argument(
        "--subspace",
        default=defaults.subspace,
        help="column groups joined by +, or auto; per ground truth as table=ee_position,laptop=ee_xy",
    )
    parser.add_argument("--report-only", action="store_true", help="summarise what the cache holds, run nothing")
    args = parser.parse_args()
    config = Config(
        gts=tuple(args.gts.split(",")),
        seeds=_seeds(args.seeds),
        arms=tuple(args.arms.split(",")),
        **{n: getattr(args, n) for n in ("start", "round", "total", "members", "epochs", "candidates", "test")},
        bootstrap=args.bootstrap,
        pool=args.pool,
        away_from_traces=args.away_from_traces,
        committee=args.committee,
        score_on=args.score_on,
        subspace=args.subspace,
    )
    if not set(config.arms) & set(BASELINES):
        parser.error(f"the arms must include a baseline: {', '.join(BASELINES)}")
    if "=" in config.subspace:
        try:
            unknown = set(named_subspaces(config.subspace)) - set(config.gts)
        except ValueError as err:
            parser.error(f"--subspace {config.subspace}: {err}")
        if unknown:
            parser.error(f"--subspace names ground truths the study does not run: {', '.join(sorted(unknown))}")
    asked = [("--subspace", config.subspace_of(gt)) for gt in config.gts]
    asked += [("--committee", s) for s in filter(None, config.committee.split(","))]
    for flag, subspace in asked:
        if problem := _subspace_error(subspace, flag):
            parser.error(problem)
    os.environ["OMP_NUM_THREADS"] = "1"
    jobs = [(gt, seed, arm) for gt in config.gts for seed in config.seeds for arm in config.arms]
    if args.report_only:
        cached = (args.output / "cache" / config.key(*job) for job in jobs)
        results = [json.loads(path.read_text()) for path in cached if path.is_file()]
    else:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            futures = [pool.submit(_cached, args.output, gt, seed, arm, config) for gt, seed, arm in jobs]
            results = []
            for (gt, seed, arm), future in zip(jobs, futures, strict=True):
                results.append(future.result())
                print(f"{gt} seed {seed} {arm}: {results[-1]['cpu_s']:.0f} CPU s", flush=True)
    summary = summarise(results, config)
    document = {"config": asdict(config), "summary": summary, "runs": results}
    (args.output / "study.json").write_text(json.dumps(document, indent=1, sort_keys=True) + "\n")
    write_page(args.output / "study.html", page(summary, config))
    print(f"{args.output / 'study.html'}")


if __name__ == "__main__":
    main()
