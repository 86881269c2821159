"""The object database (paper Fig. 8): parametric planar objects the gripper can hold.

Every object is a :class:`GraspObject`: a closed counter-clockwise contour in the base frame
(``base_link``, metres), built in a local frame whose origin is the object's area centroid (its
centre of mass) and placed at a pose ``(x, y, theta)``: ``world = R(theta) @ local + (x, y)``.
So ``pose[:2]`` is the centre of mass.

Classes (:data:`OBJECT_CLASSES`) and their random parameters (uniform in the ranges given):

=====================  ================================================================
``circle``             radius 0.020-0.045 (diameter 0.04-0.09), 128 vertices
``ellipse``            semi-axes a 0.030-0.045, b = a * 0.45-0.80, 128 vertices
``square``             side 0.030-0.060
``rectangle``          short side 0.030-0.050, long side = short * 1.4-2.2 (<= 0.10)
``triangle``           circumradius 0.025-0.045, vertex angles jittered +-0.25 rad
``regular_polygon``    5-8 sides, circumradius 0.022-0.045
``irregular_polygon``  convex hull of 5-9 jittered points on a stretched circle (R 0.03-0.045)
``l_shape``            arms 0.050-0.075 long, 0.025-0.035 thick (concave)
``t_shape``            bar 0.060-0.085 x 0.022-0.030, stem 0.025-0.035 wide, 0.030-0.050 long
``notched_disc``       disc radius 0.030-0.045 with a rectangular slot 0.4-0.7 R wide and
                       0.3-0.5 R deep cut into its rim (concave), ~120 vertices
=====================  ================================================================

Size rule (checked for every object, resampled until it holds): the smallest width (over all
directions, the width of the object between two parallel lines) is in
:data:`MIN_WIDTH_RANGE` = [0.03, 0.09] m, so a grasp across it fits between the thumb and the
opposing fingers (finger strokes 0.11 m, bases 0.12 m apart across the palm), and the diameter
(largest width) is at most :data:`MAX_DIAMETER` = 0.11 m, so the object fits in front of the
0.14 m palm plate in any orientation.

Placement (:func:`random_pose`): the centre of mass at a distance rho from the base origin drawn
uniformly over the annulus area with rho in :data:`POSE_RADIUS_RANGE` = [0.35, 0.62] m, at a
uniform angle in [-pi, pi), with a uniform orientation in [-pi, pi). Why this range: the wrist
joint (end of link 2) reaches radii [r_min, r_max] = [0.155, 0.55] m (links 0.30 and 0.25, elbow
limit 2.6 rad); the palm frame is 0.06 m beyond the wrist and sits about 0.08 m from the object
centre along the approach direction u, so the wrist point is ``w = c - D u`` with a stand-off
``D = 0.14`` m (:data:`WRIST_TO_OBJECT`). With psi the angle between u and the radial direction
of c, ``|w|^2 = rho^2 + D^2 - 2 rho D cos(psi)``. For rho in [0.35, 0.62] a radial approach
(psi = 0) puts the wrist at 0.21-0.48 m, inside the reach with a margin of at least 0.05 m for
the stand-off varying from grasp to grasp; :func:`approach_deviation_limit` gives the largest
psi still reachable (any direction up to rho ~ 0.41 m, about 54 degrees at rho = 0.62 m).
Checked with the shipped robot model (``RobotModel.arm_ik`` and the joint limits) on 5000 random
poses: with the nominal 0.08 m palm-to-centre stand-off, an approach along the radial direction or
0.5 rad off it reaches every pose in at least one arm posture (stand-offs 0.05-0.12 m: at least
99.8% of the poses), and about 79% in both postures (behind the base, near polar angle +-pi, the
shoulder limit of +-2.8 rad leaves only one).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet, polygon_centroid, polygon_signed_area
from grasp_ik_ros.core.geometry import (
    ContourGeometry,
    convex_hull,
    is_convex,
    rotation,
    transform_points,
    vertex_normals,
)
from grasp_ik_ros.errors import InvalidParameterError

__all__ = [
    'CONCAVE_CLASSES',
    'GraspObject',
    'MAX_DIAMETER',
    'MIN_WIDTH_RANGE',
    'OBJECT_CLASSES',
    'POSE_RADIUS_RANGE',
    'WRIST_TO_OBJECT',
    'approach_deviation_limit',
    'make_object',
    'object_database',
    'place',
    'random_object',
    'random_pose',
]

OBJECT_CLASSES: tuple[str, ...] = (
    'circle', 'ellipse', 'square', 'rectangle', 'triangle', 'regular_polygon',
    'irregular_polygon', 'l_shape', 't_shape', 'notched_disc',
)
#: The classes whose contour has a concavity.
CONCAVE_CLASSES: tuple[str, ...] = ('l_shape', 't_shape', 'notched_disc')

#: Accepted range (m) of an object's smallest width.
MIN_WIDTH_RANGE = (0.03, 0.09)
#: Largest accepted diameter (m): the largest distance between two contour points.
MAX_DIAMETER = 0.11
#: Vertices used for round outlines.
ROUND_VERTICES = 128


def _reference_robot():
    from grasp_ik_ros.robots.scara.model import RobotModel

    return RobotModel.from_urdf()


_ROBOT = _reference_robot()
#: The shipped robot's numbers used for placement, read from its URDF (the source of truth).
LINK_LENGTHS = tuple(float(v) for v in _ROBOT.link_lengths)
PALM_OFFSET = float(_ROBOT.palm_offset)
ELBOW_LIMIT = float(min(abs(_ROBOT.lower[_ROBOT.layout.arm[1]]), abs(_ROBOT.upper[_ROBOT.layout.arm[1]])))
#: How far (m) the palm frame sits from the object centre along the approach direction.
PALM_TO_OBJECT = 0.08
#: Distance (m) from the wrist joint to the object centre along the approach direction.
WRIST_TO_OBJECT = PALM_OFFSET + PALM_TO_OBJECT
#: Reach of the wrist joint (m): [|l1, l2| folded to the elbow limit, l1 + l2].
WRIST_REACH = (
    math.sqrt(LINK_LENGTHS[0] ** 2 + LINK_LENGTHS[1] ** 2
              + 2.0 * LINK_LENGTHS[0] * LINK_LENGTHS[1] * math.cos(ELBOW_LIMIT)),
    LINK_LENGTHS[0] + LINK_LENGTHS[1],
)
#: Range (m) of the distance of object centres from the base origin.
POSE_RADIUS_RANGE = (0.35, 0.62)

_MAX_TRIES = 200


@dataclass(frozen=True)
class GraspObject:
    """A planar object placed in the base frame.

    Attributes:
        name: unique name, e.g. ``"ellipse_03"``.
        object_class: one of :data:`OBJECT_CLASSES`.
        contour: ``(k, 2)`` CCW contour in the base frame (no repeated vertex).
        pose: ``(x, y, theta)``: the centre of mass and the orientation of the local frame.
        params: the shape parameters it was made from (metres, radians, counts).
    """

    name: str
    object_class: str
    contour: np.ndarray
    pose: tuple[float, float, float]
    params: dict = field(default_factory=dict)

    @cached_property
    def geometry(self) -> ContourGeometry:
        """Cached edge data of the contour (see :class:`~grasp_ik_ros.core.geometry.ContourGeometry`)."""
        return ContourGeometry(self.contour)

    @property
    def com(self) -> np.ndarray:
        """``(2,)`` centre of mass (area centroid of the contour)."""
        return polygon_centroid(self.contour)

    @property
    def area(self) -> float:
        """Enclosed area (m^2)."""
        return polygon_signed_area(self.contour)

    @property
    def local_contour(self) -> np.ndarray:
        """``(k, 2)`` the contour in the object's own frame (centroid at the origin)."""
        x, y, theta = self.pose
        return (self.contour - np.array([x, y])) @ rotation(theta)

    @property
    def is_convex(self) -> bool:
        """True when the contour has no concavity."""
        return is_convex(self.contour)

    def normal_at(self, points) -> np.ndarray:
        """Outward unit normals at the contour points nearest to ``points`` (``(2,)`` or ``(m, 2)``)."""
        normals = self.geometry.normal_at(points)
        return normals[0] if np.ndim(points) == 1 else normals

    def vertex_normals(self) -> np.ndarray:
        """``(k, 2)`` outward unit normals at the vertices (mean of the adjacent edge normals)."""
        return vertex_normals(self.contour)

    def contains(self, points):
        """Is each point inside the object (a bool for one point, else ``(m,)``)."""
        inside = self.geometry.contains(points)
        return bool(inside[0]) if np.ndim(points) == 1 else inside

    def width(self, direction) -> float:
        """Extent of the object along a direction (angle in rad, or a 2-vector)."""
        d = np.asarray(direction, dtype=float)
        u = np.array([math.cos(float(d)), math.sin(float(d))]) if d.ndim == 0 else d / np.linalg.norm(d)
        proj = self.contour @ u
        return float(proj.max() - proj.min())

    @cached_property
    def min_width(self) -> float:
        """Smallest width over all directions (attained across an edge of the convex hull)."""
        hull = convex_hull(self.contour)
        e = np.roll(hull, -1, axis=0) - hull
        normals = np.stack((e[:, 1], -e[:, 0]), axis=1) / np.linalg.norm(e, axis=1)[:, None]
        proj = hull @ normals.T
        return float((proj.max(axis=0) - proj.min(axis=0)).min())

    @cached_property
    def diameter(self) -> float:
        """Largest distance between two contour points."""
        hull = convex_hull(self.contour)
        d = hull[:, None, :] - hull[None, :, :]
        return float(np.sqrt(np.einsum('ijk,ijk->ij', d, d).max()))

    def contact_set(self, points, frame_id: str = 'base_link', stamp: float | None = None) -> ContactSet:
        """A validated contact set at the contour points nearest to ``points``.

        Args:
            points: ``(n, 2)`` points on (or next to) the contour; they are projected onto it.
            frame_id: frame of the coordinates.
            stamp: optional time in seconds.

        Returns:
            The contact set with outward normals, this contour and its centre of mass.
        """
        proj = self.geometry.project(points)
        return ContactSet.create(proj.points, self.geometry.normal_at(proj.points), self.contour,
                                 frame_id=frame_id, stamp=stamp,
                                 meta={'object_name': self.name, 'object_class': self.object_class})


def _rng(rng) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def _circle(n: int, a: float, b: float, start: float = 0.0) -> np.ndarray:
    t = start + np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.stack((a * np.cos(t), b * np.sin(t)), axis=1)


def _box(w: float, h: float) -> np.ndarray:
    return np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])


def _shape(object_class: str, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    u = rng.uniform
    if object_class == 'circle':
        r = u(0.020, 0.045)
        return _circle(ROUND_VERTICES, r, r), {'radius': r, 'vertices': ROUND_VERTICES}
    if object_class == 'ellipse':
        a = u(0.030, 0.045)
        b = a * u(0.45, 0.80)
        return _circle(ROUND_VERTICES, a, b), {'semi_major': a, 'semi_minor': b, 'vertices': ROUND_VERTICES}
    if object_class == 'square':
        s = u(0.030, 0.060)
        return _box(s, s), {'side': s}
    if object_class == 'rectangle':
        w = u(0.030, 0.050)
        h = min(w * u(1.4, 2.2), 0.10)
        return _box(h, w), {'length': h, 'width': w}
    if object_class == 'triangle':
        r = u(0.025, 0.045)
        angles = np.pi / 2 + 2.0 * np.pi * np.arange(3) / 3 + u(-0.25, 0.25, 3)
        return r * np.stack((np.cos(angles), np.sin(angles)), axis=1), {
            'circumradius': r, 'angles': angles.tolist()}
    if object_class == 'regular_polygon':
        sides = int(rng.integers(5, 9))
        r = u(0.022, 0.045)
        return _circle(sides, r, r, np.pi / 2), {'sides': sides, 'circumradius': r}
    if object_class == 'irregular_polygon':
        m = int(rng.integers(5, 10))
        r = u(0.030, 0.045)
        stretch = u(0.70, 1.0)
        angles = 2.0 * np.pi * (np.arange(m) + u(-0.3, 0.3, m)) / m
        radii = r * u(0.80, 1.0, m)
        pts = np.stack((radii * np.cos(angles), stretch * radii * np.sin(angles)), axis=1)
        hull = convex_hull(pts)
        return hull, {'points': m, 'radius': r, 'stretch': stretch, 'hull_vertices': int(hull.shape[0])}
    if object_class == 'l_shape':
        a, b = u(0.050, 0.075), u(0.050, 0.075)
        t = u(0.025, 0.035)
        poly = np.array([[0, 0], [a, 0], [a, t], [t, t], [t, b], [0, b]], dtype=float)
        return poly, {'arm_x': a, 'arm_y': b, 'thickness': t}
    if object_class == 't_shape':
        w, t = u(0.060, 0.085), u(0.022, 0.030)
        s, h = u(0.025, 0.035), u(0.030, 0.050)
        poly = np.array([[-s / 2, 0], [s / 2, 0], [s / 2, h], [w / 2, h], [w / 2, h + t],
                         [-w / 2, h + t], [-w / 2, h], [-s / 2, h]], dtype=float)
        return poly, {'bar_width': w, 'bar_thickness': t, 'stem_width': s, 'stem_length': h}
    if object_class == 'notched_disc':
        r = u(0.030, 0.045)
        w = r * u(0.4, 0.7)
        depth = r * u(0.3, 0.5)
        a0 = math.asin(w / (2.0 * r))
        arc_n = ROUND_VERTICES - 8
        t = np.linspace(a0, 2.0 * np.pi - a0, arc_n)
        arc = np.stack((r * np.cos(t), r * np.sin(t)), axis=1)
        x_bottom = r * math.cos(a0) - depth
        slot = np.array([[x_bottom, -w / 2], [x_bottom, w / 2]])
        return np.vstack((arc, slot)), {'radius': r, 'slot_width': w, 'slot_depth': depth,
                                        'vertices': arc_n + 2}
    raise InvalidParameterError(
        f'unknown object class {object_class!r}: choose one of {", ".join(OBJECT_CLASSES)}')


def _centred(local: np.ndarray) -> np.ndarray:
    if polygon_signed_area(local) < 0.0:
        local = local[::-1]
    return np.ascontiguousarray(local - polygon_centroid(local))


def random_pose(rng, radius_range: tuple[float, float] = POSE_RADIUS_RANGE,
                angle_range: tuple[float, float] = (-np.pi, np.pi)) -> tuple[float, float, float]:
    """A random object pose in the arm's workspace (see the module docstring).

    Args:
        rng: ``np.random.Generator`` (or a seed).
        radius_range: range of the centre's distance from the base origin (m), drawn uniformly
            over the annulus area.
        angle_range: range of the centre's polar angle (rad).

    Returns:
        ``(x, y, theta)`` with theta uniform in [-pi, pi).
    """
    g = _rng(rng)
    lo, hi = radius_range
    if not 0.0 <= lo <= hi:
        raise InvalidParameterError(f'radius_range must satisfy 0 <= min <= max, got {radius_range}')
    rho = math.sqrt(g.uniform(lo * lo, hi * hi))
    phi = g.uniform(*angle_range)
    theta = g.uniform(-np.pi, np.pi)
    return (rho * math.cos(phi), rho * math.sin(phi), theta)


def approach_deviation_limit(radius: float, standoff: float = WRIST_TO_OBJECT,
                             reach: tuple[float, float] = WRIST_REACH) -> tuple[float, float]:
    """Approach directions for which the wrist joint stays within reach.

    With the object centre at distance ``radius`` from the base, an approach direction at angle
    psi from the radial direction puts the wrist joint at distance
    ``sqrt(radius^2 + standoff^2 - 2 radius standoff cos(psi))``.

    Args:
        radius: distance (m) of the object centre from the base origin.
        standoff: wrist-joint-to-object-centre distance along the approach (m).
        reach: ``(min, max)`` reach of the wrist joint (m).

    Returns:
        ``(psi_min, psi_max)`` in [0, pi]: the reachable |psi|; ``psi_min > psi_max`` when no
        direction is reachable.
    """
    if radius <= 0.0 or standoff <= 0.0:
        raise InvalidParameterError(f'radius and standoff must be > 0, got {radius} and {standoff}')
    denom = 2.0 * radius * standoff
    base = radius * radius + standoff * standoff
    c_max = np.clip((base - reach[0] ** 2) / denom, -1.0, 1.0)
    c_min = (base - reach[1] ** 2) / denom
    if c_min > 1.0:
        return (np.pi, 0.0)
    return (float(math.acos(c_max)), float(math.acos(max(c_min, -1.0))))


def make_object(object_class: str, rng, pose=None, name: str | None = None) -> GraspObject:
    """Make a random object of a class, sized for the gripper (see the module docstring).

    Args:
        object_class: one of :data:`OBJECT_CLASSES`.
        rng: ``np.random.Generator`` (or a seed); the same generator state gives the same object.
        pose: ``(x, y, theta)``; None draws one with :func:`random_pose` (after the shape).
        name: the object's name; defaults to the class name.

    Returns:
        The placed object.

    Raises:
        InvalidParameterError: for an unknown class or a malformed pose.
    """
    if object_class not in OBJECT_CLASSES:
        raise InvalidParameterError(
            f'unknown object class {object_class!r}: choose one of {", ".join(OBJECT_CLASSES)}')
    g = _rng(rng)
    for _ in range(_MAX_TRIES):
        local, params = _shape(object_class, g)
        local = _centred(local)
        obj = GraspObject(name or object_class, object_class, local, (0.0, 0.0, 0.0), params)
        if MIN_WIDTH_RANGE[0] <= obj.min_width <= MIN_WIDTH_RANGE[1] and obj.diameter <= MAX_DIAMETER:
            break
    else:  # pragma: no cover - the parameter ranges make this practically impossible
        raise RuntimeError(f'could not draw a {object_class} within the size limits')
    return place(obj, random_pose(g) if pose is None else pose)


def place(obj: GraspObject, pose) -> GraspObject:
    """The same object moved to a new pose ``(x, y, theta)`` (centre of mass and orientation)."""
    p = np.asarray(pose, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InvalidParameterError(f'pose must be a finite (x, y, theta), got {np.asarray(pose).tolist()}')
    new_pose = (float(p[0]), float(p[1]), float(p[2]))
    contour = np.ascontiguousarray(transform_points(obj.local_contour, new_pose))
    return GraspObject(obj.name, obj.object_class, contour, new_pose, dict(obj.params))


def random_object(rng, classes: Sequence[str] | None = None, pose=None,
                  name: str | None = None) -> GraspObject:
    """An object of a class drawn uniformly from ``classes`` (default: all), at a random pose.

    Args:
        rng: ``np.random.Generator`` (or a seed).
        classes: the classes to draw from; default :data:`OBJECT_CLASSES`.
        pose: optional fixed pose.
        name: optional name (default: the class name).
    """
    g = _rng(rng)
    pool = tuple(classes) if classes is not None else OBJECT_CLASSES
    if not pool:
        raise InvalidParameterError('classes is empty: give at least one object class')
    return make_object(pool[int(g.integers(len(pool)))], g, pose=pose, name=name)


def object_database(count: int, rng, classes: Sequence[str] | None = None) -> list[GraspObject]:
    """A balanced set of ``count`` objects, the classes cycled then shuffled.

    Names are ``<class>_<k>`` with k counting the objects of that class (``ellipse_00``, ...).

    Args:
        count: number of objects (>= 0).
        rng: ``np.random.Generator`` (or a seed).
        classes: the classes to use; default :data:`OBJECT_CLASSES`.
    """
    if count < 0:
        raise InvalidParameterError(f'count must be >= 0, got {count}')
    g = _rng(rng)
    pool = tuple(classes) if classes is not None else OBJECT_CLASSES
    if not pool:
        raise InvalidParameterError('classes is empty: give at least one object class')
    order = [pool[i % len(pool)] for i in range(count)]
    order = [order[i] for i in g.permutation(count)]
    seen: dict[str, int] = {}
    out = []
    for cls in order:
        k = seen.get(cls, 0)
        seen[cls] = k + 1
        out.append(make_object(cls, g, name=f'{cls}_{k:02d}'))
    return out
