"""Reference ground truths and the simulated table pipeline the evaluation tests share."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.conftest import run_cli

ROOT = Path(__file__).resolve().parents[2]


SCENE = ROOT / "examples" / "scenes" / "laptop.yaml"


def reference(name: str, rows: np.ndarray) -> np.ndarray:
    """The appendix definitions written out directly on the recorded 97-D layout."""
    ee_xy, ee_z = rows[:, 88:90], rows[:, 90]
    o1, o2 = rows[:, 91:93], rows[:, 94:96]  # human, laptop (object1, object2 for between objects)
    if name == "table":
        return ee_z
    if name == "coffee":
        return 1 - rows[:, 7 + 54 + 6]  # R_ee[2, 0]
    if name == "laptop":
        return np.maximum(0, 0.3 - np.linalg.norm(ee_xy - o2, axis=1))
    if name == "human":
        return np.maximum(0, 0.3 - np.linalg.norm(ee_xy - o1, axis=1))
    if name == "proxemics":
        d = ee_xy - o1
        return np.maximum(0, 0.3 - np.hypot(d[:, 0], d[:, 1] / 3))
    d_obj = np.minimum(np.linalg.norm(ee_xy - o1, axis=1), np.linalg.norm(ee_xy - o2, axis=1)) - 0.2
    values = np.empty(len(rows))
    for i, (p, a, b) in enumerate(zip(ee_xy, o1, o2, strict=True)):
        t = np.dot(p - a, b - a) / np.dot(b - a, b - a)
        u, v = b - a, p - a
        perpendicular = abs(u[0] * v[1] - u[1] * v[0]) / np.linalg.norm(u)
        d_between = 0.5 * (perpendicular - 0.2) if 0 <= t <= 1 else 0.0
        values[i] = max(0.0, -min(d_obj[i], d_between))
    return values


def pipeline(tmp: Path, gt: str, teacher_seed: int, learn: list[str], seeds: str | None = None) -> Path:
    """Simulated traces of GT -> ingest -> states -> learn-feature (the teacher's seed, or SEEDS as an ensemble)."""
    sim, traces, states, feature = (
        tmp / f"{teacher_seed}.mcap",
        tmp / f"{teacher_seed}.t",
        tmp / f"{teacher_seed}.s",
        tmp / f"f{teacher_seed}",
    )
    assert (
        run_cli("simulate", "traces", "--gt", gt, "--scene", SCENE, "-n", "10", "--seed", teacher_seed, "-o", sim).code
        == 0
    )
    assert run_cli("ingest", sim, "-o", traces).code == 0
    assert run_cli("states", traces, "-o", states).code == 0
    result = run_cli("learn-feature", states, *learn, "--seeds", seeds or teacher_seed, "-o", feature)
    assert result.code == 0, result.stderr
    return feature
