"""The promise a command keeps on any artefact it reads, checked for one run.

Exit 0 with an output the real reader accepts (finite values), or a non-zero exit with a one-line error
naming the artefact; never a traceback, never a partial output (no new file but the named output, and
that only on success), never a changed input.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa

from tests.properties.mutations import ACCEPT, REFUSE, Mutation
from tests.properties.runner import invoke

#: Where every run's outcome goes, one JSON line each, when set (``make fuzz`` and FAILURES.md); the test then
#: records instead of failing, so a sweep sees every failure class, not the first.
LOG = os.environ.get("FERLCTL_PROPERTIES_LOG")


def snapshot(paths: list[Path]) -> dict[str, str]:
    """SHA-256 of every file at or below ``paths``."""
    found: dict[str, str] = {}
    for root in paths:
        files = sorted(p for p in root.rglob("*") if p.is_file()) if root.is_dir() else [root]
        for file in files:
            found[str(file)] = hashlib.sha256(file.read_bytes()).hexdigest() if file.is_file() else "?"
    return found


def listing(folder: Path) -> set[str]:
    """Every path below ``folder``, relative."""
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _finite_parquet(path: Path) -> str | None:
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    for field in table.schema:
        if pa.types.is_floating(field.type):
            values = table.column(field.name).to_numpy(zero_copy_only=False)
            if not np.isfinite(values.astype(float)).all():
                return f"column {field.name} holds non-finite values"
    return None


def read_back(kind: str, output: Path) -> str | None:
    """What is wrong with a command's output by the real reader of its kind (None: a reader accepts it)."""
    from ferlctl.errors import FerlError

    try:
        if kind == "states":
            from ferlctl.kinematics.states import read_states

            read_states(output)
        elif kind == "feature":
            from ferlctl.features.store import ensemble_members, load_features

            load_features(ensemble_members(output) or [output])
        elif kind == "values":  # no command reads values back: a Parquet table with finite values (below)
            pass
        elif kind == "trajectories":
            from ferlctl.planning.trajectories import read_trajectories

            read_trajectories(output)
        elif kind == "reward":
            from ferlctl.reward.terms import read_reward

            read_reward(output)
        elif kind == "starts":
            from ferlctl.features.suggest import read_starts

            read_starts(output, [f"j2s7s300_joint_{i}" for i in range(1, 8)])
        elif kind == "report":
            json.loads((output / "report.json").read_text())
        elif kind == "recording" and output.stat().st_size == 0:
            return "an empty recording"
    except FerlError as err:
        return f"the output is refused by its reader: {err.message}"
    except Exception as err:
        return f"the output breaks its reader: {type(err).__name__}: {err}"
    if output.is_file() and output.suffix == ".parquet":
        return _finite_parquet(output)
    return None


def run_and_judge(
    args: tuple[object, ...],
    *,
    mutation: Mutation,
    artefact: Path,
    workdir: Path,
    output: Path | None,
    output_kind: str | None,
    inputs: list[Path],
    test: str,
    beside: tuple[Path, ...] = (),
    replaced: bool = False,
) -> None:
    """Run ``ferlctl ARGS`` on the mutated ``artefact`` and check the promise (or log the outcome); ``beside``
    are the files a command writes next to its output (suggest-starts' page), allowed on success only;
    ``replaced``: the damaged artefact is the command's output (read to decide whether it may be replaced),
    so it may change on success and must stay as it was on failure."""
    before, files = snapshot(inputs), listing(workdir)
    damaged = snapshot([artefact]) if replaced else {}
    result = invoke(*args)
    violations: list[str] = []
    stderr = result.stderr.strip()
    if result.code == -1 or "Traceback" in result.stderr:
        last = stderr.splitlines()[-1] if stderr else "?"
        violations.append(f"traceback: {last[:200]}")
    if snapshot(inputs) != before:
        violations.append("an input changed")
    new = listing(workdir) - files if result.code == 0 or not replaced else listing(workdir) ^ files
    if output is not None:
        new = {n for n in new if not (workdir / n).resolve().is_relative_to(output.resolve())}
    if result.code == 0:
        new -= {str(p.relative_to(workdir)) for p in beside}
    if new:
        violations.append(f"left behind: {sorted(new)[:3]}")
    lines = [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith(("warning:", "note:", " "))]
    if result.code == 0:
        if mutation.expect == REFUSE:
            violations.append("exit 0 on an artefact that breaks its contract")
        if output is not None and not output.exists():
            violations.append("exit 0 without the output")
        elif output is not None and output_kind is not None:
            problem = read_back(output_kind, output)
            if problem:
                violations.append(problem)
    elif result.code != -1:
        if mutation.expect == ACCEPT:
            violations.append(f"refused an intact artefact (exit {result.code})")
        if replaced and snapshot([artefact]) != damaged:
            violations.append("a failed run changed the output it was to replace")
        elif output is not None and output.exists() and not replaced:
            violations.append("a partial output")
        errors = [ln for ln in lines if ln.startswith("error:")]
        if len(errors) != 1 or (len(lines) != 1 and result.code != 2):
            violations.append(f"not a one-line error ({len(lines)} lines)")
        if errors and str(artefact) not in errors[0]:
            violations.append("the error does not name the artefact")
    if LOG:
        record = {
            "test": test,
            "command": " ".join(str(a).replace(str(workdir), "W") for a in args[:2]),
            "mutation": mutation.what,
            "expect": mutation.expect,
            "code": result.code,
            "violations": violations,
            "message": (lines[-1] if lines else stderr[-300:]).replace(str(workdir), "W")[:300],
        }
        with open(LOG, "a") as log:
            log.write(json.dumps(record) + "\n")
        return
    assert not violations, (mutation.what, result.code, violations, stderr[-2000:])
