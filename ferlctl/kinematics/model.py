"""Robot models: a URDF parsed by pytorch-kinematics, evaluated by a batched frame-by-frame kernel.

pytorch-kinematics owns the model: it parses the URDF and gives the frame tree (BFS order,
parents, joint types, axes, joint order). Two things are done on top of it:

* exact origins: pytorch-kinematics converts URDF origins to float32 before building transforms,
  so its float64 path is only ~1e-6 accurate; we rebuild every static offset in float64 from the
  same parse (its ``urdf_parser_py`` keeps Python floats);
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

if TYPE_CHECKING:
    from collections.abc import Sequence

EMBEDDED_ROBOTS = {"j2s7s300": "j2s7s300.urdf"}
DEFAULT_ROBOT = "j2s7s300"
_FIXED, _REVOLUTE, _PRISMATIC = 0, 1, 2


def _rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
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
        from pytorch_kinematics.urdf_parser_py.urdf import URDF

        self.source = source
        self.urdf_sha256 = hashlib.sha256(urdf_text.encode()).hexdigest()
        data = urdf_text.encode()
        try:
            urdf = URDF.from_xml_string(data)
            chain = pk.build_chain_from_urdf(data)
        except Exception as err:  # the parser raises bare Exceptions and assertion errors
            msg = f"{source}: malformed URDF ({str(err).splitlines()[0] if str(err) else type(err).__name__})"
            raise KinematicsError(msg) from None
        links = {link.name for link in urdf.links}
        for name, role in ((base, "base"), (ee, "end-effector")):
            if name is not None and name not in links:
                msg = f"{source}: {role} link {name!r} is not in the URDF (links: {', '.join(sorted(links))})"
                raise KinematicsError(msg)
        if ee is not None:
            chain = pk.SerialChain(chain, ee, base or "")
        elif base is not None:
            msg = "a sub-chain is named by both ends: give the `ee` link too"
            raise UsageError(msg, parameter="base", value=base)
        self.chain: Any = chain
        self.name = urdf.name
        self.joint_names: list[str] = list(chain.get_joint_parameter_names())
        joints_by_child = {j.child: j for j in urdf.joints}
        self._frames: list[_Frame] = []
        for idx in range(chain._num_frames):
            name = chain.idx_to_frame[idx]
            parent = int(chain._direct_parent_idx[idx])
            kind = int(chain.joint_type_indices[idx])
            joint = int(chain.joint_indices[idx])
            urdf_joint = joints_by_child.get(name) if parent >= 0 else None
            rotation, translation = np.eye(3), np.zeros(3)
            if urdf_joint is not None and urdf_joint.origin is not None:
                rotation = _rpy_matrix(urdf_joint.origin.rpy or (0.0, 0.0, 0.0))
                translation = np.asarray(urdf_joint.origin.xyz or (0.0, 0.0, 0.0), dtype=np.float64)
            axis = np.asarray(urdf_joint.axis if urdf_joint is not None and urdf_joint.axis else (0, 0, 1), float)
            basis_t = None
            if kind == _REVOLUTE and not np.allclose(axis / np.linalg.norm(axis), (0.0, 0.0, 1.0)):
                basis = _axis_basis(axis)
                rotation, basis_t = rotation @ basis, basis.T
            self._frames.append(_Frame(name, parent, kind, joint, rotation, translation, basis_t, axis))
        #: Frames of the raw state: the child link of every movable joint, in joint order.
        by_joint = {f.joint: f.name for f in self._frames if f.kind != _FIXED}
        self.frame_names: list[str] = [by_joint[j] for j in range(len(self.joint_names))]
        self.ee_frame: str = ee or self.frame_names[-1]
        if self.ee_frame not in self.frame_names:
            self.frame_names.append(self.ee_frame)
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
            try:
                text = Path(urdf).read_text()
            except FileNotFoundError:
                msg = f"{urdf}: no such URDF file"
                raise UsageError(msg) from None
            except UnicodeDecodeError:
                msg = f"{urdf}: not a text URDF file"
                raise KinematicsError(msg) from None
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
