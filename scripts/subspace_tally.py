"""How often automatic subspace selection chose the ground truth's subspace.

Reads learn-feature FEATURE_DIR/feature.json files (``subspace.selection.chosen``) and compares
with ``ferlctl.groundtruth.SUBSPACE_OF`` (``in_subspace``: for a positions feature any group of
positions holding its axes counts, e.g. ``ee_position``, ``ee_xy`` or ``ee_relative:laptop``). Runs
that reused a SUBSPACE.json (``--subspace-from``, the one-trace runs) or fixed the subspace are counted
apart, not as selections.

    python scripts/subspace_tally.py --study laptop --gt laptop -o tally.json runs/laptop/traces-*/seed-*/feature.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict
from pathlib import Path


def truth_of(gt: str) -> str | None:
    try:
        from ferlctl.groundtruth import SUBSPACE_OF
    except ImportError:  # pragma: no cover - run with ferlctl's python
        sys.exit("subspace_tally: ferlctl is not importable (run it with ferlctl's python)")
    return SUBSPACE_OF.get(gt)


def matches(chosen: str | None, gt: str) -> bool:
    from ferlctl.groundtruth import in_subspace

    return chosen is not None and truth_of(gt) is not None and in_subspace(chosen, gt)


def tally(study: str, gt: str, files: list[str]) -> dict:
    truth = truth_of(gt)
    per_n: dict[int, dict] = defaultdict(lambda: {"selected": 0, "correct": 0, "reused": 0, "fixed": 0, "chosen": {}})
    for name in files:
        d = json.loads(Path(name).read_text())
        sub = d.get("subspace", {})
        params = d.get("provenance", {}).get("parameters", {})
        n = len(d.get("traces", [])) if isinstance(d.get("traces"), list) else params.get("traces")
        n = params.get("traces") or n
        row = per_n[int(n)]
        chosen = "+".join(sub.get("groups", []))
        row["chosen"][chosen] = row["chosen"].get(chosen, 0) + 1
        if params.get("subspace_from"):
            row["reused"] += 1
        elif sub.get("selection") and sub.get("mode") == "auto":
            row["selected"] += 1
            row["correct"] += int(matches(sub["selection"].get("chosen"), gt))
        else:
            row["fixed"] += 1
    total_sel = sum(r["selected"] for r in per_n.values())
    total_ok = sum(r["correct"] for r in per_n.values())
    return {
        "study": study,
        "ground_truth": gt,
        "truth_subspace": truth,
        "runs": len(files),
        "selected": total_sel,
        "correct": total_ok,
        "by_traces": {str(k): per_n[k] for k in sorted(per_n)},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", required=True)
    ap.add_argument("--gt", required=True)
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("features", nargs="+", help="feature.json files")
    a = ap.parse_args()
    out = tally(a.study, a.gt, a.features)
    tmp = a.output + ".tmp"
    Path(tmp).write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, a.output)
    print(f"{a.study}: automatic selection chose {out['truth_subspace']} in {out['correct']} of {out['selected']} runs")


if __name__ == "__main__":
    main()
