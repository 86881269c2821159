"""Obstacles (a table, a shelf, a wall) carried by a contact set to the collision check.

A contact set carries them in ``meta['obstacles']`` (a tuple of
:class:`~grasp_ik_ros.core.shapes.Shape` s in the contacts' frame, the robot's base frame) and their
names in ``meta['obstacle_names']`` (``'obstacle 0'``, ... in the order given, or a marker's
``ns/id``); :meth:`UrdfRobot.extra_violations <grasp_ik_ros.robots.urdf.robot.UrdfRobot.extra_violations>`
checks every link against each. A bad obstacle is left out with its reason (``meta['obstacles_note']``),
the others kept.
"""

from __future__ import annotations

from collections.abc import Sequence

from grasp_ik_ros.errors import InvalidShapeError

#: Most obstacles a contact set carries.
MAX_OBSTACLES = 256


def obstacles_from_dicts(values, frame_id: str) -> tuple[tuple, tuple[str, ...], list[str]]:
    """``(shapes, names, refusals)`` from a contacts document's ``"obstacles"`` list (the shape format).

    Raises:
        InvalidShapeError: ``values`` is not a list, or a longer one than :data:`MAX_OBSTACLES`.
    """
    from grasp_ik_ros.core.shapes import shape_from_dict

    if not isinstance(values, list):
        raise InvalidShapeError('"obstacles" must be a list of shapes, e.g. [{"box": {"size": [1, 1, 0.02], '
                                '"pose": {"position": [0.5, 0, -0.01]}}}]')
    if len(values) > MAX_OBSTACLES:
        raise InvalidShapeError(f'"obstacles" has {len(values)} shapes; at most {MAX_OBSTACLES} are read')
    shapes, names, refused = [], [], []
    for i, value in enumerate(values):
        try:
            shape = shape_from_dict(value, frame_id)
            if shape.frame_id != frame_id:
                raise InvalidShapeError(f'it is in frame {shape.frame_id!r}; give obstacles in {frame_id!r}')
        except InvalidShapeError as exc:
            refused.append(f'obstacle {i} ignored: {exc}')
            continue
        shapes.append(shape)
        names.append(f'obstacle {i}')
    return tuple(shapes), tuple(names), refused


def attach(contacts, shapes: Sequence, names: Sequence[str], refused: Sequence[str] = ()) -> None:
    """Put obstacles on a contact set (its ``meta``; see the module docstring)."""
    contacts.meta['obstacles'] = tuple(shapes)
    contacts.meta['obstacle_names'] = tuple(names)
    if refused:
        contacts.meta['obstacles_note'] = '; '.join(refused)


def of(contacts) -> tuple[tuple, tuple[str, ...]]:
    """``(shapes, names)`` a contact set carries (none: two empty tuples)."""
    shapes = tuple(contacts.meta.get('obstacles', ()))
    names = tuple(contacts.meta.get('obstacle_names', ()))
    if len(names) != len(shapes):
        names = tuple(f'obstacle {i}' for i in range(len(shapes)))
    return shapes, names
