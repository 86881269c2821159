"""Reading a planar robot description (URDF): its links and joints, checked to lie in the x-y plane.

This module knows URDF, not the SCARA: it returns the joints as written (type, parent and child
links, origin, axis, limits, mimic) and refuses what a planar model cannot describe (joint types
other than revolute, prismatic and fixed; origins off the x-y plane). Reading them as an arm and
a hand is :meth:`grasp_ik_ros.robots.scara.model.RobotModel.from_urdf`'s job.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.resources import default_robot_description

#: Largest out-of-plane offset, roll, pitch or axis component accepted as zero.
PLANAR_TOL = 1e-9


@dataclass
class UrdfJoint:
    """A joint of the URDF as written.

    Attributes:
        name: joint name.
        kind: ``'revolute'``, ``'prismatic'`` or ``'fixed'``.
        parent: parent link.
        child: child link.
        xyz: origin translation (3 values).
        rpy: origin roll, pitch, yaw (3 values).
        axis: joint axis (3 values; the URDF default ``1 0 0`` when absent).
        lower: lower limit (0 for fixed joints).
        upper: upper limit (0 for fixed joints).
        mimic: ``(joint, multiplier, offset)`` of a ``<mimic>`` joint, else None.
    """

    name: str
    kind: str
    parent: str
    child: str
    xyz: list[float]
    rpy: list[float]
    axis: list[float]
    lower: float
    upper: float
    mimic: tuple[str, float, float] | None


def read_urdf(path: str | Path | None) -> tuple[str, str]:
    """The text of a URDF file and its name for messages (None: the package's robot description).

    Raises:
        RobotDescriptionError: when the file is missing or cannot be read.
    """
    if path is None:
        path = default_robot_description()
    p = Path(path)
    if not p.is_file():
        what = 'is not a file' if p.exists() else 'does not exist'
        raise RobotDescriptionError(f'robot description {p} {what} (give a URDF file)')
    try:
        return p.read_text(), str(path)
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotDescriptionError(f'robot description {p} cannot be read: {exc}') from None


def _floats(text: str | None, count: int, default: float = 0.0, what: str = 'a value') -> list[float]:
    if text is None:
        return [default] * count
    try:
        vals = [float(v) for v in text.split()]
    except ValueError:
        raise RobotDescriptionError(f'{what}: expected {count} numbers, got {text!r}') from None
    if len(vals) != count or not all(math.isfinite(v) for v in vals):
        raise RobotDescriptionError(f'{what}: expected {count} finite numbers, got {text!r}')
    return vals


def parse_urdf(text: str, source: str) -> tuple[str, dict[str, UrdfJoint], set[str]]:
    """The robot name, its joints by name and its link names, from URDF text.

    Args:
        text: the URDF.
        source: where the text comes from (for messages).

    Raises:
        RobotDescriptionError: on invalid XML, missing attributes or limits, unsupported joint
            types, or joints leaving the x-y plane.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotDescriptionError(f'{source}: not valid XML: {exc}') from None
    if root.tag != 'robot':
        raise RobotDescriptionError(f'{source}: root element is <{root.tag}>, expected <robot>')
    links: set[str] = set()
    for link in root.findall('link'):
        lname = link.get('name')
        if not lname:
            raise RobotDescriptionError(f'{source}: a <link> has no name')
        links.add(lname)
    joints: dict[str, UrdfJoint] = {}
    for j in root.findall('joint'):
        name, kind = j.get('name'), j.get('type')
        parent, child = j.find('parent'), j.find('child')
        if name is None or kind is None or parent is None or child is None \
                or parent.get('link') is None or child.get('link') is None:
            raise RobotDescriptionError(f'{source}: a <joint> lacks name, type, parent link or child link')
        if name in joints:
            raise RobotDescriptionError(f'{source}: two joints are named {name!r}; joint names must be unique')
        origin = j.find('origin')
        axis = j.find('axis')
        limit = j.find('limit')
        mimic = j.find('mimic')
        lower = upper = 0.0
        if kind in ('revolute', 'prismatic'):
            if limit is None or limit.get('lower') is None or limit.get('upper') is None:
                raise RobotDescriptionError(f'{source}: joint {name!r} needs <limit lower="..." upper="...">')
            lower, upper = (_floats(limit.get(k), 1, what=f'{source}: joint {name!r} limit {k}')[0]
                            for k in ('lower', 'upper'))
            if lower > upper:
                raise RobotDescriptionError(f'{source}: joint {name!r} has lower limit {lower:g} > upper {upper:g}')
        elif kind != 'fixed':
            raise RobotDescriptionError(
                f'{source}: joint {name!r} has type {kind!r}; this planar model supports '
                'revolute, prismatic and fixed joints'
            )
        where = f'{source}: joint {name!r}'
        axis_xyz = [1.0, 0.0, 0.0]  # the URDF default
        if axis is not None and axis.get('xyz') is not None:
            axis_xyz = _floats(axis.get('xyz'), 3, what=f'{where} <axis xyz>')
        if kind != 'fixed' and math.hypot(*axis_xyz) < 1e-12:
            raise RobotDescriptionError(f'{where} has a zero-length axis')
        mim = None
        if mimic is not None:
            if not mimic.get('joint'):
                raise RobotDescriptionError(f'{where}: <mimic> needs a joint attribute')
            mim = (mimic.get('joint'), _floats(mimic.get('multiplier'), 1, 1.0, f'{where} mimic multiplier')[0],
                   _floats(mimic.get('offset'), 1, 0.0, f'{where} mimic offset')[0])
        joint = joints[name] = UrdfJoint(
            name, kind, parent.get('link'), child.get('link'),
            _floats(origin.get('xyz') if origin is not None else None, 3, what=f'{where} <origin xyz>'),
            _floats(origin.get('rpy') if origin is not None else None, 3, what=f'{where} <origin rpy>'),
            axis_xyz, lower, upper, mim,
        )
        if abs(joint.xyz[2]) > PLANAR_TOL or abs(joint.rpy[0]) > PLANAR_TOL or abs(joint.rpy[1]) > PLANAR_TOL:
            raise RobotDescriptionError(
                f'{source}: joint {name!r} leaves the x-y plane (origin z, roll and pitch must be 0 '
                'for this planar model)'
            )
    return root.get('name', 'robot'), joints, links
