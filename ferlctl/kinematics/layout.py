"""The raw state of the FERL paper: joint angles, every joint frame's rotation and xyz, object xyz.

For the 7-DOF JACO2 with two objects this is the recorded 97-D layout: angles 0:7, rotations 7:70
(row-major 3x3 per frame), frame positions 70:91, object positions 91:97. Named column groups
(``angles``, ``rotations``, ``ee_rotation``, ``positions``, ``ee_position``, ``ee_xy``, ``ee_z``,
``objects``) let later stages pick subspaces (the paper's 27-D positions and 9-D EE rotation) by name;
``ee_xy`` is the end effector over the table plane (where the paper's proximity features live) and
``ee_z`` its height, both in the base frame.

Derived groups are computed from the stored columns whenever they are selected, never stored:
``relative:<object>`` holds every joint frame's xyz minus the object's xyz (columns named
``<frame>.x-<object>.x``) and ``ee_relative:<object>`` the end effector's alone, so a feature of
"where the arm is with respect to the laptop" stays one function when the laptop moves between
traces. Scene objects carry no orientation, so the differences are in the base frame's axes.
``ee_distances`` holds the end effector's distance over the table plane to every object (columns
``|<ee>.xy-<object>.xy|``): a network on it falls off with distance where the traces show it
falling, rather than extrapolating a ramp in x and y. A :class:`ColumnPicker` maps raw states to
any columns, stored or derived, in numpy or (differentiably) in torch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.errors import FeatureError, KinematicsError

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from ferlctl.kinematics.model import RobotModel

GROUPS = ("angles", "rotations", "ee_rotation", "positions", "ee_position", "ee_xy", "ee_z", "objects")
#: Derived groups per object, ``<kind>:<object>``; ``<kind>:*`` in a candidate list means one candidate per object.
RELATIVE, EE_RELATIVE = "relative", "ee_relative"
#: Derived group of the end effector's distance over the table plane to every scene object.
EE_DISTANCES = "ee_distances"
EACH_OBJECT = "*"
#: Added under the square root of a distance, so that its gradient is finite over the object (m^2).
_DISTANCE_EPS2 = 1e-12
_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class StateLayout:
    """Column names and groups of a raw state."""

    joints: tuple[str, ...]
    frames: tuple[str, ...]
    objects: tuple[str, ...]
    ee_frame: str

    @property
    def columns(self) -> list[str]:
        """All column names in order."""
        rotations = [f"{f}.r{r}{c}" for f in self.frames for r in range(3) for c in range(3)]
        positions = [f"{f}.{a}" for f in self.frames for a in _AXES]
        objects = [f"{o}.{a}" for o in self.objects for a in _AXES]
        return [*self.joints, *rotations, *positions, *objects]

    @property
    def groups(self) -> dict[str, list[str]]:
        """The named column groups (see module docstring)."""
        columns = self.columns
        j, f, o = len(self.joints), len(self.frames), len(self.objects)
        ee = self.frames.index(self.ee_frame)
        rotations = columns[j : j + 9 * f]
        frame_xyz = columns[j + 9 * f : j + 12 * f]
        objects = columns[j + 12 * f : j + 12 * f + 3 * o]
        return {
            "angles": columns[:j],
            "rotations": rotations,
            "ee_rotation": rotations[9 * ee : 9 * ee + 9],
            "positions": frame_xyz + objects,
            "ee_position": frame_xyz[3 * ee : 3 * ee + 3],
            "ee_xy": frame_xyz[3 * ee : 3 * ee + 2],
            "ee_z": frame_xyz[3 * ee + 2 : 3 * ee + 3],
            "objects": objects,
        }

    @property
    def derived(self) -> dict[str, tuple[str, str]]:
        """Derived columns: name -> (stored column, stored column subtracted from it)."""
        return {f"{f}.{a}-{o}.{a}": (f"{f}.{a}", f"{o}.{a}") for o in self.objects for f in self.frames for a in _AXES}

    @property
    def distances(self) -> dict[str, tuple[tuple[str, str], tuple[str, str]]]:
        """Distance columns: name -> (the EE's x, y columns, the object's x, y columns)."""
        ee = (f"{self.ee_frame}.x", f"{self.ee_frame}.y")
        return {f"|{self.ee_frame}.xy-{o}.xy|": (ee, (f"{o}.x", f"{o}.y")) for o in self.objects}

    @property
    def derived_sources(self) -> dict[str, tuple[str, ...]]:
        """Every derived column with the stored columns it is computed from."""
        sources: dict[str, tuple[str, ...]] = dict(self.derived)
        sources.update({name: (*a, *b) for name, (a, b) in self.distances.items()})
        return sources

    @property
    def derived_groups(self) -> dict[str, list[str]]:
        """``relative:<object>``: the joint frames' xyz minus the object's; ``ee_relative:<object>``: the EE's;
        ``ee_distances``: the EE's distance over the table plane to each object (when there are objects)."""
        groups = {}
        for o in self.objects:
            groups[f"{RELATIVE}:{o}"] = [f"{f}.{a}-{o}.{a}" for f in self.frames for a in _AXES]
            groups[f"{EE_RELATIVE}:{o}"] = [f"{self.ee_frame}.{a}-{o}.{a}" for a in _AXES]
        if self.objects:
            groups[EE_DISTANCES] = list(self.distances)
        return groups

    def select(self, groups: Sequence[str]) -> list[str]:
        """Columns of several groups (stored or derived), in layout order, without duplicates."""
        known = self.groups | self.derived_groups
        unknown = [g for g in groups if g not in known]
        if unknown:
            msg = f"unknown column group(s) {', '.join(unknown)}; known: {', '.join(known)}"
            if not self.objects:
                msg += f" ({EE_DISTANCES} and the relative groups need scene objects, and these states have none)"
            raise FeatureError(msg)
        chosen = {c for g in groups for c in known[g]}
        return [c for c in [*self.columns, *self.derived_sources] if c in chosen]

    def moving(self, states: np.ndarray) -> list[str]:
        """The objects whose position differs between the given raw states (N, D)."""
        index = {c: i for i, c in enumerate(self.columns)}
        return [
            o for o in self.objects if len(states) and np.ptp(states[:, [index[f"{o}.{a}"] for a in _AXES]], 0).any()
        ]

    def expand(
        self, candidates: Sequence[Sequence[str]], objects: Sequence[str] | None = None
    ) -> list[tuple[str, ...]]:
        """Candidate subspaces with ``<kind>:*`` made one candidate per object (of ``objects``; default all).

        Selection passes the objects that move: relative to a fixed object is the absolute group
        shifted, already a candidate (``positions``, ``ee_position``) and named for what it is.
        ``ee_distances`` stays a candidate while the scene has objects, moving or not (a distance is
        not a shift of any stored group).
        """
        wildcards = {f"{kind}:{EACH_OBJECT}": kind for kind in (RELATIVE, EE_RELATIVE)}
        names = self.objects if objects is None else tuple(objects)
        expanded: list[tuple[str, ...]] = []
        for candidate in candidates:
            if EE_DISTANCES in candidate and not self.objects:
                continue  # distances to objects, in a scene without any
            if not any(g in wildcards for g in candidate):
                expanded.append(tuple(candidate))
                continue
            expanded += [tuple(f"{wildcards[g]}:{o}" if g in wildcards else g for g in candidate) for o in names]
        if not expanded:
            msg = (
                f"no candidate subspace applies: {', '.join(wildcards)} stand for objects that move, and none does; "
                f"{EE_DISTANCES} needs scene objects"
            )
            raise FeatureError(msg)
        return list(dict.fromkeys(expanded))

    def missing(self, columns: Sequence[str]) -> list[str]:
        """The columns that states of this layout neither store nor derive."""
        known = {*self.columns, *self.derived_sources}
        return [c for c in columns if c not in known]

    def picker(self, columns: Sequence[str]) -> ColumnPicker:
        """The map from raw states of this layout to ``columns`` (stored or derived)."""
        missing = self.missing(columns)
        if missing:
            msg = f"states lack column(s) {', '.join(missing[:5])} (objects: {', '.join(self.objects) or 'none'})"
            raise FeatureError(msg)
        index = {c: i for i, c in enumerate(self.columns)}
        derived, distances = self.derived, self.distances
        linear = [i for i, c in enumerate(columns) if c not in distances]
        planar = [i for i, c in enumerate(columns) if c in distances]
        sources = [derived.get(columns[i], (columns[i], None)) for i in linear]
        return ColumnPicker(
            [index[a] for a, _ in sources],
            [-1 if b is None else index[b] for _, b in sources],
            [[index[c] for pair in distances[columns[i]] for c in pair] for i in planar],
            linear + planar,
        )

    def to_json(self) -> dict[str, Any]:
        """JSON form stored in artefact metadata (groups spelled out for readers without ferlctl)."""
        return {
            "joints": list(self.joints),
            "frames": list(self.frames),
            "objects": list(self.objects),
            "ee_frame": self.ee_frame,
            "columns": self.columns,
            "groups": self.groups,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> StateLayout:
        """Inverse of :meth:`to_json`."""
        return cls(tuple(data["joints"]), tuple(data["frames"]), tuple(data["objects"]), str(data["ee_frame"]))


class ColumnPicker(torch.nn.Module):
    """Raw states (B, D) -> chosen columns (B, K): stored ones copied, derived ones as a difference of two
    or as a planar distance (the norm of two differences).

    ``forward`` is differentiable (a planner's gradient reaches the joint frames through it);
    :meth:`array` is the same map on numpy matrices. Stored columns come out bit-identical.
    ``plus``/``minus``: the copied or differenced columns; ``planar``: per distance column the indices of
    (ax, ay, bx, by); ``order``: where each of them (linear ones first) goes in the output.
    """

    def __init__(
        self, plus: list[int], minus: list[int], planar: list[list[int]] | None = None, order: list[int] | None = None
    ) -> None:
        super().__init__()
        self.plus: torch.Tensor
        self.minus: torch.Tensor
        self.mask: torch.Tensor
        self.planar: torch.Tensor
        self.inverse: torch.Tensor
        planar = planar or []
        order = list(range(len(plus) + len(planar))) if order is None else order
        self.register_buffer("plus", torch.tensor(plus, dtype=torch.long))
        self.register_buffer("minus", torch.tensor([max(m, 0) for m in minus], dtype=torch.long))
        self.register_buffer("mask", torch.tensor([m >= 0 for m in minus], dtype=torch.bool))
        self.register_buffer("planar", torch.tensor(planar, dtype=torch.long).reshape(-1, 4))
        self.register_buffer("inverse", torch.argsort(torch.tensor(order, dtype=torch.long)))
        self.derives = bool(self.mask.any())
        self.reorders = bool(len(planar)) and order != list(range(len(order)))

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """(B, K) columns of (B, D) raw states."""
        picked = states.index_select(1, self.plus)
        if self.derives:
            picked = picked - states.index_select(1, self.minus) * self.mask.to(states.dtype)
        if not len(self.planar):
            return picked
        ends = states.index_select(1, self.planar.reshape(-1)).reshape(len(states), -1, 2, 2)
        delta = ends[:, :, 0] - ends[:, :, 1]
        distance = torch.sqrt((delta * delta).sum(2) + _DISTANCE_EPS2)
        both = torch.cat([picked, distance], 1)
        return both.index_select(1, self.inverse) if self.reorders else both

    def array(self, states: np.ndarray) -> np.ndarray:
        """The same map on a numpy (N, D) matrix."""
        if len(self.planar):
            return self.forward(torch.from_numpy(np.ascontiguousarray(states))).numpy()
        picked: np.ndarray = states[:, self.plus.numpy()]
        if not self.derives:
            return picked
        result: np.ndarray = picked - states[:, self.minus.numpy()] * self.mask.numpy()
        return result


class RawStateBuilder:
    """q (B, J) and object xyz -> raw state (B, D), differentiable, in the layout's column order."""

    def __init__(self, model: RobotModel, objects: Sequence[str]) -> None:
        clashes = sorted(set(objects) & set(model.frame_names))
        if clashes:
            msg = (
                f"scene object {clashes[0]!r} has the name of a frame of {model.source}: its columns "
                f"({clashes[0]}.x, ...) would be the frame's; rename the object"
            )
            raise KinematicsError(msg)
        self.model = model
        self.layout = StateLayout(tuple(model.joint_names), tuple(model.frame_names), tuple(objects), model.ee_frame)
        frames, axes, turns = model.joint_axes()
        columns = {c: i for i, c in enumerate(self.layout.columns)}
        self._joint_rotations = torch.tensor(
            [[columns[f"{f}.r{r}{c}"] for r in range(3) for c in range(3)] for f in frames]
        )
        self._joint_origins = torch.tensor([[columns[f"{f}.{a}"] for a in _AXES] for f in frames])
        self._ee_position = torch.tensor([columns[f"{model.ee_frame}.{a}"] for a in _AXES])
        self._axes = torch.as_tensor(axes)
        self._turns = torch.as_tensor(turns)

    def __call__(self, q: torch.Tensor, objects: torch.Tensor | None = None) -> torch.Tensor:
        """Raw states; ``objects`` is (O, 3) for one scene or (B, O, 3) per state."""
        batch = q.shape[0]
        parts = [self.model.state_columns(q, self.layout.frames)]
        if self.layout.objects:
            if objects is None:
                msg = f"the raw state needs positions of {', '.join(self.layout.objects)}"
                raise KinematicsError(msg)
            objects = objects.to(q.dtype)
            parts.append(objects.reshape(1, -1).expand(batch, -1) if objects.ndim == 2 else objects.reshape(batch, -1))
        return torch.cat(parts, dim=1)

    def height_gradient(self, states: torch.Tensor) -> torch.Tensor:
        """d(end effector's z)/dq (..., J) read off raw states (..., D), without autograd: for a revolute joint the
        z of its world axis crossed with the arm from the joint to the end effector, for a prismatic one the z
        of its axis (the table penalty's Gauss-Newton rows)."""
        lead = states.shape[:-1]
        rotation = states[..., self._joint_rotations].reshape(*lead, -1, 3, 3)
        axis = (rotation * self._axes.to(states.dtype).unsqueeze(1)).sum(-1)  # (..., J, 3) in the base frame
        arm = states[..., self._ee_position].unsqueeze(-2) - states[..., self._joint_origins]
        turning = axis[..., 0] * arm[..., 1] - axis[..., 1] * arm[..., 0]
        return torch.where(self._turns, turning, axis[..., 2])

    def build(
        self,
        q: np.ndarray,
        objects: np.ndarray | None,
        *,
        dtype: torch.dtype = torch.float64,
        chunk: int = 16384,
        progress: Callable[[int], None] | None = None,
    ) -> np.ndarray:
        """Raw states of many configurations, in cache-sized chunks without autograd."""
        out = np.empty((len(q), len(self.layout.columns)), dtype=np.float64 if dtype == torch.float64 else np.float32)
        with torch.no_grad():
            for start in range(0, len(q), chunk):
                stop = min(start + chunk, len(q))
                qs = torch.as_tensor(q[start:stop], dtype=dtype)
                obj = (
                    None
                    if objects is None
                    else torch.as_tensor(objects if objects.ndim == 2 else objects[start:stop], dtype=dtype)
                )
                out[start:stop] = self(qs, obj).numpy()
                if progress is not None:
                    progress(stop - start)
        return out
