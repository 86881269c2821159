"""The CLI's input documents: a contacts JSON file, read and checked before the solver sees it.

A contacts document is a JSON object (UTF-8, at most :data:`MAX_DOCUMENT_BYTES`)::

    {"frame_id": "base_link", "points": [[x, y, z], ...], "normals": [[x, y, z], ...],
     "contour": [[x, y], ...], "com": [x, y], "stamp": 12.5,
     "shape": {"vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]}}

``points`` and ``normals`` are required (at most :data:`~grasp_ik_ros.core.contacts.MAX_CONTACTS`
each); the others are optional (``null`` means absent); any other key is refused, so a misspelt one
is not ignored in silence. Every problem raises
:class:`~grasp_ik_ros.errors.InvalidContactsError` naming the file, the field and what would be valid.

``obstacles`` (3-D robots) is a list of shapes in the same format (a table: a ``box``), checked
against every link of a URDF robot with collision geometry; a bad one is left out with its reason
(``meta['obstacles_note']``, a warning of ``grasp-ik solve``), the others kept.

``shape`` (3-D robots) is the object's closed triangle mesh or one primitive, e.g.
``{"box": {"size": [0.06, 0.04, 0.1], "pose": {"position": [0.5, 0, 0.2], "orientation": [0, 0, 0, 1]}}}``
(all forms: :mod:`grasp_ik_ros.core.shapes`), in the contacts' frame.

One rule for the optional inputs (``contour``, ``com``, ``shape``;
:func:`~grasp_ik_ros.core.contacts.with_optional_inputs`): an unusable one never refuses the
document; it is ignored, the contacts are solved alone and the set's ``meta['contour']`` /
``meta['com']`` / ``meta['shape']`` says why (``grasp-ik solve`` prints it as a warning on standard
error and in its JSON answer). Unusable: malformed, a NaN, too many vertices, off the plane, crossing
edges, no area, open or degenerate (a shape), another frame, farther than 5 mm from a contact, a
contour given to a 3-D robot or a shape to a planar one.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from grasp_ik_ros.core.keys import key_problem
from grasp_ik_ros.errors import InvalidContactsError, InvalidShapeError

#: Largest contacts document read (bytes).
MAX_DOCUMENT_BYTES = 64 * 2**20
#: Most contour vertices a document may give (the solver resamples a contour to 512 vertices).
MAX_CONTOUR_VERTICES = 100_000
#: The keys of a contacts document.
KEYS = ('frame_id', 'points', 'normals', 'contour', 'com', 'stamp', 'shape', 'obstacles')


def read_contacts(path: str, robot=None):
    """Read a contacts JSON document (``'-'``: standard input) into a validated contact set for ``robot``.

    Raises:
        InvalidContactsError: the file cannot be read, is not UTF-8 JSON, or is not a valid document.
    """
    return contacts_from_text(read_document(path), path, robot)


def contacts_from_text(text: str, path: str = 'the document', robot=None):
    """One contacts document's text (a file's, or a line of a JSONL batch) -> a validated contact set.

    Raises:
        InvalidContactsError: not JSON, or not a valid document (naming ``path``).
    """
    return contacts_from_document(parse_document(text, path), path, robot)


def read_document(path: str) -> str:
    """The text of a document file (``'-'``: standard input), at most :data:`MAX_DOCUMENT_BYTES`.

    Raises:
        InvalidContactsError: it cannot be read, is too large, or is not UTF-8.
    """
    try:
        if path == '-':
            data = sys.stdin.buffer.read(MAX_DOCUMENT_BYTES + 1)
        else:
            with open(path, 'rb') as handle:
                data = handle.read(MAX_DOCUMENT_BYTES + 1)
    except OSError as exc:
        raise InvalidContactsError(f'cannot read contacts file {path}: {exc.strerror or exc}') from None
    if len(data) > MAX_DOCUMENT_BYTES:
        raise InvalidContactsError(f'{path} is larger than {MAX_DOCUMENT_BYTES // 2**20} MiB: a contacts document '
                                   f'is a few contacts and at most {MAX_CONTOUR_VERTICES} contour vertices')
    try:
        return data.decode('utf-8-sig')
    except UnicodeDecodeError as exc:
        raise InvalidContactsError(f'{path} is not UTF-8 text (byte {exc.start} is {data[exc.start]:#04x}): '
                                   'give a JSON document') from None


def parse_document(text: str, path: str = 'the document'):
    """The JSON value of a document's text.

    Raises:
        InvalidContactsError: not JSON, or nested too deeply to be a contacts document.
    """
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidContactsError(f'{path} is not valid JSON: {exc}') from None
    except RecursionError:
        raise InvalidContactsError(f'{path} is nested too deeply to be a contacts document (lists of '
                                   '[x, y, z] numbers)') from None


def contacts_from_document(data, path: str = 'the document', robot=None):
    """A validated :class:`~grasp_ik_ros.core.contacts.ContactSet` from a parsed contacts document.

    Args:
        data: the parsed JSON.
        path: the document's name in the messages.
        robot: the robot the set is for (its base frame is the default ``frame_id``; a spatial robot
            takes a spatial set), or None (planar, ``base_link``).

    Raises:
        InvalidContactsError: what is wrong with the document or its contacts, naming ``path`` and the
            field (an unusable contour, centre of mass or shape is ignored, not refused: module docstring).
    """
    from grasp_ik_ros.core import contacts as sets  # numpy: when used

    if not isinstance(data, dict):
        raise InvalidContactsError(f'{path}: a contacts document is a JSON object with "points" and "normals", '
                                   f'not a {_kind(data)}')
    problem = key_problem(data, KEYS, '', _misplaced(), 'a contacts document')
    if problem is not None:
        raise InvalidContactsError(f'{path}: {problem}')
    missing = [k for k in ('points', 'normals') if data.get(k) is None]
    if missing:
        raise InvalidContactsError(f'{path} lacks {", ".join(missing)}: give "points" [[x, y, z], ...] and '
                                   '"normals" [[x, y, z], ...]')
    frame_id = data.get('frame_id', '')
    if not isinstance(frame_id, str):
        raise InvalidContactsError(f'{path}: "frame_id" must be a string (the robot base frame), not a '
                                   f'{_kind(frame_id)}')
    for key in ('points', 'normals'):
        _coordinates(data[key], key, path, sets.MAX_CONTACTS, (2, 3), 'one contact per finger')
    # the optional inputs: an unusable one is ignored with the reason (meta), never refuses the document
    ignored, contour, com = {}, data.get('contour'), data.get('com')
    if contour is not None:
        try:
            _coordinates(contour, 'contour', path, MAX_CONTOUR_VERTICES, (2, 3), 'simplify it')
        except InvalidContactsError as exc:
            ignored['contour'], contour = str(exc).removeprefix(f'{path}: '), None
    if com is not None and not (isinstance(com, list) and len(com) in (2, 3) and all(_number(v) for v in com)
                                and all(math.isfinite(v) for v in com)):
        ignored['com'], com = f'"com" must be a finite point [x, y] or [x, y, z], got {_short(com)}', None
    stamp = data.get('stamp')
    if stamp is not None and not (_number(stamp) and math.isfinite(stamp) and stamp >= 0):
        raise InvalidContactsError(f'{path}: "stamp" must be a number of seconds >= 0, got {_short(stamp)}')
    kwargs = {}
    if robot is not None:
        kwargs.update(default_frame=robot.base_frame, spatial=robot.spatial)
    own = {k: v for k, v in data.items() if k not in ('shape', 'obstacles', 'contour', 'com')}
    try:
        contacts = sets.ContactSet.from_dict(own, **kwargs)
    except InvalidContactsError as exc:
        raise InvalidContactsError(f'{path}: {exc}') from None
    contacts = sets.with_optional_inputs(contacts, contour, com, data.get('shape'), sets.CONTOUR_CONTACT_TOLERANCE,
                                         ignored=ignored)
    if data.get('obstacles') is not None:
        _obstacles(contacts, data['obstacles'], path, robot)
    return contacts


def _obstacles(contacts, value, path: str, robot) -> None:
    """``"obstacles"``: shapes in the contacts' frame (3-D robots); a bad one is left out with its reason."""
    from grasp_ik_ros.robots.urdf import obstacles

    if robot is not None and not robot.spatial:
        contacts.meta['obstacles_note'] = 'ignored: a planar robot has no collision check'
        return
    try:
        shapes, names, refused = obstacles.obstacles_from_dicts(value, contacts.frame_id)
    except InvalidShapeError as exc:
        raise InvalidContactsError(f'{path}: {exc}') from None
    obstacles.attach(contacts, shapes, names, refused)


def _misplaced() -> dict[str, str]:
    """The keys of a shape that belong inside ``"shape"`` (or its primitive), not at the document's top level."""
    from grasp_ik_ros.core import shapes

    primitive = 'inside the shape\'s primitive ("shape": {"box": {"size": ..., "pose": ...}})'
    out = {k: 'inside "shape"' for k in shapes.SHAPE_KEYS if k not in KEYS}
    out.update({k: primitive for k in (*shapes.PRIMITIVE_OPTIONS, *shapes.PRIMITIVE_SIZES)})
    out.update({k: 'inside "pose" inside the shape\'s primitive' for k in shapes.POSE_KEYS})
    return out


def _coordinates(value, key: str, path: str, most: int, widths: tuple[int, ...], why: str) -> None:
    """Refuse anything but a list of at most ``most`` points of ``widths`` finite numbers."""
    shape = ' or '.join(f'[{", ".join("xyz"[:w])}]' for w in widths)
    if not isinstance(value, list):
        raise InvalidContactsError(f'{path}: "{key}" must be a list of points {shape}, not a {_kind(value)}')
    if len(value) > most:
        raise InvalidContactsError(f'{path}: "{key}" has {len(value)} entries; at most {most} are read ({why})')
    for i, point in enumerate(value):
        if not isinstance(point, list) or len(point) not in widths or not all(_number(v) for v in point):
            raise InvalidContactsError(f'{path}: "{key}"[{i}] must be a point {shape} of numbers, got '
                                       f'{_short(point)}')
        if not all(math.isfinite(v) for v in point):
            raise InvalidContactsError(f'{path}: "{key}"[{i}] has a NaN or infinite coordinate: {_short(point)}')


def _number(value) -> bool:
    """A JSON number that fits a float (not a bool; an integer of 400 digits does not)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        float(value)
    except OverflowError:
        return False
    return True


def _kind(value) -> str:
    return {dict: 'JSON object', list: 'list', str: 'string', bool: 'boolean', type(None): 'null'}.get(
        type(value), 'number')


def _short(value) -> str:
    try:
        text = json.dumps(value)
    except (RecursionError, ValueError):
        text = f'a nested {_kind(value)}'
    return text if len(text) <= 60 else f'{text[:57]}...'


#: Example robots ``--robot`` may name (example-robot-data's URDFs with the shipped hand descriptions).
EXAMPLE_NAMES = ('panda', 'ur5_allegro')
#: The ``--robot`` help of every command.
ROBOT_HELP = ('robot description: a URDF, or "panda" / "ur5_allegro" for the example robots (example-robot-data\'s '
              'URDFs with config/hands/; the UR5 and the Allegro hand joined at tool0); default: the shipped SCARA '
              'URDF')


def load_cli_robot(robot: str | None, hand: str | None, hierarchy=None, package_dirs=(), srdf=None):
    """The robot of ``--robot`` / ``--hand``: an example robot's name, a URDF, or the shipped SCARA (None).

    ``package_dirs`` (``--package-dir``) and ``srdf`` (``--srdf``) serve the collision geometry; an
    example robot has its own (example-robot-data's share folder, its SRDF) unless they are given.
    """
    from grasp_ik_ros.robots.loading import load_robot

    if robot in EXAMPLE_NAMES and not Path(robot).exists():
        from grasp_ik_ros.robots.urdf.examples import example_collision, example_files

        urdf, default_hand = example_files(robot)
        own = example_collision(robot)
        return load_robot(urdf, hand or default_hand, hierarchy, list(package_dirs) + own['package_dirs'],
                          srdf or own['srdf'])
    return load_robot(robot, hand, hierarchy, package_dirs, srdf)
