"""URDF parsing for the kinematics: links and joints only, as plain XML (no DOCTYPE, so no entity expansion).

Links by name; joints by type, parent, child, origin, axis and the position limits of revolute and prismatic
joints. Nothing else is read (visuals, velocity limits, ...): the other elements of <robot> are counted for one
note. The tree is checked here, so a broken file is refused with the element and the reason in one line. A joint
without an axis turns about x, as the URDF specification says (pytorch-kinematics alone would take z).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass

from ferlctl.errors import KinematicsError

_MOVABLE = ("revolute", "continuous", "prismatic")
_UNSUPPORTED = ("floating", "planar")
DEFAULT_AXIS = (1.0, 0.0, 0.0)  # the URDF specification's default
#: The deepest tree read: pytorch-kinematics builds chains recursively, and no robot arm is near this deep.
MAX_DEPTH = 256

_Vector = tuple[float, float, float]


@dataclass(frozen=True)
class UrdfJoint:
    """What the kinematics reads of a URDF joint: its type, its two links, its origin and axis, and its position
    limits (lower, upper; infinite for continuous joints and joints without a <limit>)."""

    name: str
    type: str
    parent: str
    child: str
    xyz: _Vector
    rpy: _Vector
    axis: _Vector
    mimic: bool
    limits: tuple[float, float] = (-math.inf, math.inf)


@dataclass(frozen=True)
class UrdfKinematics:
    """The links and joints of a URDF, checked to form one tree, and the count of elements left out."""

    name: str | None
    links: list[str]
    joints: list[UrdfJoint]
    ignored: dict[str, int]

    def xml(self) -> bytes:
        """The cleaned URDF for pytorch-kinematics: links by name, joints with explicit origin and axis."""
        robot = ET.Element("robot", {} if self.name is None else {"name": self.name})
        for link in self.links:
            ET.SubElement(robot, "link", {"name": link})
        for joint in self.joints:
            node = ET.SubElement(robot, "joint", {"name": joint.name, "type": joint.type})
            ET.SubElement(node, "parent", {"link": joint.parent})
            ET.SubElement(node, "child", {"link": joint.child})
            ET.SubElement(node, "origin", {"xyz": _text(joint.xyz), "rpy": _text(joint.rpy)})
            ET.SubElement(node, "axis", {"xyz": _text(joint.axis)})
        return ET.tostring(robot)

    def movable_leaves(self) -> list[str]:
        """Links moved by a movable joint with no movable joint below them: the candidate end effectors."""
        parents = {j.child: j.parent for j in self.joints}
        has_movable_below: set[str] = set()  # links with a movable joint somewhere below them
        for joint in self.joints:
            if joint.type in _MOVABLE:
                link = joint.parent
                while link not in has_movable_below:  # each link is marked once: linear in the tree's size
                    has_movable_below.add(link)
                    if link not in parents:
                        break
                    link = parents[link]
        return [j.child for j in self.joints if j.type in _MOVABLE and j.child not in has_movable_below]

    def ancestors(self, link: str) -> list[str]:
        """The links from ``link``'s parent up to the root."""
        parents = {j.child: j.parent for j in self.joints}
        chain = []
        while link in parents:
            link = parents[link]
            chain.append(link)
        return chain


def _text(vector: _Vector) -> str:
    """A vector as URDF text that reads back to the same floats."""
    return " ".join(repr(v) for v in vector)


class _NoDoctype(ET.TreeBuilder):
    """A tree builder that refuses a DOCTYPE, so no entity is ever declared or expanded."""

    def doctype(self, name: str, pubid: str | None, system: str | None) -> None:
        """Stop at the declaration."""
        msg = f"a DOCTYPE declaration (<!DOCTYPE {name}>): a robot model is plain XML, without entities"
        raise ValueError(msg)


def _malformed(source: str, detail: str) -> KinematicsError:
    """The one-line error for a URDF that cannot be a robot model."""
    return KinematicsError(f"{source}: malformed URDF: {detail}")


def _read_xml(text: str, source: str) -> ET.Element:
    """The XML tree of a URDF text (a leading byte-order mark or blank lines are allowed)."""
    parser = ET.XMLParser(target=_NoDoctype())
    try:
        parser.feed(text.lstrip("\ufeff \t\r\n"))
        return parser.close()
    except ET.ParseError as err:
        raise _malformed(source, f"not well-formed XML ({err})") from None
    except ValueError as err:
        raise _malformed(source, str(err)) from None


def _vector(source: str, where: str, node: ET.Element | None, attribute: str, default: _Vector) -> _Vector:
    """Three finite numbers from an attribute of ``node`` (``default`` when the element or attribute is absent)."""
    text = None if node is None else node.get(attribute)
    if node is None or text is None:
        return default
    try:
        x, y, z = (float(v) for v in text.split())
    except ValueError:
        x = y = z = math.nan
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise _malformed(source, f"{where}: <{_local(node)} {attribute}={text!r}> is not three finite numbers")
    return x, y, z


def _local(node: ET.Element) -> str:
    """An element's tag without its namespace."""
    return node.tag.rpartition("}")[2]


def _parse_joint(source: str, node: ET.Element, number: int, ns: str, links: set[str]) -> UrdfJoint:
    """One <joint>, with its links declared and its numbers finite."""
    name = node.get("name")
    if not name:
        raise _malformed(source, f"<joint> number {number} has no name")
    where = f"joint {name!r}"
    kind = node.get("type")
    if kind in _UNSUPPORTED:
        supported = "only revolute, continuous, prismatic and fixed joints are supported"
        raise _malformed(source, f"{where} is {kind}: {supported}")
    if kind not in (*_MOVABLE, "fixed"):
        raise _malformed(source, f"{where} has no type" if kind is None else f"{where} has an unknown type {kind!r}")
    ends = []
    for end in ("parent", "child"):
        element = node.find(ns + end)
        link = None if element is None else element.get("link")
        if not link:
            raise _malformed(source, f"{where} has no <{end} link=...>")
        if link not in links:
            raise _malformed(source, f"{where}: its {end} link {link!r} is not declared by a <link>")
        ends.append(link)
    origin = node.find(ns + "origin")
    xyz = _vector(source, where, origin, "xyz", (0.0, 0.0, 0.0))
    rpy = _vector(source, where, origin, "rpy", (0.0, 0.0, 0.0))
    axis = _vector(source, where, node.find(ns + "axis"), "xyz", DEFAULT_AXIS)
    if kind in _MOVABLE and not any(axis):
        raise _malformed(source, f"{where}: its <axis> is zero")
    limits = _limits(source, where, node.find(ns + "limit")) if kind in ("revolute", "prismatic") else None
    mimic = node.find(ns + "mimic") is not None
    return UrdfJoint(name, kind, ends[0], ends[1], xyz, rpy, axis, mimic, *([limits] if limits else []))


def _limits(source: str, where: str, node: ET.Element | None) -> tuple[float, float] | None:
    """The (lower, upper) position limits of a <limit> element (the URDF default 0 for an absent bound)."""
    if node is None:
        return None
    try:
        lower, upper = float(node.get("lower", "0")), float(node.get("upper", "0"))
    except ValueError:
        lower = upper = math.nan
    if not (math.isfinite(lower) and math.isfinite(upper) and lower <= upper):
        raise _malformed(
            source, f"{where}: <limit lower={node.get('lower')!r} upper={node.get('upper')!r}> is no range"
        )
    return lower, upper


def _check_tree(source: str, links: list[str], joints: list[UrdfJoint]) -> None:
    """Every link has at most one parent joint, no joints form a cycle, there is exactly one root, and the tree
    is at most ``MAX_DEPTH`` joints deep. Linear in the number of links and joints."""
    parent_of: dict[str, UrdfJoint] = {}
    children: dict[str, list[str]] = {}
    for joint in joints:
        if joint.child in parent_of:
            first = parent_of[joint.child].name
            raise _malformed(source, f"link {joint.child!r} is the child of two joints, {first!r} and {joint.name!r}")
        parent_of[joint.child] = joint
        children.setdefault(joint.parent, []).append(joint.child)
    roots = [link for link in links if link not in parent_of]
    depth = dict.fromkeys(roots, 0)
    todo = list(roots)
    while todo:
        link = todo.pop()
        for child in children.get(link, []):
            if child not in depth:
                depth[child] = depth[link] + 1
                if depth[child] > MAX_DEPTH:
                    detail = f"the tree is more than {MAX_DEPTH} joints deep (at link {child!r}): not a robot model"
                    raise _malformed(source, detail)
                todo.append(child)
    order = {link: i for i, link in enumerate(links)}
    for link in links:
        if link not in depth:  # following its parents never reaches a root: they loop
            path = [link]
            seen = {link}
            while (parent := parent_of[path[-1]].parent) not in seen:
                path.append(parent)
                seen.add(parent)
            loop = path[path.index(parent) :][::-1]  # parent to child
            start = loop.index(min(loop, key=order.__getitem__))  # begin where the file does
            loop = loop[start:] + loop[:start]
            names = ", ".join(repr(parent_of[child].name) for child in loop)
            raise _malformed(source, f"the joints {names} form a cycle ({' -> '.join([*loop, loop[0]])})")
    if len(roots) > 1:
        detail = f"{len(roots)} root links ({', '.join(roots)}): the joints must connect all links in one tree"
        raise _malformed(source, detail)


@dataclass(frozen=True)
class UrdfVisual:
    """One <visual> of a link, for drawing it: a mesh file (with its scale) or a box, cylinder or sphere
    (``size``: the box's three sides, the cylinder's radius and length, the sphere's radius), placed at
    ``xyz``/``rpy`` in the link's frame, with the colour its <material> gives (RGBA in [0, 1]) if any."""

    link: str
    shape: str
    size: tuple[float, ...]
    xyz: _Vector
    rpy: _Vector
    filename: str | None = None
    scale: _Vector = (1.0, 1.0, 1.0)
    rgba: tuple[float, float, float, float] | None = None


_SHAPES = {"box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",)}


def _numbers(source: str, where: str, node: ET.Element, attribute: str) -> tuple[float, ...]:
    """The finite numbers of a required attribute."""
    text = node.get(attribute)
    try:
        values = tuple(float(v) for v in (text or "").split())
    except ValueError:
        values = ()
    if not values or not all(math.isfinite(v) for v in values):
        raise _malformed(source, f"{where}: <{_local(node)} {attribute}={text!r}> is not finite numbers")
    return values


def _rgba(
    source: str, where: str, material: ET.Element | None, ns: str, named: dict[str, ET.Element]
) -> tuple[float, float, float, float] | None:
    """The colour of a <material>: its own <color>, else that of the robot's material of that name."""
    if material is None:
        return None
    colour = material.find(ns + "color")
    if colour is None and material.get("name") in named:
        colour = named[str(material.get("name"))].find(ns + "color")
    if colour is None:
        return None
    rgba = _numbers(source, where, colour, "rgba")
    if len(rgba) != 4:
        raise _malformed(source, f"{where}: <color rgba={colour.get('rgba')!r}> is not four numbers")
    return rgba[0], rgba[1], rgba[2], rgba[3]


def parse_visuals(text: str, source: str) -> list[UrdfVisual]:
    """Every link's <visual> elements, in file order (the kinematics reads none of them)."""
    root = _read_xml(text, source)
    ns = root.tag[: root.tag.index("}") + 1] if root.tag.startswith("{") else ""
    named = {m.get("name", ""): m for m in root.findall(ns + "material")}
    visuals = []
    for link in root.findall(ns + "link"):
        name = link.get("name", "")
        for number, visual in enumerate(link.findall(ns + "visual"), 1):
            where = f"link {name!r} visual {number}"
            origin = visual.find(ns + "origin")
            xyz = _vector(source, where, origin, "xyz", (0.0, 0.0, 0.0))
            rpy = _vector(source, where, origin, "rpy", (0.0, 0.0, 0.0))
            rgba = _rgba(source, where, visual.find(ns + "material"), ns, named)
            geometry = visual.find(ns + "geometry")
            shape = None if geometry is None or not len(geometry) else geometry[0]
            if shape is None:
                raise _malformed(source, f"{where}: no <geometry> shape")
            kind = _local(shape)
            if kind == "mesh":
                filename = shape.get("filename")
                if not filename:
                    raise _malformed(source, f"{where}: <mesh> without a filename")
                scale = _vector(source, where, shape, "scale", (1.0, 1.0, 1.0))
                visuals.append(UrdfVisual(name, kind, (), xyz, rpy, filename, scale, rgba))
            elif kind in _SHAPES:
                size = tuple(v for a in _SHAPES[kind] for v in _numbers(source, where, shape, a))
                if len(size) != (3 if kind == "box" else len(_SHAPES[kind])):
                    raise _malformed(source, f"{where}: <{kind}> needs {' and '.join(_SHAPES[kind])}")
                visuals.append(UrdfVisual(name, kind, size, xyz, rpy, rgba=rgba))
            else:
                raise _malformed(source, f"{where}: unknown shape <{kind}>")
    return visuals


def parse_urdf(text: str, source: str) -> UrdfKinematics:
    """The links and joints of a URDF text, checked; everything else is counted and left out."""
    root = _read_xml(text, source)
    ns = root.tag[: root.tag.index("}") + 1] if root.tag.startswith("{") else ""
    if root.tag != ns + "robot":
        raise _malformed(source, f"the top element is <{_local(root)}>, not <robot>")
    xacro = [_local(node) for node in root.iter() if node.tag.startswith("{") and "xacro" in node.tag.partition("}")[0]]
    if xacro:
        raise _malformed(source, f"unexpanded xacro (<xacro:{xacro[0]}>): expand it with xacro first")
    links: list[str] = []
    declared: set[str] = set()
    for number, node in enumerate(root.findall(ns + "link"), 1):
        name = node.get("name")
        if not name:
            raise _malformed(source, f"<link> number {number} has no name")
        if name in declared:
            raise _malformed(source, f"link {name!r} is declared twice")
        links.append(name)
        declared.add(name)
    if not links:
        raise _malformed(source, "no <link> elements")
    joints: list[UrdfJoint] = []
    joint_names: set[str] = set()
    for number, node in enumerate(root.findall(ns + "joint"), 1):
        joint = _parse_joint(source, node, number, ns, declared)
        if joint.name in joint_names:
            raise _malformed(source, f"joint {joint.name!r} is declared twice")
        joints.append(joint)
        joint_names.add(joint.name)
    _check_tree(source, links, joints)
    ignored = Counter(_local(node) for node in root if node.tag not in (ns + "link", ns + "joint"))
    return UrdfKinematics(root.get("name"), links, joints, dict(ignored))
