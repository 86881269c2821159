"""Mount a hand on an arm: one URDF from two, joined at the arm's flange by a fixed joint.

Users buy arms and hands apart; their URDFs come apart too. :func:`mount_hand` puts the hand's root
link on an arm link (the flange, e.g. ``tool0``) with a new fixed joint whose ``<origin xyz rpy>``
is the hand root's pose in the flange frame::

    text = mount_hand('ur5.urdf', 'allegro_right_hand.urdf', flange='tool0', xyz=(0, 0, 0.095))
    Path('ur5_allegro.urdf').write_text(text)

Nothing is renamed: the result holds every element of the arm, then every element of the hand,
then the new joint ``<flange>_to_<hand root>``. A link or joint name used by both files (or by the
new joint) is an error naming it; a top-level ``<material>`` defined by both is kept once when the
two definitions are equal and is an error otherwise.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.urdf.description import check_urdf_bytes, parse_urdf


def _read(source: str | Path) -> tuple[ET.Element, str]:
    """The ``<robot>`` element of a URDF given as a path or as XML text, and its name for messages."""
    if isinstance(source, str) and source.lstrip().startswith('<'):
        text, where = source, '<urdf text>'
    else:
        path = Path(source)
        if not path.is_file():
            raise RobotDescriptionError(f'robot description {path} does not exist (give a URDF file)')
        check_urdf_bytes(path.stat().st_size, str(path))  # before it is read
        text, where = path.read_text(), str(path)
    parse_urdf(text, where)  # every check of a single URDF, with its messages
    return ET.fromstring(text), where


def _names(root: ET.Element, tag: str) -> list[str]:
    return [e.get('name') for e in root.findall(tag)]


def _same(a: ET.Element, b: ET.Element) -> bool:
    """Equal elements: tag, attributes, text and children (whitespace between elements ignored)."""
    return (a.tag == b.tag and a.attrib == b.attrib and (a.text or '').strip() == (b.text or '').strip()
            and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b)))


def mount_hand(arm: str | Path, hand: str | Path, flange: str, xyz: Sequence[float] = (0.0, 0.0, 0.0),
               rpy: Sequence[float] = (0.0, 0.0, 0.0), name: str | None = None) -> str:
    """One URDF: the hand's root link fixed to the arm's ``flange`` link.

    Args:
        arm: the arm's URDF (a path, or the XML text).
        hand: the hand's URDF (a path, or the XML text).
        flange: the arm link the hand is mounted on.
        xyz: position of the hand's root link in the flange frame (m).
        rpy: orientation of the hand's root link in the flange frame (URDF roll, pitch, yaw; rad).
        name: the ``<robot name>`` of the result (default ``<arm name>_<hand name>``).

    Returns:
        The URDF text.

    Raises:
        RobotDescriptionError: for an invalid input URDF, a flange that is not an arm link, a hand
            without exactly one root link, or a name both files use.
    """
    arm_root, arm_where = _read(arm)
    hand_root, hand_where = _read(hand)
    arm_links = _names(arm_root, 'link')
    if flange not in arm_links:
        raise RobotDescriptionError(f'{arm_where}: flange {flange!r} is not a <link> of the arm')
    children = {e.find('child').get('link') for e in hand_root.findall('joint')}
    roots = [lk for lk in _names(hand_root, 'link') if lk not in children]
    if len(roots) != 1:
        raise RobotDescriptionError(f'{hand_where}: the hand must have exactly one root link, found {roots}')
    joint_name = f'{flange}_to_{roots[0]}'
    for tag in ('link', 'joint'):
        shared = sorted(set(_names(arm_root, tag)) & set(_names(hand_root, tag)))
        if shared:
            raise RobotDescriptionError(
                f'{arm_where} and {hand_where} both have <{tag}> named {", ".join(map(repr, shared))}; '
                'rename them in one file before mounting')
    if joint_name in _names(arm_root, 'joint') + _names(hand_root, 'joint'):
        raise RobotDescriptionError(f'the mounting joint name {joint_name!r} is already used by a joint')
    for values, what in ((xyz, 'xyz'), (rpy, 'rpy')):
        if len(values) != 3:
            raise RobotDescriptionError(f'mount {what} must be 3 numbers, got {list(values)}')
    out = ET.Element('robot', {'name': name or f'{arm_root.get("name", "arm")}_{hand_root.get("name", "hand")}'})
    materials = {e.get('name'): e for e in arm_root.findall('material')}
    for element in arm_root:
        out.append(element)
    for element in hand_root:
        if element.tag == 'material' and element.get('name') in materials:
            if not _same(element, materials[element.get('name')]):
                raise RobotDescriptionError(
                    f'{arm_where} and {hand_where} define <material name="{element.get("name")}"> differently')
            continue
        out.append(element)
    joint = ET.SubElement(out, 'joint', {'name': joint_name, 'type': 'fixed'})
    ET.SubElement(joint, 'parent', {'link': flange})
    ET.SubElement(joint, 'child', {'link': roots[0]})
    ET.SubElement(joint, 'origin', {'xyz': ' '.join(repr(float(v)) for v in xyz),
                                    'rpy': ' '.join(repr(float(v)) for v in rpy)})
    ET.indent(out)
    return '<?xml version="1.0"?>\n' + ET.tostring(out, encoding='unicode') + '\n'
