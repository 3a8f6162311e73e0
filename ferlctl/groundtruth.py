"""Ground-truth features of the paper (appendix definitions), on raw states, in torch.

Each takes the (B, D) raw states of a :class:`StateLayout` and returns (B,) unnormalised values;
:func:`evaluate_gt` normalises by the maximum over the evaluation set, as the paper does. They are
batched and differentiable, so the simulated teacher can follow their gradients.

Users register their own: ``--gt module.path:function`` (a callable ``(states, layout) -> values``),
or by name through the ``ferlctl.ground_truths`` entry-point group of their package.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

import torch

from ferlctl.errors import FerlError, UsageError

if TYPE_CHECKING:
    from collections.abc import Callable

    from ferlctl.kinematics.layout import StateLayout


def _column(states: torch.Tensor, layout: StateLayout, name: str) -> torch.Tensor:
    try:
        return states[:, layout.columns.index(name)]
    except ValueError:
        msg = f"the states have no column {name!r} (needed by the ground truth)"
        raise UsageError(msg) from None


def _ee_xy(states: torch.Tensor, layout: StateLayout) -> torch.Tensor:
    ee = layout.ee_frame
    return torch.stack([_column(states, layout, f"{ee}.x"), _column(states, layout, f"{ee}.y")], 1)


def _object_xy(states: torch.Tensor, layout: StateLayout, name: str) -> torch.Tensor:
    if name not in layout.objects:
        msg = f"the scene has no object {name!r} (objects: {', '.join(layout.objects) or 'none'}); give a `scene`"
        raise UsageError(msg)
    return torch.stack([_column(states, layout, f"{name}.x"), _column(states, layout, f"{name}.y")], 1)


def table(states: torch.Tensor, layout: StateLayout) -> torch.Tensor:
    """End-effector height z above the table (z = 0)."""
    return _column(states, layout, f"{layout.ee_frame}.z")


def coffee(states: torch.Tensor, layout: StateLayout) -> torch.Tensor:
    """1 - (EE x-axis . world z): 0 with the cup upright, 2 upside down."""
    return 1.0 - _column(states, layout, f"{layout.ee_frame}.r20")


def _bump(distance: torch.Tensor, radius: float) -> torch.Tensor:
    return torch.clamp(radius - distance, min=0.0)


def laptop(states: torch.Tensor, layout: StateLayout) -> torch.Tensor:
    """max(0, 0.3 - ||EE_xy - laptop_xy||): a 0.3 m radius in the xy plane, any height."""
    return _bump(torch.linalg.vector_norm(_ee_xy(states, layout) - _object_xy(states, layout, "laptop"), dim=1), 0.3)


def human(states: torch.Tensor, layout: StateLayout) -> torch.Tensor:
    """The same 0.3 m bump around the human."""
    return _bump(torch.linalg.vector_norm(_ee_xy(states, layout) - _object_xy(states, layout, "human"), dim=1), 0.3)


def proxemics(states: torch.Tensor, layout: StateLayout) -> torch.Tensor:
    """Like ``human`` with the y-coordinates divided by 3: keep farther away in front than at the side."""
    delta = _ee_xy(states, layout) - _object_xy(states, layout, "human")
    scaled = torch.stack([delta[:, 0], delta[:, 1] / 3.0], 1)
    return _bump(torch.linalg.vector_norm(scaled, dim=1), 0.3)


def between_objects(states: torch.Tensor, layout: StateLayout) -> torch.Tensor:
    """Penalise the EE over two objects (radius 0.2 m) and, half as much, passing between them."""
    names = ["object1", "object2"] if {"object1", "object2"} <= set(layout.objects) else list(layout.objects[:2])
    if len(names) < 2:
        msg = "between_objects needs two objects in the scene"
        raise UsageError(msg)
    ee = _ee_xy(states, layout)
    o1, o2 = _object_xy(states, layout, names[0]), _object_xy(states, layout, names[1])
    d_obj = torch.minimum(torch.linalg.vector_norm(ee - o1, dim=1), torch.linalg.vector_norm(ee - o2, dim=1)) - 0.2
    segment = o2 - o1
    length2 = (segment * segment).sum(1)
    along = ((ee - o1) * segment).sum(1) / length2
    perpendicular = torch.abs(segment[:, 0] * (ee - o1)[:, 1] - segment[:, 1] * (ee - o1)[:, 0]) / length2.sqrt()
    inside = (along >= 0) & (along <= 1)
    d_between = torch.where(inside, 0.5 * (perpendicular - 0.2), torch.zeros_like(perpendicular))
    return torch.clamp(-torch.minimum(d_obj, d_between), min=0.0)


ENTRY_POINT_GROUP = "ferlctl.ground_truths"
BUILTIN: dict[str, Callable[[torch.Tensor, StateLayout], torch.Tensor]] = {
    "table": table,
    "coffee": coffee,
    "laptop": laptop,
    "human": human,
    "proxemics": proxemics,
    "between_objects": between_objects,
}
#: The subspace each built-in ground truth lives in (for "how often does selection pick it").
SUBSPACE_OF = {
    "table": "positions",
    "coffee": "ee_rotation",
    "laptop": "positions",
    "human": "positions",
    "proxemics": "positions",
    "between_objects": "positions",
}
#: The axes of the EE's position a positions feature depends on: a chosen group of positions counts as
#: the feature's subspace only if it holds them (``ee_xy`` is not table's, ``ee_z`` not laptop's).
AXES_OF = {"table": "z", "laptop": "xy", "human": "xy", "proxemics": "xy", "between_objects": "xy"}
_PARTIAL_AXES = {"ee_xy": "xy", "ee_z": "z", "ee_distances": "xy"}  # distances over the plane: xy
_POSITION_GROUPS = ("positions", "ee_position", *_PARTIAL_AXES)
_POSITION_PREFIXES = ("relative:", "ee_relative:")


def in_subspace(chosen: str, gt: str) -> bool:
    """Whether a chosen candidate (groups joined by +) is of ground truth ``gt``'s subspace: for a positions
    feature, every group holds positions (``positions``, ``ee_position``, ``ee_xy``, ``ee_z``, ``ee_distances``,
    ``relative:<o>``, ``ee_relative:<o>``) and together they hold the axes it depends on."""
    truth = SUBSPACE_OF.get(gt, gt)
    if truth != "positions":
        return chosen == truth
    groups = chosen.split("+")
    if not all(g in _POSITION_GROUPS or g.startswith(_POSITION_PREFIXES) for g in groups):
        return False
    held = {axis for g in groups for axis in _PARTIAL_AXES.get(g, "xyz")}
    return set(AXES_OF.get(gt, "xyz")) <= held


#: ``module:function`` ground truths the person typed in this run: only these are ever imported, so a file
#: (a REWARD.json, an IRL folder) that names one runs no code. Artefacts name built-ins and entry points.
_TYPED: set[str] = set()


def admit_typed(name: str) -> str:
    """Allow ``name`` to be imported if it is ``module:function``: the person typed it (a command-line value)."""
    if ":" in name:
        _TYPED.add(name)
    return name


def resolve(name: str) -> Callable[[torch.Tensor, StateLayout], torch.Tensor]:
    """A built-in ground truth by name, a registered entry point, or a typed ``package.module:function``."""
    if name in BUILTIN:
        return BUILTIN[name]
    from importlib.metadata import entry_points

    registered = {e.name: e for e in entry_points(group=ENTRY_POINT_GROUP)}
    if name in registered:
        return registered[name].load()  # type: ignore[no-any-return]
    if ":" in name:
        if name not in _TYPED:
            msg = (
                f"ground truth {name!r} names code to import, and a file never runs code: built in are "
                f"{', '.join(BUILTIN)}; register others as entry points (group {ENTRY_POINT_GROUP})"
            )
            raise UsageError(msg)
        module_name, _, attribute = name.partition(":")
        try:
            function = getattr(importlib.import_module(module_name), attribute)
        except (ImportError, AttributeError, ValueError) as err:
            msg = f"cannot import it ({err})"
            raise UsageError(msg, parameter="gt", value=name) from None
        if not callable(function):
            raise UsageError("not a function", parameter="gt", value=name)
        return function  # type: ignore[no-any-return]
    msg = f"unknown ground truth {name!r}; built in: {', '.join(BUILTIN)}, or module.path:function"
    raise UsageError(msg)


def evaluate_gt(name: str, states: torch.Tensor, layout: StateLayout) -> torch.Tensor:
    """Ground-truth values normalised to [0, 1] by their maximum over these states (paper protocol)."""
    try:
        values = resolve(name)(states, layout)
    except FerlError:
        raise
    except Exception as err:  # a user's function: any failure is theirs to read, in one line
        raise UsageError(
            f"the function failed on the states ({type(err).__name__}: {err})", parameter="gt", value=name
        ) from None
    if not isinstance(values, torch.Tensor) or values.shape != (len(states),) or not torch.isfinite(values).all():
        msg = "must return one finite value per state (a tensor of shape (B,))"
        raise UsageError(msg, parameter="gt", value=name)
    if not len(values):
        raise UsageError("no states to evaluate it on", parameter="gt", value=name)
    peak = values.max()
    return values / peak if float(peak) > 0 else values
