"""RViz markers of a solved grasp (``visualization_msgs/MarkerArray``), drawn through the robot interface.

The first marker is a ``DELETEALL`` (so a latched array replaces the previous grasp); then, in
namespaces ``<ns>/contacts`` (spheres, coloured by the finger that holds them), ``<ns>/normals``
(arrows, outward), ``<ns>/fingers`` (each finger's polyline of :meth:`Robot.skeleton` as segments,
the last one ending at the fingertip; a finger the skeleton does not draw is a stub along its
pressing direction ending at its tip, :meth:`Robot.fingertips`), one namespace per other part of
the skeleton (the SCARA's ``<ns>/arm`` and ``<ns>/palm``) and ``<ns>/contour`` when it is known.
A robot with collision geometry (a URDF robot's ``collision``) adds ``<ns>/links``: each link's
geometry at the answer (boxes, cylinders, spheres, mesh hulls as triangle lists), grey, and red
for the links the check found in collision (``result.stats['collision']['links_in_collision']``).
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
#: RGBA of the links' collision geometry, and of a link in collision.
LINK_COLOUR = (0.7, 0.7, 0.75, 0.35)
COLLISION_COLOUR = (0.95, 0.1, 0.1, 0.8)


def _colour(rgba) -> ColorRGBA:
    r, g, b, a = (float(v) for v in rgba)
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _point(p) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]) if len(p) > 2 else 0.0)


def _segments(polyline: np.ndarray) -> list[np.ndarray]:
    """A polyline (k, d) as LINE_LIST point pairs: p0 p1, p1 p2, ..."""
    return [p for a, b in zip(polyline[:-1], polyline[1:]) for p in (a, b)]


def _link_markers(robot: Robot, q: np.ndarray, result: SolveResult, new) -> None:
    """``links``: the collision geometry at ``q``, red where the check found a collision (module docstring)."""
    model = getattr(robot, 'collision', None)
    if model is None or not getattr(model, 'geometries', None):
        return
    red = set((result.stats.get('collision') or {}).get('links_in_collision', ()))
    kinds = {'box': Marker.CUBE, 'cylinder': Marker.CYLINDER, 'sphere': Marker.SPHERE, 'mesh': Marker.TRIANGLE_LIST}
    for k, (geometry, pose) in enumerate(zip(model.geometries, model.placements(q))):
        kind, size = geometry.drawing
        if kind == 'box':
            scale = size
        elif kind == 'cylinder':
            scale = (2 * size[0], 2 * size[0], size[1])
        elif kind == 'sphere':
            scale = (2 * size, 2 * size, 2 * size)
        else:
            scale = (1.0, 1.0, 1.0)
        m = new('links', k, kinds[kind], scale, COLLISION_COLOUR if geometry.link in red else LINK_COLOUR)
        m.text = geometry.link
        m.pose.position = _point(pose[:3, 3])
        w, x, y, z = _quaternion(pose[:3, :3])
        m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = x, y, z, w
        if kind == 'mesh':
            vertices, faces = size
            m.points = [_point(vertices[i]) for face in faces for i in face]


def _quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = float(np.trace(r))
    if t > 0:
        s = 2.0 * np.sqrt(t + 1.0)
        return 0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s
    i = int(np.argmax(np.diag(r)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
    out = [0.0, 0.0, 0.0, 0.0]
    out[0] = (r[k, j] - r[j, k]) / s
    out[1 + i] = 0.25 * s
    out[1 + j] = (r[j, i] + r[i, j]) / s
    out[1 + k] = (r[k, i] + r[i, k]) / s
    return tuple(float(v) for v in out)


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
    _link_markers(robot, q, result, new)
    if contacts.contour is not None:
        outline = new('contour', 0, Marker.LINE_STRIP, (0.003, 0.0, 0.0), (0.1, 0.1, 0.1, 1.0))
        outline.points = [_point(v) for v in contacts.contour] + [_point(contacts.contour[0])]
    return MarkerArray(markers=markers)
