"""The raw state of the FERL paper: joint angles, every joint frame's rotation and xyz, object xyz.

For the 7-DOF JACO2 with two objects this is the recorded 97-D layout: angles 0:7, rotations 7:70
(row-major 3x3 per frame), frame positions 70:91, object positions 91:97. Named column groups
(``angles``, ``rotations``, ``ee_rotation``, ``positions``, ``ee_position``, ``objects``) let later
stages pick subspaces (the paper's 27-D positions and 9-D EE rotation) by name.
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

GROUPS = ("angles", "rotations", "ee_rotation", "positions", "ee_position", "objects")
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
            "objects": objects,
        }

    def select(self, groups: Sequence[str]) -> list[str]:
        """Columns of several groups, in layout order, without duplicates."""
        known = self.groups
        unknown = [g for g in groups if g not in known]
        if unknown:
            msg = f"unknown column group(s) {', '.join(unknown)}; known: {', '.join(GROUPS)}"
            raise FeatureError(msg)
        chosen = {c for g in groups for c in known[g]}
        return [c for c in self.columns if c in chosen]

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


class RawStateBuilder:
    """q (B, J) and object xyz -> raw state (B, D), differentiable, in the layout's column order."""

    def __init__(self, model: RobotModel, objects: Sequence[str]) -> None:
        self.model = model
        self.layout = StateLayout(tuple(model.joint_names), tuple(model.frame_names), tuple(objects), model.ee_frame)

    def __call__(self, q: torch.Tensor, objects: torch.Tensor | None = None) -> torch.Tensor:
        """Raw states; ``objects`` is (O, 3) for one scene or (B, O, 3) per state."""
        batch = q.shape[0]
        rotations, positions = self.model.frames(q, self.layout.frames)
        parts = [q, rotations.reshape(batch, -1), positions.reshape(batch, -1)]
        if self.layout.objects:
            if objects is None:
                msg = f"the raw state needs positions of {', '.join(self.layout.objects)}"
                raise KinematicsError(msg)
            objects = objects.to(q.dtype)
            parts.append(objects.reshape(1, -1).expand(batch, -1) if objects.ndim == 2 else objects.reshape(batch, -1))
        return torch.cat(parts, dim=1)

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
