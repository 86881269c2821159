"""The hand description: which links touch the object, and how (a short YAML file beside the URDF).

::

    base_frame: world              # the frame of the contacts: a link of the URDF
    fingers:                       # the finger order of the answers' assignment
      - name: thumb
        tip_link: link_15.0_tip    # the URDF link that carries the contact point
        contact_offset: [0, 0, 0]  # the contact point in tip_link's frame, metres (default: its origin)
        pad_normal: [1, 0, 0]      # optional: the direction this finger presses, in tip_link's frame;
                                   #   when given, the friction cone is checked against it
    friction: 0.5                  # optional (default 0.5)
    hierarchy: [joint_a, ...]      # optional: joints, most relevant first
    home: {joint_a: 0.3, ...}      # optional: the posture preferred when there are no examples
    posture_joints: [elbow_joint]  # optional: joints whose signs name the posture classes
    partial_ik: numeric            # optional: numeric (default) or closed_form (the planar SCARA's)

Those keys and no others: a typo is an error, not a silently ignored setting (a key of the other
level says where it belongs: ``fingers[0].friction: "friction" belongs at the top level``). Every
error is a :class:`HandDescriptionError` naming the file and the field (``fingers[1].pad_normal``)
and what would be valid. The links and joints named here are checked against the URDF when the
robot is built (:meth:`grasp_ik_ros.robots.urdf.robot.UrdfRobot.from_files`), with the same kind of
message. Limits, refused in one line: :data:`MAX_HAND_BYTES`, :data:`MAX_FINGERS`,
:data:`MAX_POSTURE_JOINTS`.
"""

from __future__ import annotations

import math
import numbers
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

from grasp_ik_ros.core.config import DEFAULT_FRICTION
from grasp_ik_ros.core.keys import key_problem
from grasp_ik_ros.errors import RobotDescriptionError

#: Largest hand description file (bytes): one is a few dozen lines (the shipped ones are under 2 kB).
MAX_HAND_BYTES = 2**20
#: Most fingers: a human hand has 5. The tree's first levels are the n! finger assignments, which
#: every search enumerates: 8! = 40 320 (9! = 362 880, 10! = 3.6 million).
MAX_FINGERS = 8
#: Most posture joints: the posture classes are their 2^k sign patterns (8: 256 classes; real arms
#: have 1 to 3 elbow-like joints).
MAX_POSTURE_JOINTS = 8


class HandDescriptionError(RobotDescriptionError):
    """A hand description (YAML) is missing, malformed, or names what the URDF does not have."""


class PartialIKKind(str, Enum):
    """Which partial IK serves the robot (a ``str`` enum)."""

    NUMERIC = 'numeric'
    CLOSED_FORM = 'closed_form'


@dataclass(frozen=True)
class FingerDescription:
    """A finger of the hand description.

    Attributes:
        name: finger name (unique).
        tip_link: the URDF link carrying the contact point.
        contact_offset: (3,) the contact point in ``tip_link``'s frame (m).
        pad_normal: (3,) unit pressing direction in ``tip_link``'s frame, or None.
    """

    name: str
    tip_link: str
    contact_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pad_normal: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class HandDescription:
    """A validated hand description (see the module docstring for the file format).

    Attributes:
        base_frame: the link whose frame the contacts are given in.
        fingers: the fingers, in answer order.
        friction: default Coulomb friction coefficient.
        hierarchy: joints, most relevant first; empty for the default rule.
        home: preferred joint values by name (may be partial).
        posture_joints: joints whose signs name the posture classes; empty for the default rule.
        partial_ik: which partial IK serves the robot.
        source: the file (or ``'<hand description>'``), for messages.
    """

    base_frame: str
    fingers: tuple[FingerDescription, ...]
    friction: float = DEFAULT_FRICTION
    hierarchy: tuple[str, ...] = ()
    home: Mapping[str, float] = field(default_factory=dict)
    posture_joints: tuple[str, ...] = ()
    partial_ik: PartialIKKind = PartialIKKind.NUMERIC
    source: str = '<hand description>'

    def error(self, where: str, message: str) -> HandDescriptionError:
        """An error naming this description's file and a field."""
        return HandDescriptionError(f'{self.source}: {where}: {message}')


_KEYS = ('base_frame', 'fingers', 'friction', 'hierarchy', 'home', 'posture_joints', 'partial_ik')
_FINGER_KEYS = ('name', 'tip_link', 'contact_offset', 'pad_normal')


def _fail(source: str, where: str, message: str) -> HandDescriptionError:
    return HandDescriptionError(f'{source}: {where}: {message}')


def _text(value, source: str, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _fail(source, where, f'must be a non-empty string, got {value!r}')
    return value


def _real(value, source: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise _fail(source, where, f'must be a finite number, got {value!r}')
    return float(value)


def _vector(value, source: str, where: str, unit: bool) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise _fail(source, where, f'must be a list of 3 numbers [x, y, z], got {value!r}')
    out = [_real(v, source, f'{where}[{i}]') for i, v in enumerate(value)]
    if unit:
        norm = math.sqrt(sum(v * v for v in out))
        if norm < 1e-9:
            raise _fail(source, where, f'must be a non-zero direction, got {value!r}')
        out = [v / norm for v in out]
    return (out[0], out[1], out[2])


def _names(value, source: str, where: str) -> tuple[str, ...]:
    if not isinstance(value, (list, tuple)):
        raise _fail(source, where, f'must be a list of joint names, got {_short(value)}')
    out = tuple(_text(v, source, f'{where}[{i}]') for i, v in enumerate(value))
    repeated = sorted(v for v, count in Counter(out).items() if count > 1)
    if repeated:
        raise _fail(source, where, f'names {repeated} more than once; list each joint once')
    return out


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else f'{text[:57]}...'


def _keys(data: Mapping, valid, source: str, path: str, elsewhere: dict[str, str]) -> None:
    problem = key_problem(data, valid, path, elsewhere)
    if problem is not None:
        raise HandDescriptionError(f'{source}: {problem}')


def _finger(value, source: str, i: int) -> FingerDescription:
    where = f'fingers[{i}]'
    if not isinstance(value, Mapping):
        raise _fail(source, where, f'must be a mapping with name and tip_link, got {_short(value)}')
    _keys(value, _FINGER_KEYS, source, where, {k: 'at the top level' for k in _KEYS})
    for key in ('name', 'tip_link'):
        if key not in value:
            raise _fail(source, f'{where}.{key}', 'is missing (every finger needs a name and a tip_link)')
    name = _text(value['name'], source, f'{where}.name')
    tip = _text(value['tip_link'], source, f'{where}.tip_link')
    offset = _vector(value.get('contact_offset', [0.0, 0.0, 0.0]), source, f'{where}.contact_offset', unit=False)
    normal = value.get('pad_normal')
    if normal is not None:
        normal = _vector(normal, source, f'{where}.pad_normal', unit=True)
    return FingerDescription(name, tip, offset, normal)


def hand_from_mapping(data, source: str = '<hand description>') -> HandDescription:
    """Validate a parsed hand description (the YAML document as Python values).

    Raises:
        HandDescriptionError: for an unknown key, a value of the wrong type, a missing required
            field, or two fingers with the same name.
    """
    if not isinstance(data, Mapping):
        raise HandDescriptionError(f'{source}: a hand description is a mapping with base_frame and fingers, '
                                   f'got {type(data).__name__}')
    _keys(data, _KEYS, source, '', {k: 'inside an entry of "fingers"' for k in _FINGER_KEYS})
    for key in ('base_frame', 'fingers'):
        if key not in data:
            raise _fail(source, key, 'is missing (a hand description needs base_frame and fingers)')
    base = _text(data['base_frame'], source, 'base_frame')
    fingers_value = data['fingers']
    if not isinstance(fingers_value, (list, tuple)) or not fingers_value:
        raise _fail(source, 'fingers', f'must be a non-empty list of fingers, got {_short(fingers_value)}')
    if len(fingers_value) > MAX_FINGERS:
        raise _fail(source, 'fingers', f'has {len(fingers_value)} fingers, more than the {MAX_FINGERS} accepted '
                    f'(MAX_FINGERS: the search enumerates the n! finger assignments, {MAX_FINGERS}! = '
                    f'{math.factorial(MAX_FINGERS)})')
    fingers = tuple(_finger(v, source, i) for i, v in enumerate(fingers_value))
    seen: dict[str, int] = {}
    for i, f in enumerate(fingers):
        if f.name in seen:
            raise _fail(source, f'fingers[{i}].name', f'{f.name!r} is also fingers[{seen[f.name]}]; names are unique')
        seen[f.name] = i
    points: dict[tuple, int] = {}
    for i, f in enumerate(fingers):
        key = (f.tip_link, f.contact_offset)
        if key in points:
            raise _fail(source, f'fingers[{i}]', f'same tip_link and contact_offset as fingers[{points[key]}]: '
                        'a duplicate finger')
        points[key] = i
    friction = DEFAULT_FRICTION
    if data.get('friction') is not None:
        friction = _real(data['friction'], source, 'friction')
        if friction < 0:
            raise _fail(source, 'friction', f'must be >= 0, got {friction!r}')
    hierarchy = _names(data.get('hierarchy') or [], source, 'hierarchy')
    home_value = data.get('home') or {}
    if not isinstance(home_value, Mapping):
        raise _fail(source, 'home', f'must be a mapping of joint name to value, got {home_value!r}')
    home = {_text(k, source, 'home'): _real(v, source, f'home.{k}') for k, v in home_value.items()}
    posture = _names(data.get('posture_joints') or [], source, 'posture_joints')
    if len(posture) > MAX_POSTURE_JOINTS:
        raise _fail(source, 'posture_joints', f'lists {len(posture)} joints, more than the {MAX_POSTURE_JOINTS} '
                    f'accepted (MAX_POSTURE_JOINTS: the postures are their 2^k sign patterns)')
    kind_value = data.get('partial_ik', PartialIKKind.NUMERIC.value)
    try:
        kind = PartialIKKind(kind_value)
    except ValueError:
        raise _fail(source, 'partial_ik', f'must be one of {[k.value for k in PartialIKKind]}, '
                    f'got {kind_value!r}') from None
    return HandDescription(base, fingers, friction, hierarchy, home, posture, kind, source)


def load_hand(path: str | Path) -> HandDescription:
    """Read and validate a hand description file (YAML).

    Raises:
        HandDescriptionError: when the file is missing, not YAML, or not a valid hand description.
    """
    import yaml

    p = Path(path)
    if not p.is_file():
        raise HandDescriptionError(f'hand description {p} does not exist (give a YAML file)')
    try:
        size = p.stat().st_size
        if size > MAX_HAND_BYTES:
            raise HandDescriptionError(f'hand description {p} has {size} bytes, more than the {MAX_HAND_BYTES} read '
                                       '(MAX_HAND_BYTES, 1 MiB: a hand description is a few dozen lines)')
        data = yaml.safe_load(p.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise HandDescriptionError(f'hand description {p} cannot be read: {exc}') from None
    except yaml.YAMLError as exc:
        raise HandDescriptionError(f'{p}: not valid YAML: {exc}') from None
    return hand_from_mapping(data, str(p))
