"""Robot models: a URDF's tree (parsed in ``urdf``), built by pytorch-kinematics, evaluated by a batched kernel.

The URDF's links and joints are read by ``ferlctl.kinematics.urdf`` (plain XML, checked to form one tree);
a mimic joint is an independent joint angle (noted). The cleaned XML then goes to pytorch-kinematics, which
gives the frame tree (BFS order, parents, joint types, joint order). Two things are done on top of it:

* exact origins: pytorch-kinematics converts URDF origins to float32 before building transforms,
  so its float64 path is only ~1e-6 accurate; we rebuild every static offset in float64 from our
  own parse;
* speed: frames are composed as rotation (3x3) and position parts, component by component over the
  whole batch (each column of a rotation one row of length 3B), so a frame is one small GEMM plus a
  cos/sin column mix for a revolute joint, instead of 4x4 matmuls per frame. The result equals
  ``chain.forward_kinematics_tensor`` (checked in the tests) and is differentiable. The raw state's
  columns (:meth:`RobotModel.state_columns`) get their gradient from the geometric Jacobian: the
  transpose of each joint's twist applied to the wrench the output gradients exert on the frames it
  moves (:class:`_StateColumns`), a dozen batched kernels instead of autograd replaying every frame
  (the planner's backward pass).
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
from torch.autograd.function import once_differentiable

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
        #: The frame each joint moves (its child link), in joint order.
        self._joint_frames = tuple(
            next(i for i, f in enumerate(self._frames) if f.kind != _FIXED and f.joint == j)
            for j in range(len(self.joint_names))
        )
        self._adjoints: dict[tuple[tuple[int, ...], torch.dtype], tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}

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
        wanted = self._wanted(q, names)
        rotation, position = _stacked(*self._compose(q), wanted)
        return rotation.permute(3, 0, 2, 1), position.permute(2, 0, 1)

    def state_columns(self, q: torch.Tensor, names: Sequence[str]) -> torch.Tensor:
        """(B, J + 12 F): the joint angles, then the named frames' rotations (row-major) and positions, as the
        raw state lays them out; differentiable in ``q`` by the geometric Jacobian."""
        wanted = self._wanted(q, names)
        if q.requires_grad and torch.is_grad_enabled():
            columns: torch.Tensor = _StateColumns.apply(q, self, wanted)
            return columns
        return self._columns(q, wanted)[0].T.contiguous()

    def _wanted(self, q: torch.Tensor, names: Sequence[str] | None) -> tuple[int, ...]:
        if q.ndim != 2 or q.shape[1] != len(self.joint_names):
            msg = f"expected joint angles of shape (B, {len(self.joint_names)}), got {tuple(q.shape)}"
            raise KinematicsError(msg)
        index = {f.name: i for i, f in enumerate(self._frames)}
        return tuple(index[n] for n in (names or self.frame_names))

    def _columns(
        self, q: torch.Tensor, wanted: tuple[int, ...]
    ) -> tuple[torch.Tensor, list[torch.Tensor], list[torch.Tensor], torch.Tensor, torch.Tensor]:
        """The state columns component-major (J + 12 F, B), every frame's rotation and position, and the wanted
        frames' stacked (F, 3, 3, B) and (F, 3, B)."""
        rotations, positions = self._compose(q)
        frames, batch = len(wanted), q.shape[0]
        rotation, position = _stacked(rotations, positions, wanted)
        rows = rotation.transpose(1, 2).reshape(9 * frames, batch)
        columns = torch.cat([q.T, rows, position.reshape(3 * frames, batch)])
        return columns, rotations, positions, rotation, position

    def _compose(self, q: torch.Tensor) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """World rotation and position of every frame, parents before children (pk's BFS order), component-major:
        a rotation is (3, 3B) with element [c, r * B + b] its column c, row r, of state b; a position (3, B).
        Products with a frame's fixed offsets are then one small GEMM over the whole batch."""
        batch = q.shape[0]
        angles = q.T
        cos, sin = torch.cos(angles).repeat(1, 3), torch.sin(angles).repeat(1, 3)  # (J, 3B), as a column's rows
        rotations: list[torch.Tensor] = []
        positions: list[torch.Tensor] = []
        for frame, (rot, trans, basis_t, axis) in zip(self._frames, self._tensors(q.dtype), strict=True):
            if frame.parent < 0:
                rotation = rot.T.reshape(3, 3, 1).expand(3, 3, batch).reshape(3, 3 * batch)
                position = trans.reshape(3, 1).expand(3, batch)
            else:
                parent_rot, parent_pos = rotations[frame.parent], positions[frame.parent]
                rotation = rot.T @ parent_rot
                position = parent_pos + (trans @ parent_rot).reshape(3, batch)
            if frame.kind == _REVOLUTE:
                c, s = cos[frame.joint], sin[frame.joint]
                x, y = rotation[0], rotation[1]
                rotation = torch.stack([c * x + s * y, c * y - s * x, rotation[2]])
                if basis_t is not None:
                    rotation = basis_t.T @ rotation
            elif frame.kind == _PRISMATIC:
                position = position + (axis @ rotation).reshape(3, batch) * angles[frame.joint]
            rotations.append(rotation)
            positions.append(position)
        return rotations, positions

    def joint_axes(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Per joint, in joint order: the frame it moves, its axis in that frame (J, 3), and whether it turns
        (True) or slides (J,)."""
        names = [self._frames[i].name for i in self._joint_frames]
        axes = np.array([self._frames[i].axis / np.linalg.norm(self._frames[i].axis) for i in self._joint_frames])
        return names, axes.reshape(-1, 3), np.array([self._frames[i].kind == _REVOLUTE for i in self._joint_frames])

    def _adjoint(self, wanted: tuple[int, ...], dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """What the gradient of frames ``wanted`` needs: which of them each joint moves (J, F), the joints' axes
        in their own frames (J, 3, 1, 1) and which joints turn rather than slide (J, 1, 1)."""
        if (wanted, dtype) not in self._adjoints:

            def lineage(i: int) -> set[int]:
                return {i} | (lineage(self._frames[i].parent) if self._frames[i].parent >= 0 else set())

            moved = [[float(joint in lineage(w)) for w in wanted] for joint in self._joint_frames]
            _, axes, turns = self.joint_axes()
            self._adjoints[wanted, dtype] = (
                torch.tensor(moved, dtype=dtype).reshape(len(self._joint_frames), len(wanted)),
                torch.tensor(axes, dtype=dtype).reshape(-1, 3, 1, 1),
                torch.tensor(turns).reshape(-1, 1, 1),
            )
        return self._adjoints[wanted, dtype]


def _stacked(
    rotations: list[torch.Tensor], positions: list[torch.Tensor], frames: Sequence[int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """Some frames' component-major rotations (F, c, r, B) and positions (F, 3, B), stacked."""
    rotation = torch.stack([rotations[i] for i in frames])
    return rotation.reshape(len(frames), 3, 3, -1), torch.stack([positions[i] for i in frames])


def _cross(a: torch.Tensor, b: torch.Tensor, dim: int) -> torch.Tensor:
    """a x b along ``dim`` (of size 3), component by component (linalg.cross is slow on short strided axes)."""
    a0, a1, a2 = a.unbind(dim)
    b0, b1, b2 = b.unbind(dim)
    return torch.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], dim)


class _StateColumns(torch.autograd.Function):
    """The raw state's robot columns, differentiable in the joint angles by the geometric Jacobian.

    A frame's output gradients (gp for its position p, gR for its rotation R) exert a force gp and a
    torque p x gp + sum_c R[:, c] x gR[:, c] about the origin. A revolute joint with world axis a through
    o turns every frame below it, so its angle's gradient is a . (torque - o x force) summed over those
    frames; a prismatic joint's is a . force. One (J, F) product sums each joint's frames.
    """

    @staticmethod
    def forward(  # type: ignore[override]
        ctx: Any, q: torch.Tensor, model: RobotModel, wanted: tuple[int, ...]
    ) -> torch.Tensor:
        columns, rotations, positions, rotation, position = model._columns(q, wanted)
        joints = model._joint_frames
        if joints != wanted:
            rotation_j, position_j = _stacked(rotations, positions, joints)
        else:
            rotation_j, position_j = rotation, position
        ctx.save_for_backward(rotation, position, rotation_j, position_j)
        ctx.adjoint = model._adjoint(wanted, q.dtype)
        return columns.T.contiguous()

    @staticmethod
    @once_differentiable
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, None, None]:  # type: ignore[override]
        rotation, position, joint_rotation, joint_position = ctx.saved_tensors  # (F, c, r, B), (F, 3, B), joints'
        moved, axes, turns = ctx.adjoint
        joints, frames, batch = len(moved), len(rotation), grad.shape[0]
        g = grad.T.contiguous()
        # A cost reads few frames' rotations (often only the end effector's) and the table penalty one height:
        # only the frames with a non-zero gradient are worked on (amax and amin: the fastest test of a row).
        nonzero = (g.amax(1) != 0) | (g.amin(1) != 0)
        turned = nonzero[joints : joints + 9 * frames].reshape(frames, 9).any(1).nonzero().flatten()
        pushed = nonzero[joints + 9 * frames :].reshape(frames, 3).any(1).nonzero().flatten()
        torque = g.new_zeros(joints, 3 * batch)
        if len(turned):
            grad_rotation = g[joints : joints + 9 * frames].reshape(frames, 3, 3, batch)[turned].transpose(1, 2)
            torque += moved[:, turned] @ _cross(rotation[turned], grad_rotation, 2).sum(1).reshape(len(turned), -1)
        force = g.new_zeros(joints, 3, batch)
        if len(pushed):
            grad_position = g[joints + 9 * frames :].reshape(frames, 3, batch)[pushed]
            torque += moved[:, pushed] @ _cross(position[pushed], grad_position, 1).reshape(len(pushed), -1)
            force = (moved[:, pushed] @ grad_position.reshape(len(pushed), -1)).reshape(joints, 3, batch)
        torque = torque.reshape(joints, 3, batch)
        moment = torch.where(turns, torque - _cross(joint_position, force, 1), force)
        axis = (joint_rotation * axes).sum(1)
        return (g[:joints] + (axis * moment).sum(1)).T, None, None
