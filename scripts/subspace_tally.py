"""How often automatic subspace selection chose the ground truth's subspace.

Reads learn-feature FEATURE_DIR/feature.json files (``subspace.selection.chosen``): a choice is
right when its columns hold every column the ground truth reads (``ferlctl.groundtruth.INPUTS_OF``),
so the paper's 27-D positions and the 9-D EE + object positions both count for position features.
Runs that reused a SUBSPACE.json (``--subspace-from``, the one-trace runs) or fixed the subspace are
counted apart, not as selections.

    python scripts/subspace_tally.py --study laptop --gt laptop -o tally.json runs/laptop/traces-*/seed-*/feature.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict
from pathlib import Path


def inputs_of(gt: str) -> tuple[str, ...] | None:
    try:
        from ferlctl.groundtruth import INPUTS_OF
    except ImportError:  # pragma: no cover - run with ferlctl's python
        sys.exit("subspace_tally: ferlctl is not importable (run it with ferlctl's python)")
    return INPUTS_OF.get(gt)


def holds(document: dict, chosen: str, needed: tuple[str, ...] | None) -> bool:
    """Whether the chosen candidate's columns (from the layout in feature.json) hold all the needed groups'."""
    groups = document.get("layout", {}).get("groups", {})
    columns = {c for g in chosen.split("+") for c in groups.get(g, [])}
    return bool(needed) and all(set(groups.get(g, [None])) <= columns for g in needed)


def tally(study: str, gt: str, files: list[str]) -> dict:
    needed = inputs_of(gt)
    truth = "+".join(needed) if needed else None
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
            row["correct"] += int(holds(d, sub["selection"].get("chosen", ""), needed))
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
    print(
        f"{a.study}: automatic selection chose a subspace holding {out['truth_subspace']} "
        f"in {out['correct']} of {out['selected']} runs"
    )


if __name__ == "__main__":
    main()
