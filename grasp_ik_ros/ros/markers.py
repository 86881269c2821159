"""RViz markers of a solved grasp (``visualization_msgs/MarkerArray``), drawn through the robot interface.

The first marker is a ``DELETEALL`` (so a latched array replaces the previous grasp); then, in
namespaces ``<ns>/contacts`` (spheres, coloured by the finger that holds them), ``<ns>/normals``
(arrows, outward), ``<ns>/fingers`` (each finger's polyline of :meth:`Robot.skeleton` as segments,
the last one ending at the fingertip; a finger the skeleton does not draw is a stub along its
pressing direction ending at its tip, :meth:`Robot.fingertips`), one namespace per other part of
the skeleton (the SCARA's ``<ns>/arm`` and ``<ns>/palm``) and ``<ns>/contour`` when it is known.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.core.solver import SolveResult
from grasp_ik_ros.messages import copy_stamp

#: RGBA colours of the fingers (finger 1 = thumb first); further fingers cycle.
FINGER_COLOURS = ((0.90, 0.20, 0.20, 1.0), (0.20, 0.70, 0.25, 1.0), (0.20, 0.40, 0.90, 1.0))
#: Length (m) of the normal arrows, and of the stub of a finger the skeleton does not draw.
NORMAL_ARROW_LENGTH = 0.03
#: Line width (m) and RGBA colour of skeleton parts by name; other parts get ``DEFAULT_PART_STYLE``.
PART_STYLES = {'arm': (0.02, (0.55, 0.55, 0.6, 1.0)), 'palm': (0.01, (0.35, 0.35, 0.35, 1.0))}
DEFAULT_PART_STYLE = (0.01, (0.5, 0.5, 0.5, 1.0))


def _colour(rgba) -> ColorRGBA:
    r, g, b, a = (float(v) for v in rgba)
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _point(p) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]) if len(p) > 2 else 0.0)


def _segments(polyline: np.ndarray) -> list[np.ndarray]:
    """A polyline (k, d) as LINE_LIST point pairs: p0 p1, p1 p2, ..."""
    return [p for a, b in zip(polyline[:-1], polyline[1:]) for p in (a, b)]


def result_to_markers(result: SolveResult, robot: Robot, contacts: ContactSet, stamp, frame_id: str | None = None,
                      ns: str = 'grasp_ik') -> MarkerArray:
    """RViz markers of a solved grasp (see the module docstring).

    Args:
        result: a successful result.
        robot: the robot (its skeleton and fingertips at the solution).
        contacts: the solved contact set.
        stamp: the header stamp (the contact set's).
        frame_id: the frame; default ``robot.base_frame``.
        ns: namespace prefix.

    Returns:
        The marker array.
    """
    frame = frame_id or robot.base_frame
    q = np.asarray(result.positions, dtype=float)
    holder = {c: i for i, c in enumerate(result.assignment)}
    markers = [Marker(action=Marker.DELETEALL)]
    markers[0].header.frame_id = frame
    markers[0].header.stamp = copy_stamp(stamp)

    def new(name: str, mid: int, kind: int, scale, rgba=(0.8, 0.8, 0.8, 1.0)) -> Marker:
        m = Marker(ns=f'{ns}/{name}', id=mid, type=kind, action=Marker.ADD, color=_colour(rgba),
                   lifetime=Duration(), frame_locked=False)
        m.header.frame_id = frame
        m.header.stamp = copy_stamp(stamp)
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = (float(s) for s in scale)
        markers.append(m)
        return m

    spheres = new('contacts', 0, Marker.SPHERE_LIST, (0.012, 0.012, 0.012))
    for c, point in enumerate(contacts.points):
        spheres.points.append(_point(point))
        spheres.colors.append(_colour(FINGER_COLOURS[holder.get(c, 0) % len(FINGER_COLOURS)]))
    for c, (point, normal) in enumerate(zip(contacts.points, contacts.normals)):
        arrow = new('normals', c, Marker.ARROW, (0.003, 0.006, 0.008), (1.0, 0.85, 0.1, 1.0))
        arrow.points = [_point(point), _point(point + NORMAL_ARROW_LENGTH * normal)]
    parts = dict(robot.skeleton(q))
    tips = robot.fingertips(q)
    fingers = new('fingers', 0, Marker.LINE_LIST, (0.006, 0.0, 0.0))
    for i, name in enumerate(robot.finger_names):
        line = parts.pop(name, None)
        if line is None:
            line = np.array([tips.points[i] - NORMAL_ARROW_LENGTH * tips.pressing[i], tips.points[i]])
        colour = _colour(FINGER_COLOURS[i % len(FINGER_COLOURS)])
        for p in _segments(np.asarray(line, dtype=float)):
            fingers.points.append(_point(p))
            fingers.colors.append(colour)
    for name, line in parts.items():
        width, rgba = PART_STYLES.get(name, DEFAULT_PART_STYLE)
        part = new(name, 0, Marker.LINE_STRIP, (width, 0.0, 0.0), rgba)
        part.points = [_point(p) for p in np.asarray(line, dtype=float)]
    if contacts.contour is not None:
        outline = new('contour', 0, Marker.LINE_STRIP, (0.003, 0.0, 0.0), (0.1, 0.1, 0.1, 1.0))
        outline.points = [_point(v) for v in contacts.contour] + [_point(contacts.contour[0])]
    return MarkerArray(markers=markers)
