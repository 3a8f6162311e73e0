"""Files a user hands over (scenes, URDFs, CSVs): read bounded, as UTF-8 text, and YAML without its traps.

A scene or a URDF is a few kilobytes. Reading one must never follow a device or a FIFO (``/dev/zero`` as a
scene is read until memory runs out), a folder is named as a folder, and a file in another encoding is
refused in one line rather than decoded into nonsense. YAML is read with a safe loader that also refuses
aliases (an alias bomb grows to gigabytes), duplicate keys (the later one silently wins in PyYAML) and
nesting deeper than any scene needs; the document is checked as a stream of parser events before anything
is built, so an abusive file costs only its bytes.
"""

from __future__ import annotations

import functools
import os
import stat
from pathlib import Path
from typing import Any

from ferlctl.errors import FerlError, UsageError

#: The largest user text file read (a scene or URDF is kilobytes; a detailed URDF a few megabytes).
MAX_TEXT_BYTES = 16 * 1024 * 1024
#: The deepest YAML nesting a scene needs is 4 (objects -> name -> list); leave room, refuse the absurd.
MAX_YAML_DEPTH = 16


def read_user_text(path: Path, what: str, *, limit: int = MAX_TEXT_BYTES, error: type[FerlError] = UsageError) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes; ``what`` names it in errors ("scene file").

    A missing path is a usage error; a path that is no such file, too large or not UTF-8 raises ``error``.
    """
    try:
        info = os.stat(path)
    except FileNotFoundError:
        msg = f"{path}: no such {what}"
        raise UsageError(msg) from None
    except OSError as err:
        msg = f"{path}: cannot read the {what} ({err.strerror or err})"
        raise UsageError(msg) from None
    if stat.S_ISDIR(info.st_mode):
        msg = f"{path}: is a folder, not a {what}"
        raise error(msg)
    if not stat.S_ISREG(info.st_mode):
        msg = f"{path}: not a regular file (a device, FIFO or socket): a {what} must be a file"
        raise error(msg)
    if info.st_size > limit:
        msg = f"{path}: {info.st_size} bytes, larger than any {what} ({limit} bytes at most)"
        raise error(msg)
    try:
        with open(path, "rb") as handle:
            data = handle.read(limit + 1)
    except OSError as err:
        msg = f"{path}: cannot read the {what} ({err.strerror or err})"
        raise error(msg) from None
    if len(data) > limit:  # grew while we looked
        msg = f"{path}: larger than any {what} ({limit} bytes at most)"
        raise error(msg)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        msg = f"{path}: not UTF-8 text (byte {err.start}): save the {what} as UTF-8"
        raise error(msg) from None


def load_yaml(text: str, where: str) -> Any:
    """A YAML document read safely: no aliases, no duplicate keys, nesting at most ``MAX_YAML_DEPTH``."""
    import yaml

    try:
        depth = 0
        for event in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(event, yaml.AliasEvent):
                msg = f"{where}: YAML aliases (*{event.anchor}) are not accepted: write the values out"
                raise UsageError(msg)
            if isinstance(event, yaml.CollectionStartEvent):
                depth += 1
                if depth > MAX_YAML_DEPTH:
                    msg = f"{where}: YAML nested more than {MAX_YAML_DEPTH} levels deep"
                    raise UsageError(msg)
            elif isinstance(event, yaml.CollectionEndEvent):
                depth -= 1
        return yaml.load(text, Loader=_unique_key_loader())  # a SafeLoader subclass: plain data only
    except yaml.YAMLError as err:
        msg = f"{where}: not valid YAML ({str(err).splitlines()[0]})"
        raise UsageError(msg) from None


def _unique_mapping(loader: Any, node: Any, deep: bool = False) -> dict[Any, Any]:
    """A mapping whose keys are all different (PyYAML keeps the last of two equal keys without a word)."""
    import yaml

    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            duplicate = key in seen
        except TypeError:  # an unhashable key: let the constructor say so
            break
        if duplicate:
            mark = key_node.start_mark
            msg = f"the key {key!r} appears twice (line {mark.line + 1})"
            raise yaml.constructor.ConstructorError(None, None, msg, mark)
        seen.add(key)
    return dict(yaml.SafeLoader.construct_mapping(loader, node, deep=deep))


@functools.cache
def _unique_key_loader() -> type:
    """The safe loader with duplicate keys refused (built on first use: importing this module needs no yaml)."""
    import yaml

    class UniqueKeyLoader(yaml.SafeLoader):
        """The safe loader with duplicate keys refused."""

    UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _unique_mapping)
    return UniqueKeyLoader
