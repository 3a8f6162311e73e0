"""Robot models: a URDF's tree (parsed in ``urdf``), built by pytorch-kinematics, evaluated by a batched kernel.

The URDF's links and joints are read by ``ferlctl.kinematics.urdf`` (plain XML, checked to form one tree);
a mimic joint is an independent joint angle (noted). The cleaned XML then goes to pytorch-kinematics, which
gives the frame tree (BFS order, parents, joint types, joint order). Two things are done on top of it:

* exact origins: pytorch-kinematics converts URDF origins to float32 before building transforms,
  so its float64 path is only ~1e-6 accurate; we rebuild every static offset in float64 from our
  own parse;
* speed: frames are composed as rotation (3x3) and position parts, one GEMM of the whole batch per
  frame plus a cos/sin column mix for a revolute joint, instead of 4x4 matmuls per frame. The
  result equals ``chain.forward_kinematics_tensor`` (checked in the tests) and is differentiable.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ferlctl.errors import KinematicsError, UsageError
from ferlctl.inputs import read_user_text
from ferlctl.kinematics.urdf import DEFAULT_AXIS, parse_urdf

if TYPE_CHECKING:
    from collections.abc import Sequence

EMBEDDED_ROBOTS = {"j2s7s300": "j2s7s300.urdf"}
DEFAULT_ROBOT = "j2s7s300"
_FIXED, _REVOLUTE, _PRISMATIC = 0, 1, 2


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF rotation Rz(yaw) Ry(pitch) Rx(roll) in float64."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _axis_basis(axis: np.ndarray) -> np.ndarray:
    """An orthonormal basis U whose third column is ``axis``: Rot(axis, q) = U Rz(q) U^T."""
    a = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, a)
    u /= np.linalg.norm(u)
    return np.column_stack([u, np.cross(a, u), a])


@dataclass(frozen=True)
class _Frame:
    """One frame of the tree: its parent, what moves it, and its fixed offset in float64."""

    name: str
    parent: int
    kind: int
    joint: int
    rotation: np.ndarray  # offset rotation, with the joint-axis basis folded in for revolute joints
    translation: np.ndarray
    basis_t: np.ndarray | None  # U^T to apply after the z-rotation (None when the axis is +z)
    axis: np.ndarray


class RobotModel:
    """A kinematic chain from a URDF: joint order, frames, and batched differentiable FK."""

    def __init__(self, urdf_text: str, source: str, *, base: str | None = None, ee: str | None = None) -> None:
        import pytorch_kinematics as pk

        self.source = source
        #: The URDF as read (the teaching page draws its visuals).
        self.urdf_text = urdf_text
        self.urdf_sha256 = hashlib.sha256(urdf_text.encode()).hexdigest()
        kinematics = parse_urdf(urdf_text, source)
        links = set(kinematics.links)
        for name, role in ((base, "base"), (ee, "end-effector")):
            if name is not None and name not in links:
                msg = f"{source}: {role} link {name!r} is not in the URDF (links: {', '.join(sorted(links))})"
                raise KinematicsError(msg)
        if ee is None and base is not None:
            msg = "a sub-chain is named by both ends: give the `ee` link too"
            raise UsageError(msg, parameter="base", value=base)
        leaves = kinematics.movable_leaves()
        if not leaves:
            msg = f"{source}: no movable joint (revolute, continuous or prismatic): nothing for the kinematics to move"
            raise KinematicsError(msg)
        if ee is None and len(leaves) > 1:
            ends = f"the movable joints branch to {len(leaves)} ends ({', '.join(leaves)})"
            msg = f"{source}: the end effector is ambiguous: {ends}; choose one with `ee`"
            raise KinematicsError(msg)
        if base is not None and ee is not None and base not in kinematics.ancestors(ee):
            msg = f"{source}: base link {base!r} is not above end-effector link {ee!r} in the tree"
            raise KinematicsError(msg)
        chain = pk.build_chain_from_urdf(kinematics.xml())
        if ee is not None:
            chain = pk.SerialChain(chain, ee, base or "")
        self.chain: Any = chain
        self.name = kinematics.name
        self.joint_names: list[str] = list(chain.get_joint_parameter_names())
        if not self.joint_names:
            relative = f" relative to base link {base!r}" if base else ""
            msg = f"{source}: no movable joint moves end-effector link {ee!r}{relative}"
            raise KinematicsError(msg)
        joints_by_child = {j.child: j for j in kinematics.joints}
        self._frames: list[_Frame] = []
        for idx in range(chain._num_frames):
            name = chain.idx_to_frame[idx]
            parent = int(chain._direct_parent_idx[idx])
            kind = int(chain.joint_type_indices[idx])
            joint = int(chain.joint_indices[idx])
            urdf_joint = joints_by_child[name] if parent >= 0 else None
            rotation, translation = np.eye(3), np.zeros(3)
            axis = np.asarray(DEFAULT_AXIS)
            if urdf_joint is not None:
                rotation = rpy_matrix(urdf_joint.rpy)
                translation = np.asarray(urdf_joint.xyz, dtype=np.float64)
                axis = np.asarray(urdf_joint.axis, dtype=np.float64)
            basis_t = None
            if kind == _REVOLUTE and not np.allclose(axis / np.linalg.norm(axis), (0.0, 0.0, 1.0)):
                basis = _axis_basis(axis)
                rotation, basis_t = rotation @ basis, basis.T
            self._frames.append(_Frame(name, parent, kind, joint, rotation, translation, basis_t, axis))
        #: Every link of the chain, parents before children (each has a frame in ``frames``).
        self.links: list[str] = [f.name for f in self._frames]
        #: Frames of the raw state: the child link of every movable joint, in joint order.
        by_joint = {f.joint: f.name for f in self._frames if f.kind != _FIXED}
        self.frame_names: list[str] = [by_joint[j] for j in range(len(self.joint_names))]
        by_name = {j.name: j for j in kinematics.joints}
        #: (J, 2) lower and upper position limits in joint order (rad or m; infinite where the URDF sets none).
        self.limits = np.asarray([by_name[n].limits for n in self.joint_names], dtype=np.float64).reshape(-1, 2)
        self.ee_frame: str = ee or leaves[0]
        if self.ee_frame not in self.frame_names:
            self.frame_names.append(self.ee_frame)
        #: One-line remarks for the user: what of the URDF was left out, what is read differently from ROS.
        self.notes: list[str] = []
        if kinematics.ignored:
            counts = ", ".join(f"{count} <{tag}>" for tag, count in kinematics.ignored.items())
            self.notes.append(f"{source}: kinematics reads links and joints only; left out {counts}")
        mimic = [j.name for j in kinematics.joints if j.mimic and j.name in self.joint_names]
        if mimic:
            self.notes.append(f"{source}: mimic joints {', '.join(mimic)} are read as independent joint angles")
        self._constants: dict[torch.dtype, list[tuple[torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor]]]
        self._constants = {}

    @classmethod
    def load(
        cls, robot: str | None = None, urdf: Path | None = None, *, base: str | None = None, ee: str | None = None
    ) -> RobotModel:
        """An embedded robot by name (default JACO2 j2s7s300) or a URDF file."""
        if robot is not None and urdf is not None:
            msg = "give either `robot` or `urdf`, not both"
            raise UsageError(msg)
        if urdf is not None:
            text = read_user_text(Path(urdf), "URDF file", error=KinematicsError)
            return cls(text, str(urdf), base=base, ee=ee)
        name = robot or DEFAULT_ROBOT
        if name not in EMBEDDED_ROBOTS:
            msg = f"unknown robot; embedded robots: {', '.join(EMBEDDED_ROBOTS)} (or give a `urdf`)"
            raise UsageError(msg, parameter="robot", value=name)
        text = resources.files("ferlctl.kinematics").joinpath("robots", EMBEDDED_ROBOTS[name]).read_text()
        return cls(text, f"embedded:{name}", base=base, ee=ee)

    def _tensors(
        self, dtype: torch.dtype
    ) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor]]:
        if dtype not in self._constants:
            self._constants[dtype] = [
                (
                    torch.tensor(f.rotation, dtype=dtype),
                    torch.tensor(f.translation, dtype=dtype),
                    None if f.basis_t is None else torch.tensor(f.basis_t, dtype=dtype),
                    torch.tensor(f.axis / np.linalg.norm(f.axis), dtype=dtype),
                )
                for f in self._frames
            ]
        return self._constants[dtype]

    def check_limits(self, q: np.ndarray, what: str) -> None:
        """Refuse configurations (B, J) outside the URDF's position limits, naming the first row and joint."""
        outside = (q < self.limits[:, 0]) | (q > self.limits[:, 1])
        if outside.any():
            row, joint = (int(i) for i in np.argwhere(outside)[0])
            low, high = self.limits[joint]
            msg = (
                f"{what} row {row}: {self.joint_names[joint]} = {q[row, joint]:.4g} is outside its limits "
                f"[{low:.4g}, {high:.4g}] ({self.source})"
            )
            raise KinematicsError(msg)

    def frames(self, q: torch.Tensor, names: Sequence[str] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Rotations (B, F, 3, 3) and positions (B, F, 3) of the named frames (default: raw-state frames)."""
        if q.ndim != 2 or q.shape[1] != len(self.joint_names):
            msg = f"expected joint angles of shape (B, {len(self.joint_names)}), got {tuple(q.shape)}"
            raise KinematicsError(msg)
        rotations, positions = self._compose(q)
        index = {f.name: i for i, f in enumerate(self._frames)}
        wanted = [index[n] for n in (names or self.frame_names)]
        return torch.stack([rotations[i] for i in wanted], 1), torch.stack([positions[i] for i in wanted], 1)

    def _compose(self, q: torch.Tensor) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """World rotation and position of every frame, parents before children (pk's BFS order)."""
        batch = q.shape[0]
        rotations: list[torch.Tensor] = []
        positions: list[torch.Tensor] = []
        for frame, (rot, trans, basis_t, axis) in zip(self._frames, self._tensors(q.dtype), strict=True):
            if frame.parent < 0:
                rotation = rot.expand(batch, 3, 3)
                position = trans.expand(batch, 3)
            else:
                parent_rot, parent_pos = rotations[frame.parent], positions[frame.parent]
                rotation = (parent_rot.reshape(-1, 3) @ rot).reshape(batch, 3, 3)
                position = parent_pos + (parent_rot.reshape(-1, 3) @ trans).reshape(batch, 3)
            if frame.kind == _REVOLUTE:
                angle = q[:, frame.joint].unsqueeze(1)
                c, s = torch.cos(angle), torch.sin(angle)
                x, y = rotation[:, :, 0], rotation[:, :, 1]
                rotation = torch.stack([c * x + s * y, c * y - s * x, rotation[:, :, 2]], dim=2)
                if basis_t is not None:
                    rotation = (rotation.reshape(-1, 3) @ basis_t).reshape(batch, 3, 3)
            elif frame.kind == _PRISMATIC:
                offset = (rotation.reshape(-1, 3) @ axis).reshape(batch, 3)
                position = position + offset * q[:, frame.joint].unsqueeze(1)
            rotations.append(rotation)
            positions.append(position)
        return rotations, positions
