"""What the batch makefiles would run (make -n: nothing is trained or written), so quick: the appendix's
36-D study passes its per-study options, and the grain decides how many runs train an N."""

from __future__ import annotations

from pathlib import Path

from .helpers import make


def _learn_lines(output: str, study: str) -> list[str]:
    return [line for line in output.splitlines() if " learn-feature " in line and f"/{study}/" in line]


def test_the_36d_study_with_and_without_the_heuristic(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    args = ["-n", "-f", "experiments/paper.mk", f"RUNS={runs}", "APPENDIX=table", "TRACES=1 2", "SEEDS=0-1"]
    out = make(*args, "paper-36d")
    without = _learn_lines(out, "table_36d")
    assert len(without) == 2  # N = 1 and 2, one ensemble each
    assert all("--subspace positions+ee_rotation" in line and "--contradicting off" in line for line in without)
    heuristic = _learn_lines(out, "table_36d_heuristic")
    assert "--subspace-from" in heuristic[0]  # one trace: the selection made on all traces
    assert "--subspace auto --candidates positions,ee_rotation --selection-folds 1" in heuristic[1]
    select = [line for line in out.splitlines() if " select-subspace " in line]
    assert len(select) == 1
    assert "table_36d_heuristic" in select[0]
    assert "--candidates positions,ee_rotation --selection-folds 1" in select[0]
    assert not any(runs.rglob("*.params"))  # a dry run records no parameter


def test_list_targets_names_one_target_per_run(tmp_path: Path) -> None:
    args = ["-s", "-f", "experiments/paper.mk", f"RUNS={tmp_path}", "STUDIES=table", "TRACES=1 2", "SEEDS=0-2"]
    ensemble = make(*args, "list-targets").split()
    assert ensemble == [f"{tmp_path}/table/traces-{n}/seed-0/feature.json" for n in (1, 2)]
    per_seed = make(*args, "GRAIN=seed", "list-targets").split()
    assert per_seed == [f"{tmp_path}/table/traces-{n}/seed-{s}/feature.json" for n in (1, 2) for s in range(3)]
    assert make(*args, "SEEDS=4", "list-targets").split() == [
        f"{tmp_path}/table/traces-{n}/seed-4/feature.json" for n in (1, 2)
    ]


def test_a_lab_config_runs_its_own_studies_only(tmp_path: Path) -> None:
    config = tmp_path / "lab.mk"
    config.write_text("STUDIES = sim\nsim.gt = table\nsim.recording =\nsim.scene = examples/scenes/laptop.yaml\n")
    args = ["-n", "-f", "experiments/paper.mk", f"RUNS={tmp_path / 'runs'}", f"CONFIG={config}", "TRACES=2"]
    out = make(*args, "paper-features")
    assert _learn_lines(out, "sim")
    assert "36d" not in out  # the appendix study runs on the paper's data, not a lab's
    assert "table_36d/" in make(*args, "PAPER_36D=yes", "APPENDIX=table", "paper-features")


def test_unknown_batch_settings_are_refused_in_one_line(tmp_path: Path) -> None:
    args = ["-s", "-f", "experiments/paper.mk", f"RUNS={tmp_path}", "list-targets"]
    assert "GRAIN=foo: choose ensemble or seed" in make(*args, "GRAIN=foo", check=False)
    assert "PAPER_36D=maybe: choose yes or no" in make(*args, "PAPER_36D=maybe", check=False)


def test_a_note_may_hold_a_quote(tmp_path: Path) -> None:
    config = tmp_path / "lab.mk"
    note = "the lab's table traces"
    config.write_text(f"STUDIES = sim\nsim.gt = table\nsim.recording =\nsim.note = {note}\n")
    runs = tmp_path / "runs"
    args = ["-f", "experiments/paper.mk", f"RUNS={runs}", f"CONFIG={config}", "PAPER_36D=no"]
    out = make(*args, str(runs / "index.params"))
    assert "rror" not in out
    assert (runs / "index.params").read_text() == f"sim:table:{note.replace(' ', '_')}\n"
    dry = make("-n", *args, "paper-features")
    assert "/sim/simulated.mcap|the lab'\\''s table traces'" in dry  # one shell word, the quote escaped
