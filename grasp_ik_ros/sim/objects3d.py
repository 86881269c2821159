"""Objects in 3-D for a spatial robot: shape classes sized to its hand, placed in its workspace.

Every object is a :class:`GraspObject3D`: a closed triangle mesh (:class:`~grasp_ik_ros.core.shapes.Shape`)
in the robot's base frame, built in a local frame and placed at a pose ``T_base_object`` (4x4).
The centre of mass is the mesh's volume centroid.

Classes (:data:`OBJECT_CLASSES_3D`). Sizes are fractions of the hand's **span** ``w`` (the widest
opening between opposing fingertips, :meth:`HandSize.of_robot`), so one rule fits the Panda's
parallel gripper (w ~ 0.08 m) and the Allegro hand (w ~ 0.13 m); ``g`` is the width a grasp closes
across, uniform in ``[0.35, 0.75] w``:

=============  ================================================================================
``box``        sides g, g * 1.0-1.6, g * 1.5-3.0 (the long side along the object's z)
``cylinder``   diameter g, length g * 1.5-3.0 (axis = object z)
``sphere``     diameter g * 1.1-1.4 (a round thing the hand closes around)
``ellipsoid``  diameters g, g * 1.2-1.6, g * 1.6-2.4
``capsule``    diameter g, cylinder part g * 1.0-2.0 (axis = object z)
``prism``      a mesh built from vertices and faces: a convex polygon of 5-7 jittered vertices
               (inscribed diameter ~ g) extruded along z by g * 1.5-2.5
=============  ================================================================================

Placement (:class:`Workspace`): the workspace is read from the robot, not written per robot: the
fingertip centroids of random in-limit arm configurations (a seeded pool, the hand at home), kept
where the hand points down or sideways (the palm-to-fingertips direction's z at most 0.3), at a
height of 0.05-0.6 R and a distance from the base's z axis of 0.3-0.75 R, R the 99th percentile of
the centroids' distance from the base origin (the hand's reach); an object's centre is one of them
(jittered by 2 cm), shifted up so the object's lowest point clears the base plane by
:data:`TABLE_CLEARANCE`. Orientations: ``upright`` (object z up, a random yaw) or ``lying`` (object
z horizontal, a random yaw); the class says which (:data:`ORIENTATIONS`); spheres any. Each object
stands on a table (:attr:`GraspObject3D.table`): a box under its lowest point, its footprint plus
:data:`TABLE_MARGIN`, the obstacle of the demonstrator's collision check.

Rays (:func:`ray_cast`) find where a line first enters a mesh (Moller-Trumbore, vectorized):
the demonstrator puts fingertips there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from grasp_ik_ros.core.shapes import Shape
from grasp_ik_ros.errors import InvalidParameterError

#: The object classes.
OBJECT_CLASSES_3D = ('box', 'cylinder', 'sphere', 'ellipsoid', 'capsule', 'prism')
#: Orientations each class is drawn in (one at random).
ORIENTATIONS = {'box': ('upright',), 'cylinder': ('upright', 'lying'), 'sphere': ('upright',),
                'ellipsoid': ('lying',), 'capsule': ('lying',), 'prism': ('upright',)}
#: The grasp width range, as fractions of the hand's span.
GRASP_WIDTH = (0.35, 0.75)
#: Gap (m) between an object's lowest point and the base plane z = 0.
TABLE_CLEARANCE = 0.01
#: How far (m) the table under an object reaches beyond the object's footprint, and how thick it is.
TABLE_MARGIN = 0.08
TABLE_THICKNESS = 0.02
#: Mesh resolution of the round primitives (a bag stores every triangle: 12 keeps an example near 20 KB).
SEGMENTS = 12
#: Random configurations in the workspace pool.
WORKSPACE_SAMPLES = 4000


@dataclass(frozen=True)
class GraspObject3D:
    """One object: its mesh in the base frame and how it was made.

    Attributes:
        name: unique name, e.g. ``'cylinder_007'``.
        object_class: one of :data:`OBJECT_CLASSES_3D`.
        shape: the closed mesh in the base frame.
        pose: (4, 4) ``T_base_object`` (the local frame: origin at the volume centroid).
        params: the size parameters (m) and the orientation.
    """

    name: str
    object_class: str
    shape: Shape
    pose: np.ndarray
    params: dict = field(default_factory=dict)

    @cached_property
    def com(self) -> np.ndarray:
        """(3,) the centre of mass (the mesh's volume centroid)."""
        return np.asarray(self.shape.centroid, dtype=float)

    @cached_property
    def table(self) -> Shape:
        """The table the object stands on: a box under its lowest point, :data:`TABLE_MARGIN` beyond its footprint."""
        lo, hi = self.shape.bounds
        size = [hi[0] - lo[0] + 2 * TABLE_MARGIN, hi[1] - lo[1] + 2 * TABLE_MARGIN, TABLE_THICKNESS]
        pose = np.eye(4)
        pose[:3, 3] = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), lo[2] - 0.5 * TABLE_THICKNESS]
        return Shape.box(size, pose, frame_id=self.shape.frame_id)

    @property
    def axis(self) -> np.ndarray:
        """(3,) the object's z axis in the base frame (a cylinder's, capsule's, prism's axis)."""
        return self.pose[:3, 2].copy()

    def width(self, direction) -> float:
        """The extent of the mesh along a unit direction (max - min of the vertices' projections)."""
        d = np.asarray(direction, dtype=float)
        proj = self.shape.vertices @ (d / np.linalg.norm(d))
        return float(proj.max() - proj.min())


@dataclass(frozen=True)
class HandSize:
    """How big the objects of a hand are.

    Attributes:
        span: (m) the widest opening between the first finger (the thumb of a multi-finger hand)
            and the opposing fingertips' centroid, over the hand's joint ranges (arm fixed).
    """

    span: float

    @classmethod
    def of_robot(cls, robot, thumb: int = 0, samples: int = 512, seed: int = 0) -> HandSize:
        """The span of a robot's hand, from random hand configurations (the arm at home).

        ``thumb`` is the finger that opposes the others (:attr:`~grasp_ik_ros.sim.hand_pose.HandModel.thumb`).

        Only configurations whose pads face each other (the thumb's pressing direction within 60
        degrees of the line to the others, the others' within 60 degrees of the reverse) count.
        """
        from grasp_ik_ros.robots.urdf.placement import arm_joints

        rng = np.random.default_rng(seed)
        hand = ~arm_joints(robot.kinematics)
        q = np.tile(robot.home_vector, (samples, 1))
        q[:, hand] = robot.lower[hand] + rng.random((samples, int(hand.sum()))) * (robot.upper - robot.lower)[hand]
        tips = robot.fingertips(q)
        rest = [k for k in range(robot.n_fingers) if k != thumb]
        thumb_tip, others = tips.points[:, thumb], tips.points[:, rest].mean(axis=1)
        line = others - thumb_tip
        dist = np.linalg.norm(line, axis=1)
        unit = line / np.maximum(dist, 1e-12)[:, None]
        ok = np.ones(samples, dtype=bool)
        cos60 = 0.5
        if robot.padded[thumb]:
            ok &= np.sum(tips.pressing[:, thumb] * unit, axis=1) >= cos60
        for k in rest:
            if robot.padded[k]:
                ok &= np.sum(tips.pressing[:, k] * -unit, axis=1) >= cos60
        if not ok.any():
            raise InvalidParameterError(f'{robot.name}: no hand configuration puts the fingertips opposite each '
                                        'other; the demonstrator needs a hand that can close on an object')
        return cls(float(np.percentile(dist[ok], 90)))


class Workspace:
    """Where objects are placed for a robot: fingertip centroids of random configurations (see the module docstring).

    Args:
        robot: a spatial robot.
        samples: random configurations in the pool.
        seed: seed of the pool.
    """

    def __init__(self, robot, samples: int = WORKSPACE_SAMPLES, seed: int = 0):
        """Sample the pool."""
        rng = np.random.default_rng(seed)
        q = robot.lower + rng.random((samples, len(robot.joints))) * (robot.upper - robot.lower)
        q[:, ~_arm_mask(robot)] = robot.home_vector[~_arm_mask(robot)]
        tips = robot.fingertips(q).points
        centre = tips.mean(axis=1)
        sk_base = _palm_points(robot, q)
        approach = centre - sk_base
        approach /= np.maximum(np.linalg.norm(approach, axis=1), 1e-12)[:, None]
        reach = float(np.percentile(np.linalg.norm(centre, axis=1), 99))
        radial = np.linalg.norm(centre[:, :2], axis=1)
        keep = (approach[:, 2] <= 0.3) & (centre[:, 2] > 0.05 * reach) & (centre[:, 2] < 0.6 * reach) \
            & (radial > 0.3 * reach) & (radial < 0.75 * reach)
        if keep.sum() < 20:
            raise InvalidParameterError(f'{robot.name}: its hand reaches too few places above the base plane to put '
                                        'objects (fewer than 20 of the sampled configurations)')
        #: (k, 3) candidate object centres.
        self.points = centre[keep]
        #: (m) the 99th percentile of the fingertip centroid's distance from the base origin.
        self.reach = reach

    def sample(self, rng: np.random.Generator, jitter: float = 0.02) -> np.ndarray:
        """(3,) one position in the workspace (a pool point, jittered)."""
        p = self.points[int(rng.integers(len(self.points)))]
        return p + rng.normal(0.0, jitter, 3)


def _arm_mask(robot) -> np.ndarray:
    from grasp_ik_ros.robots.urdf.placement import arm_joints

    return arm_joints(robot.kinematics)


def _palm_points(robot, q: np.ndarray) -> np.ndarray:
    """(B, 3) the origin of the last joint frame that moves every finger (the wrist/palm)."""
    km = robot.kinematics
    shared = np.nonzero(np.all(km.ancestors, axis=0))[0]
    _rot, pos = km.frames(q)
    return pos[:, shared[-1]]


def _rotation_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _orientation(kind: str, rng: np.random.Generator) -> np.ndarray:
    yaw = _rotation_z(rng.uniform(-math.pi, math.pi))
    if kind == 'upright':
        return yaw
    lying = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # object z along base -y, then yaw
    return yaw @ lying


def _prism(width: float, height: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a convex prism (a jittered polygon extruded along z), outward CCW faces."""
    k = int(rng.integers(5, 8))
    angles = np.sort(2 * math.pi * (np.arange(k) + rng.uniform(-0.25, 0.25, k)) / k)
    radius = 0.5 * width / math.cos(math.pi / k) * rng.uniform(0.95, 1.05, k)
    ring = np.stack([radius * np.cos(angles), radius * np.sin(angles)], axis=1)
    verts = np.vstack([np.c_[ring, np.full(k, -0.5 * height)], np.c_[ring, np.full(k, 0.5 * height)],
                       [[0.0, 0.0, -0.5 * height], [0.0, 0.0, 0.5 * height]]])
    faces = []
    for i in range(k):
        j = (i + 1) % k
        faces += [(i, j, k + j), (i, k + j, k + i), (2 * k, j, i), (2 * k + 1, k + i, k + j)]
    return verts, np.array(faces)


def _local_shape(object_class: str, g: float, rng: np.random.Generator) -> tuple[Shape, dict]:
    """The object in its local frame (not yet centred on its centroid) and its parameters."""
    if object_class == 'box':
        size = (g, g * rng.uniform(1.0, 1.6), g * rng.uniform(1.5, 3.0))
        return Shape.box(size), {'size_x': size[0], 'size_y': size[1], 'size_z': size[2]}
    if object_class == 'cylinder':
        length = g * rng.uniform(1.5, 3.0)
        return Shape.cylinder(0.5 * g, length, segments=SEGMENTS), {'radius': 0.5 * g, 'length': length}
    if object_class == 'sphere':
        radius = 0.5 * g * rng.uniform(1.1, 1.4)
        return Shape.sphere(radius, segments=SEGMENTS), {'radius': radius}
    if object_class == 'ellipsoid':
        radii = (0.5 * g * rng.uniform(1.6, 2.4), 0.5 * g * rng.uniform(1.2, 1.6), 0.5 * g)
        params = {'radius_x': radii[0], 'radius_y': radii[1], 'radius_z': radii[2]}
        return Shape.ellipsoid(radii, segments=SEGMENTS), params
    if object_class == 'capsule':
        length = g * rng.uniform(1.0, 2.0)
        return Shape.capsule(0.5 * g, length, segments=SEGMENTS), {'radius': 0.5 * g, 'length': length}
    if object_class == 'prism':
        height = g * rng.uniform(1.5, 2.5)
        verts, faces = _prism(g, height, rng)
        return Shape.mesh(verts, faces), {'width': g, 'height': height, 'sides': int(len(faces) // 4)}
    raise InvalidParameterError(f'unknown 3-D object class {object_class!r}; known: {", ".join(OBJECT_CLASSES_3D)}')


def make_object_3d(object_class: str, rng: np.random.Generator, hand: HandSize, workspace: Workspace,
                   name: str | None = None, frame_id: str = 'base_link') -> GraspObject3D:
    """A random object of a class, sized for ``hand``, placed in ``workspace``.

    Raises:
        InvalidParameterError: for an unknown class.
    """
    g = hand.span * rng.uniform(*GRASP_WIDTH)
    local, params = _local_shape(object_class, g, rng)
    kind = ORIENTATIONS[object_class][int(rng.integers(len(ORIENTATIONS[object_class])))]
    rot = _orientation(kind, rng)
    centre = workspace.sample(rng)
    pose = np.eye(4)
    pose[:3, :3] = rot
    centred = local.transformed(_translation(-np.asarray(local.centroid, dtype=float)))
    placed = centred.transformed(pose)
    lowest = float(placed.vertices[:, 2].min())
    centre[2] = max(centre[2], TABLE_CLEARANCE - lowest)
    pose[:3, 3] = centre
    shape = Shape.mesh(centred.transformed(pose).vertices, centred.faces, frame_id=frame_id)
    params = dict(params, orientation=kind)
    return GraspObject3D(name or f'{object_class}', object_class, shape, pose, params)


def _translation(t) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = t
    return out


def object_database_3d(count: int, rng: np.random.Generator, hand: HandSize, workspace: Workspace,
                       classes: Sequence[str] | None = None, frame_id: str = 'base_link') -> list[GraspObject3D]:
    """``count`` objects, the classes balanced (round robin, then shuffled), named ``<class>_<index>``."""
    pool = list(OBJECT_CLASSES_3D if classes is None else classes)
    order = [pool[i % len(pool)] for i in range(count)]
    rng.shuffle(order)
    return [make_object_3d(cls, rng, hand, workspace, f'{cls}_{i:03d}', frame_id) for i, cls in enumerate(order)]


def ray_cast(shape: Shape, origins, directions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where rays first meet a mesh (Moller-Trumbore over every triangle).

    Args:
        shape: the mesh.
        origins: (r, 3) ray origins.
        directions: (r, 3) unit directions.

    Returns:
        (distance (r,) — inf when the ray misses —, hit points (r, 3), outward face normals (r, 3)
        at the hits; both NaN for a miss).
    """
    o = np.atleast_2d(np.asarray(origins, dtype=float))
    d = np.atleast_2d(np.asarray(directions, dtype=float))
    tri = shape.vertices[shape.faces]
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(d[:, None, :], e2[None])  # (r, k, 3)
    det = np.einsum('rkj,kj->rk', p, e1)
    ok = np.abs(det) > 1e-15
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = o[:, None, :] - v0[None]
    u = np.einsum('rkj,rkj->rk', s, p) * inv
    qv = np.cross(s, e1[None])
    v = np.einsum('rj,rkj->rk', d, qv) * inv
    t = np.einsum('kj,rkj->rk', e2, qv) * inv
    hit = ok & (u >= -1e-12) & (v >= -1e-12) & (u + v <= 1 + 1e-12) & (t > 1e-9)
    t = np.where(hit, t, np.inf)
    best = np.argmin(t, axis=1)
    dist = t[np.arange(len(o)), best]
    normals = np.asarray(shape.face_normals, dtype=float)[best]
    points = o + dist[:, None] * d
    miss = ~np.isfinite(dist)
    points[miss] = np.nan
    normals = np.where(miss[:, None], np.nan, normals)
    return dist, points, normals
