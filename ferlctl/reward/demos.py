"""Task demonstrations from a demos traces Parquet (``ingest`` with kind demos), as IRL learns from them.

Each demonstration is its own start-goal pair. The recorded joint trajectory is resampled to the
planner's 41 waypoints by linear interpolation at uniform times, as the authors do (their demos carry no
timestamps: ``Trajectory(waypts, linspace(0, T, N)).downsample/upsample(41)``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ferlctl.artefacts import read_table
from ferlctl.errors import FeatureError, KinematicsError, UsageError
from ferlctl.inputs import read_user_text
from ferlctl.seeding import Stream, rng

if TYPE_CHECKING:
    from collections.abc import Mapping

    from ferlctl.kinematics.model import RobotModel
    from ferlctl.scene import Objects

WAYPOINTS = 41


@dataclass
class Demos:
    """Demonstrations resampled to waypoints (D, N, J) rad, in the model's joint order; their trace ids,
    the objects their recordings state (or the scene's), and where they came from."""

    waypoints: np.ndarray
    ids: list[int]
    joints: list[str]
    objects: Objects
    source: str

    @property
    def starts(self) -> np.ndarray:
        """(D, J) first waypoints."""
        return self.waypoints[:, 0]

    @property
    def goals(self) -> np.ndarray:
        """(D, J) last waypoints."""
        return self.waypoints[:, -1]

    def subset(self, ids: list[int]) -> Demos:
        """The demonstrations with these trace ids, in this order."""
        rows = [self.ids.index(i) for i in ids]
        return Demos(self.waypoints[rows], list(ids), self.joints, self.objects, self.source)


def resample(trajectory: np.ndarray, count: int = WAYPOINTS) -> np.ndarray:
    """(n, J) -> (count, J) by linear interpolation at uniform times."""
    position = np.linspace(0.0, len(trajectory) - 1, count)
    below = np.minimum(np.floor(position).astype(int), len(trajectory) - 2)
    fraction = (position - below)[:, None]
    result: np.ndarray = (1.0 - fraction) * trajectory[below] + fraction * trajectory[below + 1]
    return result


def read_demos(path: Path, model: RobotModel, *, objects: Objects | None = None, waypoints: int = WAYPOINTS) -> Demos:
    """Every demonstration of a demos traces Parquet, resampled; ``objects`` (a scene's) fill in what the
    recordings do not state."""
    table, meta = read_table(path, "demonstrations", "traces")
    dataset = meta["dataset"]
    if dataset.get("kind") != "demos":
        msg = f"{path}: holds {dataset.get('kind')}, not task demonstrations (ingest them with kind demos)"
        raise FeatureError(msg)
    joints = list(dataset.get("joints", []))
    if len(joints) != len(model.joint_names):
        msg = f"{path}: demonstrations have {len(joints)} joints, the robot {model.source} has {len(model.joint_names)}"
        raise KinematicsError(msg)
    order = joints if set(joints) != set(model.joint_names) else list(model.joint_names)
    q = np.column_stack([table.column(j).to_numpy() for j in order]).astype(np.float64)
    trace, step = table.column("trace").to_numpy(), table.column("step").to_numpy()
    rows = np.lexsort((step, trace))
    ids, first = np.unique(trace[rows], return_index=True)
    parts = np.split(rows, first[1:])
    if not len(ids):
        msg = f"{path}: holds no demonstrations"
        raise FeatureError(msg)
    return Demos(
        np.stack([resample(q[part], waypoints) for part in parts]),
        [int(i) for i in ids],
        list(model.joint_names),
        _objects(meta["traces"], objects or {}, path),
        str(path),
    )


def _objects(traces: list[dict[str, Any]], scene: Objects, path: Path) -> Objects:
    """The one object placement of all demonstrations (a scene's, unless the recordings state one)."""
    stated = {tuple(sorted((k, tuple(v)) for k, v in t.get("objects", {}).items())) for t in traces}
    stated.discard(())
    if len(stated) > 1:
        msg = f"{path}: demonstrations were recorded with different object positions; learn from one scene at a time"
        raise FeatureError(msg)
    recorded = {k: (float(v[0]), float(v[1]), float(v[2])) for k, v in (stated.pop() if stated else ())}
    return {**scene, **recorded}


def read_strata(path: Path, demos: Demos) -> dict[int, str]:
    """A CSV ``demo,group`` naming each demonstration's group (e.g. the authors' known / unknown / both)."""
    import csv
    import io

    text = read_user_text(Path(path), "strata file")  # bounded, UTF-8, never a device or FIFO
    try:
        rows = list(csv.DictReader(io.StringIO(text, newline="")))
    except csv.Error as err:
        msg = f"{path}: unreadable strata file ({err})"
        raise UsageError(msg, parameter="strata") from None
    strata: dict[int, str] = {}
    for line, row in enumerate(rows, start=2):
        demo, group = (row.get("demo") or "").strip(), (row.get("group") or "").strip()
        if not demo.isdigit() or not group:
            msg = f"{path}: line {line}: needs columns demo (an id) and group (a name)"
            raise UsageError(msg, parameter="strata")
        strata[int(demo)] = group
    missing = [i for i in demos.ids if i not in strata]
    if missing:
        msg = f"{path}: no group for demonstration(s) {', '.join(map(str, missing[:5]))} of {demos.source}"
        raise UsageError(msg, parameter="strata")
    return strata


def choose_demos(demos: Demos, count: int | None, *, seed: int, strata: Mapping[int, str] | None = None) -> Demos:
    """``count`` demonstrations drawn with the seed (``Stream.demos``), in id order; None keeps all.

    With ``strata`` (demo id -> group), the authors' structured sampling: ``count // G`` from each of the G
    groups, the rest one at a time from randomly chosen groups that still have demonstrations left."""
    if count is None:
        return demos
    if not 1 <= count <= len(demos.ids):
        msg = f"asked for {count} demonstrations, the file holds {len(demos.ids)}"
        raise UsageError(msg, parameter="demos", value=count)
    generator = rng(seed, Stream.demos)
    if not strata:
        chosen = generator.choice(len(demos.ids), size=count, replace=False)
        return demos.subset([demos.ids[i] for i in sorted(chosen)])
    groups: dict[str, list[int]] = {}
    for demo in demos.ids:
        groups.setdefault(strata[demo], []).append(demo)
    pools = [list(generator.permutation(members)) for members in groups.values()]
    share = count // len(pools)
    if any(len(pool) < share for pool in pools):
        msg = f"{count} demonstrations in {len(pools)} equal shares: a group holds fewer than {share}"
        raise UsageError(msg, parameter="demos", value=count)
    picked = [int(d) for pool in pools for d in pool[:share]]
    rest = [pool[share:] for pool in pools]
    while len(picked) < count:
        open_groups = [g for g, pool in enumerate(rest) if pool]
        picked.append(int(rest[open_groups[int(generator.integers(len(open_groups)))]].pop(0)))
    return demos.subset(sorted(picked))
