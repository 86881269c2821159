"""A URDF read into plain values: links, joints (origin, axis, limits, mimic) and the tree they form.

Only kinematics is read: meshes, inertia and materials are ignored, so ``package://`` URIs need
not resolve. Every refusal is a :class:`~grasp_ik_ros.errors.RobotDescriptionError` that names the
file and the element (``<joint name="...">``).

Conventions (URDF): ``<origin xyz rpy>`` is the joint frame in its parent link's frame, with
``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``; ``<axis>`` is in the joint frame (default ``1 0 0``,
normalized here); a ``<mimic joint multiplier offset>`` joint moves as
``multiplier * leader + offset``.

**Limits** (:data:`MAX_URDF_BYTES`, :data:`MAX_URDF_JOINTS`, :data:`MAX_URDF_LINKS`): a larger
description is refused in one line naming the limit, its size checked before the text is read or
parsed, its element counts before any joint is built. They stand far above real robots (the largest of
example-robot-data's URDFs, TIAGo dual: 211 kB, 129 joints, 130 links) and keep every later step in
bounded memory.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np

from grasp_ik_ros.errors import RobotDescriptionError

#: Largest URDF read (bytes): 40 times TIAGo dual's 211 kB, the largest of example-robot-data's URDFs
#: (meshes are separate files); ElementTree holds about 8 times the text while parsing.
MAX_URDF_BYTES = 8 * 2**20
#: Most ``<joint>`` elements: 8 times TIAGo dual's 129 (a humanoid with two hands has about 100).
#: The kinematics and the partial IK grow linearly with the joints on the contact paths.
MAX_URDF_JOINTS = 1000
#: Most ``<link>`` elements (a tree of :data:`MAX_URDF_JOINTS` joints has one link more).
MAX_URDF_LINKS = MAX_URDF_JOINTS + 1


class UrdfJointType(str, Enum):
    """URDF joint types (a ``str`` enum: ``UrdfJointType.FIXED == 'fixed'``)."""

    REVOLUTE = 'revolute'
    CONTINUOUS = 'continuous'
    PRISMATIC = 'prismatic'
    FIXED = 'fixed'
    FLOATING = 'floating'
    PLANAR = 'planar'

    @property
    def moving(self) -> bool:
        """True for the one-degree-of-freedom joints this package models (revolute, continuous, prismatic)."""
        return self in (UrdfJointType.REVOLUTE, UrdfJointType.CONTINUOUS, UrdfJointType.PRISMATIC)


@dataclass(frozen=True)
class Mimic:
    """A ``<mimic>`` element: the joint moves as ``multiplier * leader + offset``.

    Attributes:
        joint: the leader joint's name.
        multiplier: gain.
        offset: offset (rad or m).
    """

    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class UrdfJoint:
    """A joint as the URDF gives it.

    Attributes:
        name: joint name.
        type: the joint type.
        parent: parent link.
        child: child link.
        origin: (4, 4) joint frame in the parent link's frame.
        axis: (3,) unit axis in the joint frame.
        lower: lower limit (revolute, prismatic; -pi for continuous joints; 0 otherwise).
        upper: upper limit (revolute, prismatic; +pi for continuous joints; 0 otherwise).
        mimic: the ``<mimic>`` element, or None.
    """

    name: str
    type: UrdfJointType
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    mimic: Mimic | None = None


@dataclass(frozen=True)
class UrdfDescription:
    """The kinematic content of a URDF.

    Attributes:
        name: the ``<robot name>``.
        links: link names in document order.
        joints: joints in document order.
        source: where it came from (a path, or ``'<urdf text>'``), for messages.
    """

    name: str
    links: tuple[str, ...]
    joints: tuple[UrdfJoint, ...]
    source: str

    @property
    def joint_by_child(self) -> dict[str, UrdfJoint]:
        """The joint above each link (the root link has none)."""
        return {j.child: j for j in self.joints}

    @property
    def joint_by_name(self) -> dict[str, UrdfJoint]:
        """Joints by name."""
        return {j.name: j for j in self.joints}

    @property
    def roots(self) -> list[str]:
        """Links without a parent joint (a valid URDF has exactly one)."""
        children = {j.child for j in self.joints}
        return [lk for lk in self.links if lk not in children]

    def path(self, base: str, tip: str) -> list[UrdfJoint]:
        """The joints from ``base`` down to ``tip`` (base first).

        Raises:
            RobotDescriptionError: when a link is not in the URDF or ``tip`` is not below ``base``.
        """
        for what, link in (('base frame', base), ('tip link', tip)):
            if link not in self.links:
                more = f', ... ({len(self.links)} links)' if len(self.links) > 20 else ''
                raise RobotDescriptionError(f'{self.source}: {what} {link!r} is not a <link> of this URDF '
                                            f'(links: {", ".join(self.links[:20])}{more})')
        by_child = self.joint_by_child
        out: list[UrdfJoint] = []
        link = tip
        while link != base:
            joint = by_child.get(link)
            if joint is None:
                raise RobotDescriptionError(
                    f'{self.source}: tip link {tip!r} is not below the base frame {base!r} '
                    f'(its chain goes up to the root link {link!r})')
            out.append(joint)
            link = joint.parent
        return out[::-1]


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The URDF rotation ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (3, 3)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def transform(xyz, rpy) -> np.ndarray:
    """A (4, 4) homogeneous transform from URDF ``xyz`` and ``rpy``."""
    out = np.eye(4)
    out[:3, :3] = rpy_matrix(*rpy)
    out[:3, 3] = xyz
    return out


def _numbers(text: str | None, count: int, default: list[float], where: str) -> list[float]:
    if text is None:
        return list(default)
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        raise RobotDescriptionError(f'{where}: expected {count} numbers, got {text!r}') from None
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise RobotDescriptionError(f'{where}: expected {count} finite numbers, got {text!r}')
    return values


def _joint(element: ET.Element, source: str) -> UrdfJoint:
    name = element.get('name')
    if not name:
        raise RobotDescriptionError(f'{source}: a <joint> has no name attribute')
    where = f'{source}: <joint name="{name}">'
    try:
        kind = UrdfJointType(element.get('type'))
    except ValueError:
        raise RobotDescriptionError(
            f'{where} has type {element.get("type")!r}; valid: {", ".join(t.value for t in UrdfJointType)}') from None
    parent, child = element.find('parent'), element.find('child')
    if parent is None or child is None or not parent.get('link') or not child.get('link'):
        raise RobotDescriptionError(f'{where} needs <parent link="..."/> and <child link="..."/>')
    origin = element.find('origin')
    xyz = _numbers(origin.get('xyz') if origin is not None else None, 3, [0.0] * 3, f'{where} <origin xyz>')
    rpy = _numbers(origin.get('rpy') if origin is not None else None, 3, [0.0] * 3, f'{where} <origin rpy>')
    axis_element = element.find('axis')
    axis = np.array(_numbers(axis_element.get('xyz') if axis_element is not None else None, 3, [1.0, 0.0, 0.0],
                             f'{where} <axis xyz>'))
    norm = float(np.linalg.norm(axis))
    if kind.moving and norm < 1e-12:
        raise RobotDescriptionError(f'{where} has a zero-length <axis>; give a direction such as "0 0 1"')
    lower = upper = 0.0
    if kind in (UrdfJointType.REVOLUTE, UrdfJointType.PRISMATIC):
        limit = element.find('limit')
        if limit is None or limit.get('lower') is None or limit.get('upper') is None:
            raise RobotDescriptionError(
                f'{where} is {kind.value} but has no <limit lower="..." upper="..."/>: give both limits')
        lower = _numbers(limit.get('lower'), 1, [0.0], f'{where} <limit lower>')[0]
        upper = _numbers(limit.get('upper'), 1, [0.0], f'{where} <limit upper>')[0]
        if lower > upper:
            raise RobotDescriptionError(f'{where} has <limit lower="{lower:g}"> above upper="{upper:g}"')
    elif kind is UrdfJointType.CONTINUOUS:
        lower, upper = -math.pi, math.pi
    mimic = None
    mimic_element = element.find('mimic')
    if mimic_element is not None:
        leader = mimic_element.get('joint')
        if not leader:
            raise RobotDescriptionError(f'{where} <mimic> needs a joint attribute (the joint it follows)')
        mimic = Mimic(leader,
                      _numbers(mimic_element.get('multiplier'), 1, [1.0], f'{where} <mimic multiplier>')[0],
                      _numbers(mimic_element.get('offset'), 1, [0.0], f'{where} <mimic offset>')[0])
    return UrdfJoint(name, kind, parent.get('link'), child.get('link'), transform(xyz, rpy),
                     axis / norm if norm > 0 else axis, lower, upper, mimic)


def parse_urdf(text: str, source: str = '<urdf text>') -> UrdfDescription:
    """Read a URDF document.

    Args:
        text: the XML.
        source: where it came from (named in every error).

    Raises:
        RobotDescriptionError: on XML that does not parse, a root other than ``<robot>``, unnamed
            or duplicate links or joints, a joint whose links are missing, a link with two parents,
            bad numbers, missing limits, or a ``<mimic>`` of an unknown joint or in a cycle.
    """
    check_urdf_bytes(len(text), source)  # before ElementTree parses it
    root = robot_root(text, source, 'a URDF')
    check_urdf_counts(root, source)
    links: list[str] = []
    link_set: set[str] = set()
    for element in root.findall('link'):
        name = element.get('name')
        if not name:
            raise RobotDescriptionError(f'{source}: a <link> has no name attribute')
        if name in link_set:
            raise RobotDescriptionError(f'{source}: two <link name="{name}"> elements; link names must be unique')
        links.append(name)
        link_set.add(name)
    joints: list[UrdfJoint] = []
    names: set[str] = set()
    parents: dict[str, str] = {}
    for element in root.findall('joint'):
        joint = _joint(element, source)
        where = f'{source}: <joint name="{joint.name}">'
        if joint.name in names:
            raise RobotDescriptionError(f'{where} appears twice; joint names must be unique')
        for role, link in (('parent', joint.parent), ('child', joint.child)):
            if link not in link_set:
                raise RobotDescriptionError(f'{where} names {role} link {link!r}, which is not a <link> of the URDF')
        if joint.child in parents:
            raise RobotDescriptionError(
                f'{where}: link {joint.child!r} already has parent joint {parents[joint.child]!r}; '
                'a URDF is a tree (one parent joint per link)')
        names.add(joint.name)
        parents[joint.child] = joint.name
        joints.append(joint)
    description = UrdfDescription(root.get('name', 'robot'), tuple(links), tuple(joints), source)
    _check_mimics(description)
    return description


def _check_mimics(description: UrdfDescription) -> None:
    """Every mimic chain ends at an independent moving joint (each joint walked once: linear in the joints)."""
    by_name = description.joint_by_name
    done: set[str] = set()  # joints whose chain is known to end well
    for joint in description.joints:
        seen = [joint.name]
        on_path = {joint.name}
        cur = joint
        while cur.mimic is not None and cur.name not in done:
            where = f'{description.source}: <joint name="{cur.name}"> <mimic joint="{cur.mimic.joint}">'
            leader = by_name.get(cur.mimic.joint)
            if leader is None:
                raise RobotDescriptionError(f'{where} follows a joint that is not in the URDF')
            if not leader.type.moving:
                raise RobotDescriptionError(f'{where} follows a {leader.type.value} joint; '
                                            'a mimic must follow a revolute, continuous or prismatic joint')
            if leader.name in on_path:
                cycle = ' -> '.join(seen + [leader.name])
                raise RobotDescriptionError(f'{description.source}: mimic cycle {cycle}; '
                                            'a chain of <mimic> joints must end at an independent joint')
            seen.append(leader.name)
            on_path.add(leader.name)
            cur = leader
        done.update(seen)


def robot_root(text: str, source: str, kind: str) -> ET.Element:
    """The ``<robot>`` root element of a URDF or SRDF text (``kind``: 'a URDF', 'an SRDF', in the error).

    Raises:
        RobotDescriptionError: not valid XML, or a root other than ``<robot>`` (naming ``source``).
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotDescriptionError(f'{source}: not valid XML: {exc}') from None
    if root.tag != 'robot':
        raise RobotDescriptionError(f'{source}: the root element is <{root.tag}>; {kind} has <robot>')
    return root


def check_urdf_bytes(size: int, source: str) -> None:
    """Refuse a URDF of more than :data:`MAX_URDF_BYTES` (``size``: its bytes, or characters of a text).

    Raises:
        RobotDescriptionError: one line naming the size and the limit.
    """
    if size > MAX_URDF_BYTES:
        raise RobotDescriptionError(
            f'{source}: the URDF has {size} bytes, more than the {MAX_URDF_BYTES} read (MAX_URDF_BYTES, '
            f"{MAX_URDF_BYTES // 2**20} MiB: 40 times the largest real robot's); meshes belong in separate files")


def check_urdf_counts(root: ET.Element, source: str) -> None:
    """Refuse a ``<robot>`` of more than :data:`MAX_URDF_JOINTS` joints or :data:`MAX_URDF_LINKS` links.

    Raises:
        RobotDescriptionError: one line naming the count and the limit.
    """
    for tag, most, name in (('joint', MAX_URDF_JOINTS, 'MAX_URDF_JOINTS'), ('link', MAX_URDF_LINKS, 'MAX_URDF_LINKS')):
        count = sum(1 for _ in root.iterfind(tag))
        if count > most:
            raise RobotDescriptionError(
                f'{source}: the URDF has {count} <{tag}> elements, more than the {most} accepted ({name}; a '
                'humanoid with two hands has about 100 joints)')


def check_urdf_limits(text: str, source: str = '<urdf text>') -> None:
    """Refuse a URDF text over the limits (bytes, joints, links); XML that does not parse passes (its parser says why).

    For the readers that do not go through :func:`parse_urdf` (the SCARA family's).

    Raises:
        RobotDescriptionError: one line naming the limit exceeded.
    """
    check_urdf_bytes(len(text), source)
    try:
        root = ET.fromstring(text)
    except ET.ParseError:
        return
    check_urdf_counts(root, source)


def load_urdf(path: str | Path) -> UrdfDescription:
    """Read a URDF file (see :func:`parse_urdf`).

    Raises:
        RobotDescriptionError: when the file is missing, unreadable or not a valid URDF.
    """
    p = Path(path)
    if not p.is_file():
        what = 'is not a file' if p.exists() else 'does not exist'
        raise RobotDescriptionError(f'robot description {p} {what} (give a URDF file)')
    try:
        check_urdf_bytes(p.stat().st_size, str(p))  # before anything is read
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotDescriptionError(f'robot description {p} cannot be read: {exc}') from None
    return parse_urdf(text, str(p))


def read_description(source: str | Path) -> UrdfDescription:
    """A URDF from a path or from the XML itself (text starting with ``<``), as ``robot_description`` may be."""
    if isinstance(source, str) and source.lstrip().startswith('<'):
        return parse_urdf(source)
    return load_urdf(source)
