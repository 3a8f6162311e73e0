"""The typestores recordings are decoded with, and the message definitions recordings embed in them."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ferlctl.errors import RecordingError

if TYPE_CHECKING:
    from pathlib import Path

    from rosbags.typesys.store import Typestore


def standard_typestore(fmt: str = "ros2") -> Typestore:
    """The typestore that recordings' embedded definitions are added to: empty for ROS1 (bags carry
    their own), ROS 2 Humble for the rest (schemas may be left out)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.EMPTY if fmt == "ros1" else Stores.ROS2_HUMBLE)


def register_schema(typestore: Typestore, name: str, encoding: str, text: str, path: Path) -> None:
    """Add a message definition embedded in ``path`` (ros1msg, ros2msg or ros2idl) unless already known."""
    from rosbags.typesys import TypesysError, get_types_from_idl, get_types_from_msg

    if name in typestore.fielddefs:
        return
    if not text.strip():
        msg = f"{path}: the recording carries no definition of {name}"
        raise RecordingError(msg)
    try:
        if encoding in {"ros2msg", "ros1msg"}:
            typestore.register(get_types_from_msg(text, name))
        elif encoding == "ros2idl":
            typestore.register(get_types_from_idl(text))
    except TypesysError as err:
        msg = f"{path}: the recording's definition of {name} does not parse ({err})"
        raise RecordingError(msg) from None
    missing = _undefined(typestore, name)
    if missing:
        msg = f"{path}: the recording's {encoding} schema of {name} leaves {missing} undefined"
        raise RecordingError(msg)


def _undefined(typestore: Typestore, name: str) -> str | None:
    """The first type that ``name`` needs (itself or a nested field's type) that the store lacks."""
    from rosbags.interfaces import Nodetype

    pending, seen = [name], set()
    while pending:
        current = pending.pop()
        if current in seen:
            continue
        seen.add(current)
        if current not in typestore.fielddefs:
            return current
        for _field, (nodetype, args) in typestore.fielddefs[current][1]:
            if nodetype == Nodetype.NAME:
                pending.append(str(args))
            elif nodetype in {Nodetype.ARRAY, Nodetype.SEQUENCE} and args[0][0] == Nodetype.NAME:
                pending.append(str(args[0][1]))
    return None
