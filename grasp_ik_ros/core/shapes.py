"""Objects in 3-D: closed triangle meshes and the primitives built as such meshes.

A :class:`Shape` is an immutable closed triangle mesh in a frame (metres). Its faces are
counter-clockwise seen from outside, so the right-hand normal ``(b - a) x (c - a)`` of a face
``(a, b, c)`` points out of the object. Every shape is validated when it is built: at least 4
triangles, finite vertices, no degenerate (zero-area) triangle, closed (every edge in exactly
two triangles), consistently oriented (the two triangles of an edge traverse it in opposite
directions) and a positive volume (a mesh whose faces all point inward is turned outward).
Anything else raises :class:`~grasp_ik_ros.errors.InvalidShapeError` naming the triangle or edge.

The centre of mass of a shape is its volume centroid (a uniform solid). Primitives (box,
cylinder, sphere, ellipsoid, capsule) are meshes at a resolution (``segments`` around the axis)
placed at a rigid pose ``T_base_object`` (4 x 4; None = identity); the volume of a curved
primitive converges to the analytic one as ``(2 pi / segments)^2`` (0.6 % at 32).

The JSON form (CLI contacts files, :func:`shape_from_dict`): ``{"vertices": [[x, y, z], ...],
"faces": [[i, j, k], ...]}`` or one primitive ``{"box": {"size": [x, y, z]}}``,
``{"cylinder": {"radius": r, "length": l}}``, ``{"sphere": {"radius": r}}``,
``{"ellipsoid": {"radii": [a, b, c]}}``, ``{"capsule": {"radius": r, "length": l}}``, each
with an optional ``"pose": {"position": [x, y, z], "orientation": [x, y, z, w]}`` and
``"segments"`` inside the primitive; an optional ``"frame_id"`` beside them. Every level refuses a
key it does not take, naming its path and the valid keys, and a known key at the wrong level says
where it belongs (``shape.pose: "pose" belongs inside "box"``).

**Limits**: at most :data:`MAX_TRIANGLES` triangles and :data:`MAX_VERTICES` vertices, counted
before any array is made (a larger mesh is refused in one line naming the limit).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from grasp_ik_ros.core.keys import key_problem
from grasp_ik_ros.errors import InvalidShapeError

__all__ = ['Shape', 'closest_on_triangles', 'pose_matrix', 'shape_from_dict']

#: A triangle with area below this times the squared bounding-box diagonal is degenerate.
DEGENERATE_AREA_RTOL = 1e-12
#: A mesh with volume below this times the cubed bounding-box diagonal encloses none.
FLAT_VOLUME_RTOL = 1e-9
#: Default resolution of the curved primitives (vertices around the axis).
SEGMENTS = 32
#: Most triangles a shape may have (larger meshes are refused before any array is made): a scanned
#: object is a few thousand; each triangle costs about 1 kB in the surface features' geodesic graph.
MAX_TRIANGLES = 200_000
#: Most vertices a mesh may list: every vertex of a closed mesh of MAX_TRIANGLES triangles, three times over.
MAX_VERTICES = 3 * MAX_TRIANGLES
#: Largest vertex coordinate (m, in the base frame): a robot's objects and obstacles lie within metres; beyond this the
#: welding of a triangle list (integers of ``p / weld``) and the distances overflow.
MAX_COORDINATE = 1e4
#: Query points x triangles handled at once by :meth:`Shape.closest` / :meth:`Shape.contains`.
_CHUNK = 200_000


def _count(value, most: int, what: str, name: str) -> None:
    """Refuse a sequence of more than ``most`` entries before any array is made of it."""
    try:
        count = len(value)
    except TypeError:
        return  # not a sequence: the conversion says what is wrong
    if count > most:
        raise InvalidShapeError(f'the shape has {count} {what}; at most {most} are accepted ({name}): simplify the '
                                'mesh')


def _vertices(value) -> np.ndarray:
    _count(value, MAX_VERTICES, 'vertices', 'MAX_VERTICES')
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidShapeError(f'shape vertices must be a list of (x, y, z) numbers: {exc}') from None
    if v.ndim != 2 or v.shape[1] != 3:
        raise InvalidShapeError(f'shape vertices must have shape (m, 3), got {v.shape}')
    if not np.all(np.isfinite(v)):
        bad = int(np.argwhere(~np.isfinite(v))[0][0])
        raise InvalidShapeError(f'shape vertex {bad} has a NaN or infinite coordinate: {v[bad].tolist()}; '
                                'every vertex must be finite')
    if v.size and float(np.max(np.abs(v))) > MAX_COORDINATE:
        bad = int(np.argmax(np.max(np.abs(v), axis=1)))
        raise InvalidShapeError(f'shape vertex {bad} is {v[bad].tolist()}: coordinates are metres in the base frame, '
                                f'at most {MAX_COORDINATE:g} in size (MAX_COORDINATE)')
    return v


def _faces(value, m: int) -> np.ndarray:
    _count(value, MAX_TRIANGLES, 'triangles', 'MAX_TRIANGLES')
    try:
        raw = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidShapeError(f'shape faces must be a list of (i, j, k) vertex indices: {exc}') from None
    if raw.size == 0:
        raise InvalidShapeError('the shape has no triangles: a closed mesh needs at least 4')
    if raw.ndim != 2 or raw.shape[1] != 3:
        raise InvalidShapeError(f'shape faces must have shape (k, 3), got {raw.shape}')
    if raw.shape[0] > MAX_TRIANGLES:
        raise InvalidShapeError(f'the shape has {raw.shape[0]} triangles; at most {MAX_TRIANGLES} are accepted '
                                '(MAX_TRIANGLES): simplify the mesh')
    if not np.all(np.isfinite(raw)) or np.any(raw != np.round(raw)):
        bad = int(np.argwhere(~np.isfinite(raw) | (raw != np.round(raw)))[0][0])
        raise InvalidShapeError(f'triangle {bad} has a non-integer vertex index: {raw[bad].tolist()}')
    out = (raw < 0) | (raw >= m)
    if np.any(out):
        bad = int(np.argwhere(out)[0][0])
        raise InvalidShapeError(f'triangle {bad} uses vertex indices {raw[bad].tolist()}; valid are 0..{m - 1}')
    f = raw.astype(np.int64)
    if f.shape[0] < 4:
        raise InvalidShapeError(f'the shape has {f.shape[0]} triangles: a closed mesh needs at least 4')
    return f


def _check_topology(faces: np.ndarray) -> None:
    """Refuse open, non-manifold or inconsistently oriented meshes (each edge in two opposite triangles)."""
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    owner = np.tile(np.arange(faces.shape[0]), 3)
    undirected = np.sort(directed, axis=1)
    keys, inverse, counts = np.unique(undirected, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    if np.any(counts != 2):
        e = int(np.argmax(counts != 2))
        tris = sorted(owner[inverse == e].tolist())
        what = 'the mesh is open there' if counts[e] == 1 else 'the mesh is not a manifold there'
        raise InvalidShapeError(f'edge ({keys[e][0]}, {keys[e][1]}) belongs to {counts[e]} triangle(s) {tris}: '
                                f'{what}; a closed mesh has every edge in exactly two triangles')
    dkeys, dinv, dcounts = np.unique(directed, axis=0, return_inverse=True, return_counts=True)
    if np.any(dcounts > 1):
        e = int(np.argmax(dcounts > 1))
        tris = sorted(owner[dinv.reshape(-1) == e].tolist())
        raise InvalidShapeError(f'triangles {tris[0]} and {tris[1]} traverse edge ({dkeys[e][0]}, {dkeys[e][1]}) in '
                                'the same direction: the orientation is inconsistent; give every triangle '
                                'counter-clockwise seen from outside')


def _rigid(pose) -> np.ndarray:
    if pose is None:
        return np.eye(4)
    try:
        t = np.asarray(pose, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidShapeError(f'a pose must be a 4 x 4 homogeneous transform: {exc}') from None
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise InvalidShapeError(f'a pose must be a finite 4 x 4 homogeneous transform, got shape {t.shape}')
    r = t[:3, :3]
    if (not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or abs(np.linalg.det(r) - 1.0) > 1e-6
            or not np.allclose(t[3], [0.0, 0.0, 0.0, 1.0])):
        raise InvalidShapeError('a pose must be rigid: an orthonormal rotation with determinant +1 and last '
                                'row (0, 0, 0, 1)')
    return t


def _positive(name: str, value, count: int = 1) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidShapeError(f'{name} must be {count} number(s): {exc}') from None
    if v.shape[0] != count or not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        raise InvalidShapeError(f'{name} must be {count} finite number(s) > 0 (metres), got {v.tolist()}')
    return v


def _segments(segments) -> int:
    if isinstance(segments, bool) or not isinstance(segments, (int, np.integer)) or not 8 <= segments <= 1024:
        raise InvalidShapeError(f'segments must be an integer in [8, 1024], got {segments!r}')
    return int(segments)


def _revolution(profile: np.ndarray, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """A closed surface of revolution about z from a profile (rho, z), first and last point on the axis."""
    rings = profile[1:-1]
    phi = 2.0 * np.pi * np.arange(segments) / segments
    ring_xyz = np.stack([rings[:, 0:1] * np.cos(phi), rings[:, 0:1] * np.sin(phi),
                         np.broadcast_to(rings[:, 1:2], (rings.shape[0], segments))], axis=2).reshape(-1, 3)
    vertices = np.vstack([[0.0, 0.0, profile[0, 1]], ring_xyz, [0.0, 0.0, profile[-1, 1]]])
    top = vertices.shape[0] - 1
    i = np.arange(segments)
    j = (i + 1) % segments
    faces = [np.stack([np.zeros(segments, int), 1 + j, 1 + i], axis=1)]
    for ring in range(rings.shape[0] - 1):
        lo, up = 1 + ring * segments, 1 + (ring + 1) * segments
        faces.append(np.stack([lo + i, lo + j, up + j], axis=1))
        faces.append(np.stack([lo + i, up + j, up + i], axis=1))
    last = 1 + (rings.shape[0] - 1) * segments
    faces.append(np.stack([np.full(segments, top), last + i, last + j], axis=1))
    return vertices, np.vstack(faces)


def _steps(length: float, edge: float) -> np.ndarray:
    """Fractions (0, 1] splitting ``length`` into pieces close to ``edge``."""
    count = max(1, int(round(length / edge)))
    return np.arange(1, count + 1) / count


def _cap(radius: float, z: float, edge: float, rising: bool) -> np.ndarray:
    """Profile points of a flat disc cap from the axis out (``rising``) or back to it, without the axis point."""
    t = _steps(radius, edge)
    pts = np.stack([radius * t, np.full_like(t, z)], axis=1)
    return pts if rising else pts[::-1][1:]


def _hemisphere(radius: float, z0: float, quarter: int, lower: bool) -> np.ndarray:
    theta = 0.5 * np.pi * np.arange(quarter + 1) / quarter
    if lower:
        return np.stack([radius * np.sin(theta), z0 - radius * np.cos(theta)], axis=1)
    return np.stack([radius * np.cos(theta), z0 + radius * np.sin(theta)], axis=1)


def _quaternion_matrix(q) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def pose_matrix(position=(0.0, 0.0, 0.0), orientation=(0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
    """4 x 4 transform from a position (x, y, z) and a unit quaternion (x, y, z, w), as in ROS poses.

    Raises:
        InvalidShapeError: on a non-finite position or a quaternion that is not of unit length (within 1e-3).
    """
    try:
        p = np.asarray(position, dtype=float).reshape(3)
        q = np.asarray(orientation, dtype=float).reshape(4)
    except (TypeError, ValueError) as exc:
        raise InvalidShapeError(f'a pose is a position [x, y, z] and an orientation [x, y, z, w]: {exc}') from None
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))) or abs(np.linalg.norm(q) - 1.0) > 1e-3:
        raise InvalidShapeError(f'a pose needs a finite position and a unit quaternion, got {p.tolist()} '
                                f'{q.tolist()}')
    t = np.eye(4)
    t[:3, :3] = _quaternion_matrix(q)
    t[:3, 3] = p
    return t


@dataclass(frozen=True, eq=False)
class Shape:
    """An immutable closed triangle mesh in a frame (module docstring); build with :meth:`mesh` or a primitive.

    Attributes:
        vertices: ``(m, 3)`` vertex positions (m).
        faces: ``(k, 3)`` vertex indices, counter-clockwise seen from outside.
        frame_id: the frame the vertices are expressed in.
    """

    vertices: np.ndarray
    faces: np.ndarray
    frame_id: str = 'base_link'

    def __post_init__(self) -> None:
        """Validate (module docstring) and turn an all-inward mesh outward.

        Raises:
            InvalidShapeError: with the offending triangle or edge and what is valid.
        """
        v = _vertices(self.vertices)
        f = _faces(self.faces, v.shape[0])
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        cross = np.cross(b - a, c - a)
        double_area = np.linalg.norm(cross, axis=1)
        diag2 = float(np.sum(np.ptp(v[np.unique(f)], axis=0) ** 2))
        flat = (double_area <= 2.0 * DEGENERATE_AREA_RTOL * diag2) | (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) \
            | (f[:, 0] == f[:, 2])
        if np.any(flat):
            bad = int(np.argmax(flat))
            raise InvalidShapeError(f'triangle {bad} (vertices {f[bad].tolist()}) has zero area: a degenerate '
                                    'triangle; every triangle must span an area')
        _check_topology(f)
        ref = v[f].reshape(-1, 3).mean(axis=0)
        volume = float(np.einsum('ij,ij->', a - ref, np.cross(b - ref, c - ref))) / 6.0
        if abs(volume) <= FLAT_VOLUME_RTOL * diag2 ** 1.5:
            raise InvalidShapeError('the mesh encloses no volume: give a closed surface around a solid')
        if volume < 0.0:
            f = f[:, [0, 2, 1]]
            cross = -cross
        v = np.array(v, dtype=float)
        f = np.ascontiguousarray(f)
        v.setflags(write=False)
        f.setflags(write=False)
        object.__setattr__(self, 'vertices', v)
        object.__setattr__(self, 'faces', f)
        object.__setattr__(self, 'frame_id', str(self.frame_id))
        object.__setattr__(self, '_cross', cross)

    @classmethod
    def mesh(cls, vertices, faces, frame_id: str = 'base_link') -> Shape:
        """A validated shape from vertices ``(m, 3)`` and faces ``(k, 3)`` (see the module docstring)."""
        return cls(vertices, faces, frame_id)

    @classmethod
    def from_triangle_list(cls, points, frame_id: str = 'base_link', weld: float = 1e-9) -> Shape:
        """A shape from the RViz TRIANGLE_LIST form: every 3 consecutive points one triangle.

        Points equal after rounding to multiples of ``weld`` (m) become one vertex.

        Raises:
            InvalidShapeError: when the count is not a multiple of 3 or the welded mesh is invalid.
        """
        _count(points, 3 * MAX_TRIANGLES, 'triangle-list points', f'3 per triangle, MAX_TRIANGLES {MAX_TRIANGLES}')
        p = _vertices(points) if np.size(points) else np.zeros((0, 3))
        if p.shape[0] == 0:
            raise InvalidShapeError('the shape has no triangles: a closed mesh needs at least 4')
        if p.shape[0] % 3:
            raise InvalidShapeError(f'a triangle list has 3 points per triangle; got {p.shape[0]} points')
        if not (np.isfinite(weld) and weld > 0.0):
            raise InvalidShapeError(f'weld must be a finite distance > 0, got {weld}')
        keys = np.round(p / weld).astype(np.int64)
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        return cls(p[first], inverse.reshape(-1, 3), frame_id)

    @classmethod
    def box(cls, size, pose=None, frame_id: str = 'base_link') -> Shape:
        """A box of edge lengths ``size`` (3,) centred at the pose's origin, edges along its axes (12 triangles)."""
        half = 0.5 * _positive('box size', size, 3)
        corners = np.array([[(i & 1) * 2 - 1, ((i >> 1) & 1) * 2 - 1, ((i >> 2) & 1) * 2 - 1]
                            for i in range(8)], dtype=float) * half
        faces = [[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                 [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]]
        return cls._placed(corners, faces, pose, frame_id)

    @classmethod
    def cylinder(cls, radius: float, length: float, pose=None, frame_id: str = 'base_link',
                 segments: int = SEGMENTS) -> Shape:
        """A cylinder about the pose's z axis, centred at its origin; caps and side split into near-square cells."""
        r = float(_positive('cylinder radius', radius)[0])
        half = 0.5 * float(_positive('cylinder length', length)[0])
        s = _segments(segments)
        edge = 2.0 * np.pi * r / s
        t = _steps(2 * half, edge)
        side = np.stack([np.full(t.shape, r), -half + 2 * half * t], axis=1)
        profile = np.vstack([[0.0, -half], _cap(r, -half, edge, True), side, _cap(r, half, edge, False), [0.0, half]])
        return cls._placed(*_revolution(profile, s), pose, frame_id)

    @classmethod
    def sphere(cls, radius: float, pose=None, frame_id: str = 'base_link', segments: int = SEGMENTS) -> Shape:
        """A sphere centred at the pose's origin (latitude-longitude mesh, ``segments // 2`` latitude bands)."""
        return cls.ellipsoid(np.full(3, float(_positive('sphere radius', radius)[0])), pose, frame_id, segments)

    @classmethod
    def ellipsoid(cls, radii, pose=None, frame_id: str = 'base_link', segments: int = SEGMENTS) -> Shape:
        """An ellipsoid with semi-axes ``radii`` (3,) along the pose's axes, centred at its origin."""
        abc = _positive('ellipsoid radii', radii, 3)
        s = _segments(segments)
        theta = np.pi * np.arange(s // 2 + 1) / (s // 2)
        vertices, faces = _revolution(np.stack([np.sin(theta), -np.cos(theta)], axis=1), s)
        return cls._placed(vertices * abc, faces, pose, frame_id)

    @classmethod
    def capsule(cls, radius: float, length: float, pose=None, frame_id: str = 'base_link',
                segments: int = SEGMENTS) -> Shape:
        """A capsule about the pose's z axis: a cylinder part of ``length`` with hemispherical ends of ``radius``."""
        r = float(_positive('capsule radius', radius)[0])
        half = 0.5 * float(_positive('capsule length', length)[0])
        s = _segments(segments)
        quarter = max(2, s // 4)
        side = _steps(2 * half, 2.0 * np.pi * r / s)
        profile = np.vstack([_hemisphere(r, -half, quarter, True),
                             np.stack([np.full(side.shape, r), -half + 2 * half * side], axis=1)[:-1],
                             _hemisphere(r, half, quarter, False)])
        profile[[0, -1], 0] = 0.0
        return cls._placed(*_revolution(profile, s), pose, frame_id)

    @classmethod
    def _placed(cls, vertices, faces, pose, frame_id: str) -> Shape:
        t = _rigid(pose)
        v = np.asarray(vertices, dtype=float) @ t[:3, :3].T + t[:3, 3]
        return cls(v, np.asarray(faces), frame_id)

    def transformed(self, T, frame_id: str | None = None) -> Shape:
        """The shape moved by the rigid transform ``T`` (4 x 4): vertices ``T @ v``; optionally in a new frame."""
        return self._placed(self.vertices, self.faces, T, self.frame_id if frame_id is None else frame_id)

    def triangle_list(self) -> np.ndarray:
        """``(3k, 3)`` the corners of every triangle in order (the RViz TRIANGLE_LIST form)."""
        return self.vertices[self.faces].reshape(-1, 3)

    def to_dict(self) -> dict:
        """JSON-friendly form ``{"frame_id", "vertices", "faces"}`` (read back by :func:`shape_from_dict`)."""
        return {'frame_id': self.frame_id, 'vertices': self.vertices.tolist(), 'faces': self.faces.tolist()}

    @cached_property
    def face_areas(self) -> np.ndarray:
        """``(k,)`` triangle areas (m^2)."""
        return 0.5 * np.linalg.norm(self._cross, axis=1)

    @cached_property
    def face_normals(self) -> np.ndarray:
        """``(k, 3)`` outward unit normals of the triangles."""
        return self._cross / (2.0 * self.face_areas[:, None])

    @property
    def area(self) -> float:
        """Surface area (m^2)."""
        return float(self.face_areas.sum())

    @cached_property
    def _volume_and_centroid(self) -> tuple[float, np.ndarray]:
        corners = self.vertices[self.faces]
        ref = corners.reshape(-1, 3).mean(axis=0)
        a, b, c = corners[:, 0] - ref, corners[:, 1] - ref, corners[:, 2] - ref
        six_v = np.einsum('ij,ij->i', a, np.cross(b, c))
        volume = float(six_v.sum()) / 6.0
        centroid = ref + (six_v[:, None] * (a + b + c)).sum(axis=0) / (24.0 * volume)
        return volume, centroid

    @property
    def volume(self) -> float:
        """Enclosed volume (m^3), > 0."""
        return self._volume_and_centroid[0]

    @property
    def centroid(self) -> np.ndarray:
        """``(3,)`` volume centroid: the centre of mass of the uniform solid."""
        return self._volume_and_centroid[1].copy()

    @property
    def bounds(self) -> np.ndarray:
        """``(2, 3)`` the lower and upper corner of the axis-aligned bounding box of the used vertices."""
        used = self.vertices[np.unique(self.faces)]
        return np.stack([used.min(axis=0), used.max(axis=0)])

    def sample_surface(self, count: int, rng) -> tuple[np.ndarray, np.ndarray]:
        """``count`` points uniform by area on the surface and the outward unit normals there (face normals).

        Args:
            count: number of points (>= 0).
            rng: a ``numpy.random.Generator`` or an integer seed.
        """
        rng = np.random.default_rng(rng)
        count = int(count)
        if count < 0:
            raise InvalidShapeError(f'count must be >= 0, got {count}')
        tri = rng.choice(self.faces.shape[0], size=count, p=self.face_areas / self.face_areas.sum())
        u, w = rng.random(count), rng.random(count)
        su = np.sqrt(u)
        corners = self.vertices[self.faces[tri]]
        points = ((1.0 - su)[:, None] * corners[:, 0] + (su * (1.0 - w))[:, None] * corners[:, 1]
                  + (su * w)[:, None] * corners[:, 2])
        return points, self.face_normals[tri].copy()

    def closest(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The nearest surface point of each query point, the outward face normal there, the distance.

        Args:
            points: ``(3,)`` or ``(n, 3)`` query points.

        Returns:
            ``(points (n, 3), normals (n, 3), distances (n,))``; the nearest triangle's normal.
        """
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        out_p = np.empty_like(p)
        out_f = np.empty(p.shape[0], dtype=np.int64)
        corners = self.vertices[self.faces]
        step = max(1, _CHUNK // self.faces.shape[0])
        for start in range(0, p.shape[0], step):
            q = p[start:start + step]
            near = closest_on_triangles(q, corners)
            d2 = np.sum((near - q[:, None, :]) ** 2, axis=2)
            j = np.argmin(d2, axis=1)
            out_p[start:start + step] = near[np.arange(q.shape[0]), j]
            out_f[start:start + step] = j
        return out_p, self.face_normals[out_f].copy(), np.linalg.norm(out_p - p, axis=1)

    def contains(self, points) -> np.ndarray:
        """``(n,)`` True for the query points inside the solid (winding number > 1/2; on the surface: either)."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        corners = self.vertices[self.faces]
        inside = np.empty(p.shape[0], dtype=bool)
        step = max(1, _CHUNK // self.faces.shape[0])
        for start in range(0, p.shape[0], step):
            r = corners[None, :, :, :] - p[start:start + step, None, None, :]
            a, b, c = r[..., 0, :], r[..., 1, :], r[..., 2, :]
            la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
            det = np.einsum('...i,...i', a, np.cross(b, c))
            den = (la * lb * lc + np.einsum('...i,...i', a, b) * lc + np.einsum('...i,...i', a, c) * lb
                   + np.einsum('...i,...i', b, c) * la)
            inside[start:start + step] = np.arctan2(det, den).sum(axis=1) > np.pi
        return inside


def closest_on_triangles(p: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """``(n, k, 3)`` the point of each triangle ``corners (k, 3, 3)`` nearest to each point ``p (n, 3)``."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    ab, ac = b - a, c - a
    ap = p[:, None, :] - a[None]
    d00, d01, d11 = np.sum(ab * ab, axis=1), np.sum(ab * ac, axis=1), np.sum(ac * ac, axis=1)
    d20, d21 = np.einsum('nkd,kd->nk', ap, ab), np.einsum('nkd,kd->nk', ap, ac)
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    inside = (v >= 0.0) & (w >= 0.0) & (v + w <= 1.0)
    best = a[None] + v[..., None] * ab[None] + w[..., None] * ac[None]
    best_d = np.where(inside, np.sum((best - p[:, None, :]) ** 2, axis=2), np.inf)
    for start, end in ((a, b), (b, c), (c, a)):
        e = end - start
        t = np.clip(np.einsum('nkd,kd->nk', p[:, None, :] - start[None], e) / np.sum(e * e, axis=1), 0.0, 1.0)
        q = start[None] + t[..., None] * e[None]
        d = np.sum((q - p[:, None, :]) ** 2, axis=2)
        better = d < best_d
        best = np.where(better[..., None], q, best)
        best_d = np.where(better, d, best_d)
    return best


_PRIMITIVES = {
    'box': (Shape.box, ('size',)),
    'cylinder': (Shape.cylinder, ('radius', 'length')),
    'sphere': (Shape.sphere, ('radius',)),
    'ellipsoid': (Shape.ellipsoid, ('radii',)),
    'capsule': (Shape.capsule, ('radius', 'length')),
}
#: The keys of a shape object, of a primitive (beside its own sizes) and of a pose.
SHAPE_KEYS = ('frame_id', 'vertices', 'faces', *_PRIMITIVES)
PRIMITIVE_OPTIONS = ('pose', 'segments')
POSE_KEYS = ('position', 'orientation')
PRIMITIVE_SIZES = tuple(dict.fromkeys(k for _build, keys in _PRIMITIVES.values() for k in keys))


def _forms() -> str:
    return ('{"vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]} or one of '
            + ', '.join('{"%s": {%s}}' % (name, ', '.join(f'"{k}": ...' for k in keys))  # noqa: UP031
                        for name, (_, keys) in _PRIMITIVES.items()))


def _check_keys(data: dict, valid, path: str, elsewhere: dict[str, str]) -> None:
    problem = key_problem(data, valid, path, elsewhere)
    if problem is not None:
        raise InvalidShapeError(problem)


def shape_from_dict(data, default_frame: str = 'base_link', path: str = 'shape') -> Shape:
    """A shape from its JSON form (module docstring): a mesh or one primitive at an optional pose.

    Args:
        data: the parsed JSON object.
        default_frame: its frame when it names none.
        path: where it is in the document, for the messages (``shape``, ``obstacles[2]``).

    Raises:
        InvalidShapeError: on a malformed document, an unknown or misplaced key (naming its path, where it
            belongs and the valid keys), or a mesh over the limits.
    """
    if not isinstance(data, dict):
        raise InvalidShapeError(f'{path}: a shape must be a JSON object: {_forms()}')
    kinds = [k for k in _PRIMITIVES if k in data]
    inside = f'inside "{kinds[0]}"' if len(kinds) == 1 else 'inside the primitive ("box": {..., "pose": ...})'
    if 'vertices' in data or 'faces' in data:
        inside = 'inside a primitive only: a mesh takes none (give its vertices in its frame)'
    _check_keys(data, SHAPE_KEYS, path, {
        **{k: inside for k in (*PRIMITIVE_OPTIONS, *PRIMITIVE_SIZES)},
        **{k: f'inside "pose" (inside "{kinds[0]}")' if len(kinds) == 1 else 'inside "pose"' for k in POSE_KEYS}})
    frame = data.get('frame_id', default_frame)
    if not isinstance(frame, str):
        raise InvalidShapeError(f'{path}.frame_id must be a string (a frame name), got {frame!r}')
    if 'vertices' in data or 'faces' in data:
        if kinds:
            raise InvalidShapeError(f'{path}: a shape is a mesh or one primitive, not both ("vertices"/"faces" and '
                                    f'"{kinds[0]}")')
        if 'vertices' not in data or 'faces' not in data:
            raise InvalidShapeError(f'{path}: a mesh needs both "vertices" and "faces": {_forms()}')
        return Shape.mesh(data['vertices'], data['faces'], frame)
    if len(kinds) != 1 or not isinstance(data[kinds[0]], dict):
        given = f'{len(kinds)} primitives ({", ".join(kinds)})' if len(kinds) > 1 else \
            f'"{kinds[0]}" is not a JSON object' if kinds else 'neither a mesh nor a primitive'
        raise InvalidShapeError(f'{path}: a shape is a mesh or exactly one primitive, got {given}: {_forms()}')
    kind = kinds[0]
    build, keys = _PRIMITIVES[kind]
    spec = data[kind]
    at = f'{path}.{kind}'
    options = ('pose',) if kind == 'box' else PRIMITIVE_OPTIONS
    elsewhere = {'frame_id': f'in "{path}", beside "{kind}"',
                 **{k: f'inside "{at}.pose"' for k in POSE_KEYS}}
    if kind == 'box' and 'segments' in spec:
        raise InvalidShapeError(f'{at}.segments: a box is exact: it takes no "segments" (valid in "{at}": '
                                f'{", ".join(keys + options)})')
    _check_keys(spec, keys + options, at, elsewhere)
    missing = [k for k in keys if k not in spec]
    if missing:
        raise InvalidShapeError(f'{at} lacks {", ".join(missing)}: a {kind} takes {", ".join(keys)} and optional '
                                f'{", ".join(options)}')
    pose = spec.get('pose')
    if pose is not None:
        if not isinstance(pose, dict):
            raise InvalidShapeError(f'{at}.pose must be {{"position": [x, y, z], "orientation": [x, y, z, w]}}, '
                                    f'got {type(pose).__name__}')
        _check_keys(pose, POSE_KEYS, f'{at}.pose', {k: f'inside "{at}", beside "pose"' for k in keys + options})
        pose = pose_matrix(pose.get('position', (0.0, 0.0, 0.0)), pose.get('orientation', (0.0, 0.0, 0.0, 1.0)))
    extra = {'segments': spec['segments']} if 'segments' in spec else {}
    return build(*(spec[k] for k in keys), pose=pose, frame_id=frame, **extra)
