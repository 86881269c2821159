"""Surface patches for the features (:mod:`grasp_ik_ros.core.features`): geodesic discs on contours and meshes.

For a contact projected to ``q`` on the object's surface S and a scale ``r``, the patch
``D(q, r)`` is the set of surface points within geodesic distance ``r`` of ``q``, its boundary
``dD(q, r)`` the points at geodesic distance exactly ``r``, and its vector area
``N(q, r) = integral over D of n dA`` (``n`` the outward unit normal). The features fit a plane
to ``dD`` and orient it by ``N``. Two sources give these, behind one :class:`Patches` result:

* :class:`ContourPatches` (exact): on a contour, a 1-D surface, the geodesic distance is the
  arc length, so ``dD = {gamma(s - r), gamma(s + r)}`` (``gamma(s)`` the contour point at arc
  length ``s``, ``s`` that of ``q``), and since ``n = perp(t)`` with ``t`` the unit tangent,
  ``N = integral_{s-r}^{s+r} perp(gamma'(u)) du = perp(gamma(s + r) - gamma(s - r))`` in closed form.
* :class:`MeshPatches` (approximate): on a :class:`~grasp_ik_ros.core.shapes.Shape`. Per contact
  and scale, with ``h = r / resolution``, the surface inside the ball of radius ``R = r + h``
  around ``q`` (a geodesic disc of radius ``r`` lies inside the Euclidean ball of radius ``r``, so
  the restriction loses no path) is sampled: each nearby triangle gives the points of its
  barycentric lattice with edges of at most ``h`` (its corners included, so no triangle is
  skipped), a triangle larger than ``4 R`` the points of a square grid of spacing ``h`` in its
  plane around ``q``; the points are thinned to one per cube of edge ``0.75 h``. Sample points
  closer than ``2.3 h`` are joined by edges of their Euclidean length (except between points whose
  normals are more than 120 degrees apart: the two sides of a thin wall); the graph distances from
  ``q`` (Bellman-Ford, vectorized; equal to Dijkstra's) approximate the geodesic distance. ``dD`` is
  the set of points where the distance crosses ``r`` along the graph edges that cross it mostly
  radially (gaining at least 0.8 of their length: a chord along the boundary would put the point
  inside it), by linear interpolation; ``N`` is the sum of the normals of the samples inside times
  ``h^2``. When the disc covers all of the surface in reach (``r`` beyond the farthest point),
  ``dD`` is the set of the farthest samples (within ``h`` of the largest distance) and, as the
  vector area of a closed surface vanishes, ``N`` is taken along the surface normal at ``q``.

Error of the mesh geodesics (graph paths over-estimate the straight one): on a plane the boundary
found for ``r`` lies at a true distance 1.3 % below ``r`` (median), 2.6 % at most (resolution 5;
test_mesh_geodesic_error in test/core/test_surface_features.py checks 2.5 % / 5 %); on a 2024-triangle
sphere the convexity is within 6 % of ``R (1 - cos(r / R)) / r`` (part of it the mesh's own
polygonal error). Examples and queries share the approximation, so much of it cancels in the
comparison. Cost: ``python -m grasp_ik_ros.bench.surface_features``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.core.geometry import ContourGeometry, convex_hull, hull_centre
from grasp_ik_ros.core.shapes import Shape, closest_on_triangles
from grasp_ik_ros.errors import InvalidParameterError

__all__ = ['ContourPatches', 'MeshPatches', 'Patches', 'cross3', 'egocentric_frame', 'hull_centre_3d',
           'shape_descriptors', 'sharp_edges']

#: Sample points closer than this many grid spacings are neighbours in the geodesic graph.
NEIGHBOUR_SPACINGS = 2.3
#: The surface is sampled inside the ball of radius r + this many grid spacings around the contact.
BALL_MARGIN = 1.0
#: The samples are thinned to one per cube of this many grid spacings.
THINNING_SPACINGS = 0.75
#: The boundary is interpolated on the graph edges that cross it at least this radially (distance gained over
#: length): a chord along the boundary would put the point inside it.
RADIAL_SHARE = 0.8
#: Neighbouring samples whose normals' dot product is below this are not joined (the sides of a thin wall).
MIN_NORMAL_DOT = -0.5
#: Singular-value ratio below which points are coplanar (3-D) or collinear.
FLAT_RTOL = 1e-9


@dataclass(frozen=True)
class Patches:
    """The geodesic patches of n contacts at K scales.

    Attributes:
        projected: ``(n, d)`` the contacts projected on the surface (``q_i``).
        surface_normals: ``(n, d)`` the outward unit normal of the surface at ``q_i``.
        boundaries: ``boundaries[i][k]``, an ``(m, d)`` array of points of ``dD(q_i, r_k)``.
        vector_areas: ``(n, K, d)`` ``N(q_i, r_k)``.
    """

    projected: np.ndarray
    surface_normals: np.ndarray
    boundaries: tuple[tuple[np.ndarray, ...], ...]
    vector_areas: np.ndarray


@dataclass(frozen=True)
class ContourPatches:
    """Exact patches of a closed CCW contour (``(k, 2)``, see :mod:`grasp_ik_ros.core.geometry`)."""

    contour: np.ndarray

    def __call__(self, points: np.ndarray, scales: np.ndarray) -> Patches:
        """The patches of ``points (n, 2)`` at ``scales (K,)`` (module docstring)."""
        geo = ContourGeometry(self.contour, validate=False)
        proj = geo.project(points)
        a = geo.point_at(proj.arclength[:, None] - scales)
        b = geo.point_at(proj.arclength[:, None] + scales)
        chord = b - a
        vector_areas = np.stack([chord[..., 1], -chord[..., 0]], axis=-1)
        boundaries = tuple(tuple(np.stack([a[i, k], b[i, k]]) for k in range(scales.shape[0]))
                           for i in range(points.shape[0]))
        return Patches(proj.points, geo.normal_at(proj.points), boundaries, vector_areas)


@dataclass(frozen=True)
class MeshPatches:
    """Approximate patches of a closed triangle mesh by graph geodesics on a local grid (module docstring).

    Attributes:
        shape: the object's mesh.
        resolution: grid points per scale radius (``h = r / resolution``), >= 2.
    """

    shape: Shape
    resolution: int = 5

    def __post_init__(self) -> None:
        """Validate the resolution.

        Raises:
            InvalidParameterError: unless it is an integer >= 2.
        """
        if isinstance(self.resolution, bool) or not isinstance(self.resolution, (int, np.integer)) \
                or self.resolution < 2:
            raise InvalidParameterError(f'resolution must be an integer >= 2, got {self.resolution!r}')

    def __call__(self, points: np.ndarray, scales: np.ndarray) -> Patches:
        """The patches of ``points (n, 3)`` at ``scales (K,)`` (module docstring)."""
        corners = self.shape.vertices[self.shape.faces]
        on_triangles = closest_on_triangles(points, corners)
        tri_dist = np.linalg.norm(on_triangles - points[:, None, :], axis=2)
        nearest = np.argmin(tri_dist, axis=1)
        q = on_triangles[np.arange(points.shape[0]), nearest]
        normals = self.shape.face_normals[nearest]
        tri_dist += tri_dist[np.arange(points.shape[0]), nearest][:, None]  # >= the distance from q
        boundaries = []
        vector_areas = np.zeros((q.shape[0], scales.shape[0], 3))
        for i in range(q.shape[0]):
            row = []
            for k, r in enumerate(scales):
                h = float(r) / self.resolution
                near = np.nonzero(tri_dist[i] <= r + BALL_MARGIN * h)[0]
                boundary, vector_areas[i, k] = self._patch(q[i], normals[i], corners[near],
                                                           self.shape.face_normals[near], float(r), h)
                row.append(boundary)
            boundaries.append(tuple(row))
        return Patches(q, normals, tuple(boundaries), vector_areas)

    def _patch(self, q: np.ndarray, normal: np.ndarray, corners: np.ndarray, face_normals: np.ndarray,
               r: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        """``(boundary (m, 3), vector area (3,))`` of the disc of radius r around q on these triangles."""
        pts, nrm = _samples(q, corners, face_normals, h, r + BALL_MARGIN * h)
        x = np.vstack([q, pts])
        n = np.vstack([normal, nrm])
        near = ((x - q).astype(np.float32) / np.float32(h)).T.copy()  # the neighbour search in single precision
        gap = np.subtract.outer(near[0], near[0])
        np.square(gap, out=gap)
        term = np.subtract.outer(near[1], near[1])
        np.square(term, out=term)
        gap += term
        np.subtract.outer(near[2], near[2], out=term)
        np.square(term, out=term)
        gap += term
        joined = gap <= np.float32(NEIGHBOUR_SPACINGS ** 2)
        np.fill_diagonal(joined, False)
        dst, src = np.divmod(np.flatnonzero(joined), x.shape[0])  # row-major: dst ascending (np.nonzero's pairs)
        # the normals' dot products of the close pairs alone, summed in einsum's order, (x + z) + y
        c0, c1, c2 = n.T.copy()
        dot = c0[dst] * c0[src]
        dot += c2[dst] * c2[src]
        dot += c1[dst] * c1[src]
        facing = dot >= MIN_NORMAL_DOT
        dst, src = dst[facing], src[facing]
        c0, c1, c2 = x.T.copy()
        weight = np.square(c0[dst] - c0[src])
        weight += np.square(c1[dst] - c1[src])
        weight += np.square(c2[dst] - c2[src])
        np.sqrt(weight, out=weight)  # the edges' lengths, as np.linalg.norm sums them
        first = np.ones(dst.shape[0], dtype=bool)
        first[1:] = dst[1:] != dst[:-1]
        starts = np.flatnonzero(first)
        targets = dst[starts]
        d = np.full(x.shape[0], np.inf)
        d[0] = 0.0
        for _ in range(x.shape[0]):  # Jacobi steps: every target's new distance from the last step's distances
            old = d[targets]
            relaxed = np.minimum(old, np.minimum.reduceat(d[src] + weight, starts))
            if (relaxed == old).all():
                break
            d[targets] = relaxed
        inside = d < r
        vector_area = n[inside].sum(axis=0) * h * h
        cross = inside[src] & (d[dst] >= r) & np.isfinite(d[dst])
        radial = cross.copy()  # the step measured where it crosses (both ends reached: no inf - inf)
        radial[cross] = d[dst[cross]] - d[src[cross]] >= RADIAL_SHARE * weight[cross]
        i, j = (src[radial], dst[radial]) if radial.any() else (src[cross], dst[cross])
        if i.size:
            t = (r - d[i]) / (d[j] - d[i])
            return x[i] + t[:, None] * (x[j] - x[i]), vector_area
        reached = np.isfinite(d)
        far = reached & (d >= d[reached].max() - h)
        return x[far], normal * float(np.sum(inside)) * h * h


@functools.lru_cache(maxsize=256)
def _lattice(divisions: int) -> np.ndarray:
    """``(P, 3)`` barycentric weights of the points (i, j) / divisions, i + j <= divisions (read-only, cached)."""
    i, j = np.nonzero(np.add.outer(np.arange(divisions + 1), np.arange(divisions + 1)) <= divisions)
    w1, w2 = i / divisions, j / divisions
    out = np.stack([1.0 - w1 - w2, w1, w2], axis=1)
    out.setflags(write=False)
    return out


def _samples(q: np.ndarray, corners: np.ndarray, face_normals: np.ndarray, h: float, radius: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """Surface points of these triangles inside the ball (q, radius), about h apart, and their normals.

    A triangle no longer than ``4 radius`` gives the points of its barycentric lattice with edges
    of at most h (its corners included, so no triangle is skipped); a larger one the points of a
    square grid of spacing h in its plane around q. The points are then thinned to one per cube
    of edge ``0.75 h``.
    """
    side = corners - corners[:, [2, 0, 1]]  # np.roll(corners, 1, axis=1)'s edges, np.linalg.norm's sum
    longest = np.maximum.reduce(np.sqrt(np.add.reduce(side * side, axis=2)), axis=1)
    divisions = np.maximum(1, np.ceil(longest / h)).astype(int)
    small = longest <= 4.0 * radius
    out_p, out_n = [np.zeros((0, 3))], [np.zeros((0, 3))]
    for count in np.unique(divisions[small]):
        t = np.nonzero(small & (divisions == count))[0]
        out_p.append(_lattice_points(_lattice(int(count)), corners[t]).reshape(-1, 3))
        out_n.append(np.repeat(face_normals[t], out_p[-1].shape[0] // t.shape[0], axis=0))
    if not small.all():
        big_p, big_n = _plane_grid(q, corners[~small], face_normals[~small], h, radius)
        out_p.append(big_p)
        out_n.append(big_n)
    pts, nrm = np.vstack(out_p), np.vstack(out_n)
    keep = np.add.reduce(np.square(pts - q), axis=1) <= radius * radius
    pts, nrm = pts[keep], nrm[keep]
    cell = np.floor((pts - q) / (THINNING_SPACINGS * h)).astype(np.int64) + (1 << 20)
    key = (cell[:, 0] << 42) | (cell[:, 1] << 21) | cell[:, 2]
    order = key.argsort(kind='stable')  # np.unique's return_index (its stable sort), without its wrapper
    key = key[order]
    first = np.ones(key.shape[0], dtype=bool)
    first[1:] = key[1:] != key[:-1]
    first = order[first]
    return pts[first], nrm[first]


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of float (..., 3) vectors: its products and differences in its order, without its overhead."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2, b0, b1, b2 = a[..., 0], a[..., 1], a[..., 2], b[..., 0], b[..., 1], b[..., 2]
    np.multiply(a1, b2, out=out[..., 0])
    out[..., 0] -= a2 * b1
    np.multiply(a2, b0, out=out[..., 1])
    out[..., 1] -= a0 * b2
    np.multiply(a0, b1, out=out[..., 2])
    out[..., 2] -= a1 * b0
    return out


def _lattice_points(weights: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """``(T, P, 3)`` ``np.einsum('pc,tcd->tpd', weights, corners)``: the same products summed in its order, faster."""
    out = weights[None, :, 0, None] * corners[:, None, 0, :]
    out += weights[None, :, 1, None] * corners[:, None, 1, :]
    out += weights[None, :, 2, None] * corners[:, None, 2, :]
    return out


def _plane_grid(q: np.ndarray, corners: np.ndarray, face_normals: np.ndarray, h: float, radius: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Points of a square grid of spacing h in each (large) triangle's plane, around q, inside the triangle."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    e1 = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
    e2 = cross3(face_normals, e1)
    centre = q - np.einsum('td,td->t', q - a, face_normals)[:, None] * face_normals
    m = int(np.ceil(radius / h))
    steps = h * np.arange(-m, m + 1)
    u, v = (g.reshape(-1) for g in np.meshgrid(steps, steps))
    pts = centre[:, None, :] + u[None, :, None] * e1[:, None, :] + v[None, :, None] * e2[:, None, :]
    ab, ac = b - a, c - a
    rel = pts - a[:, None, :]
    d00, d01, d11 = (np.sum(x * y, axis=1)[:, None] for x, y in ((ab, ab), (ab, ac), (ac, ac)))
    d20, d21 = np.einsum('tgd,td->tg', rel, ab), np.einsum('tgd,td->tg', rel, ac)
    den = d00 * d11 - d01 * d01
    bv = (d11 * d20 - d01 * d21) / den
    bw = (d00 * d21 - d01 * d20) / den
    t, g = np.nonzero((bv >= -1e-12) & (bw >= -1e-12) & (bv + bw <= 1.0 + 1e-12))
    return pts[t, g], face_normals[t]


def hull_centre_3d(points) -> np.ndarray:
    """Centre of the convex hull of 3-D points: its volume centroid, else its area centroid, else the mean.

    The hull has volume when the points are not coplanar (for 4 points a tetrahedron, whose
    volume centroid is the mean of its vertices); coplanar points give the area centroid of their
    hull polygon (:func:`~grasp_ik_ros.core.geometry.hull_centre` in the plane); collinear ones the mean.
    The hull's faces are found by testing every triple of points against all points (``O(n^4)``:
    under a millisecond up to 16 points, about 0.1 s for the largest contact sets of 64 points).

    Args:
        points: ``(m, 3)``, m >= 1.

    Returns:
        ``(3,)``.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    mean = p.mean(axis=0)
    if p.shape[0] <= 2:
        return mean
    _, sv, vt = np.linalg.svd(p - mean, full_matrices=False)
    if sv[0] <= 0.0 or sv[1] <= FLAT_RTOL * sv[0]:
        return mean
    if sv.shape[0] < 3 or sv[2] <= FLAT_RTOL * sv[0]:
        plane = (p - mean) @ vt[:2].T
        return mean + hull_centre(plane) @ vt[:2]
    if p.shape[0] == 4:
        return mean
    return _hull_volume_centroid(p, mean, FLAT_RTOL * sv[0])


def _hull_volume_centroid(p: np.ndarray, inner: np.ndarray, tol: float) -> np.ndarray:
    """Volume centroid of the convex hull of ``p`` (not coplanar); ``inner`` a point inside it.

    A face is a triple of points with all points on one side of its plane. A plane holding exactly
    those 3 points is one triangle; one holding more (coplanar points) is the 2-D hull of its points.
    The hull is cut into tetrahedra from ``inner``.
    """
    i, j, k = _triples(p.shape[0])
    normal = np.cross(p[j] - p[i], p[k] - p[i])
    length = np.linalg.norm(normal, axis=1)
    ok = length > tol * tol
    i, j, k, normal = i[ok], j[ok], k[ok], normal[ok] / length[ok, None]
    side = normal @ p.T - np.einsum('fd,fd->f', normal, p[i])[:, None]
    outward = np.all(side <= tol, axis=1)
    inward = np.all(side >= -tol, axis=1) & ~outward
    normal[inward], side[inward] = -normal[inward], -side[inward]
    face = outward | inward
    on_plane = np.count_nonzero(np.abs(side) <= tol, axis=1)
    triangles = [p[np.stack([i, j, k], axis=1)[face & (on_plane == 3)]]]
    planes: list[tuple[np.ndarray, float]] = []
    for f in np.nonzero(face & (on_plane > 3))[0]:
        n_f, offset = normal[f], float(normal[f] @ p[i[f]])
        if any(abs(offset - o) <= tol and n_f @ m > 1.0 - 1e-9 for m, o in planes):
            continue
        planes.append((n_f, offset))
        on = p[np.abs(side[f]) <= tol]
        centre = on.mean(axis=0)
        basis = np.linalg.svd(on - centre, full_matrices=False)[2][:2]
        polygon = convex_hull((on - centre) @ basis.T) @ basis + centre
        fan = np.arange(1, polygon.shape[0] - 1)
        triangles.append(np.stack([np.broadcast_to(polygon[0], (fan.shape[0], 3)), polygon[fan], polygon[fan + 1]],
                                  axis=1))
    corners = np.concatenate(triangles) - inner
    volume = np.abs(np.einsum('td,td->t', corners[:, 0], np.cross(corners[:, 1], corners[:, 2]))) / 6.0
    return inner + (volume[:, None] * corners.sum(axis=1)).sum(axis=0) / (4.0 * volume.sum())


def _triples(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    grid = np.array(np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing='ij')).reshape(3, -1)
    keep = (grid[0] < grid[1]) & (grid[1] < grid[2])
    return grid[0][keep], grid[1][keep], grid[2][keep]


#: A hull centre closer than this (m) to the base frame's z axis has no horizontal direction from the base.
MIN_RADIAL = 1e-9


def egocentric_frame(h) -> np.ndarray | None:
    """``(3, 3)`` rows: the horizontal unit ``r`` from the base's z axis to ``h``, ``l = z x r``, ``z``; or None.

    The frame in which a grasp is seen from the robot: its radial direction (towards the object),
    left of it seen from above, and up (the base frame's z). None when ``h`` is on the z axis.
    """
    h = np.asarray(h, dtype=float)
    radial = np.array([h[0], h[1], 0.0])
    length = float(np.linalg.norm(radial))
    if length <= MIN_RADIAL:
        return None
    radial /= length
    up = np.array([0.0, 0.0, 1.0])
    return np.stack([radial, np.cross(up, radial), up])


def shape_descriptors(shape: Shape) -> np.ndarray:
    """``(5,)`` ``(elongation, flatness, fill, axis_up, edges)`` of a closed mesh: second moments, sharp edges.

    With ``l_1 >= l_2 >= l_3`` the eigenvalues of the solid's covariance about its centroid (a
    uniform solid) and ``e_1, e_2, e_3`` its principal axes: ``elongation = sqrt(l_2 / l_1)`` and
    ``flatness = sqrt(l_3 / l_1)`` (1 and 1 for a sphere, small for a rod); ``fill`` the
    volume over that of the box spanned by the mesh's extents along the principal axes (1 for a
    box, pi / 4 for a cylinder, pi / 6 for an ellipsoid); ``axis_up = |e_1 . z|``, 1 for an object
    whose longest axis is vertical, 0 when it lies; ``edges`` (:func:`sharp_edges`) the length of its
    sharp edges over the square root of its area. All are unit-free and do not change with the
    object's position or its turn about the vertical.
    """
    v = shape.vertices
    o = shape.centroid
    corners = v[shape.faces] - o
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    vol = np.einsum('ij,ij->i', a, cross3(b, c)) / 6.0  # signed tetrahedra from the centroid
    s = a + b + c
    # the second moment of a tetrahedron (0, a, b, c): vol / 20 (a a' + b b' + c c' + s s')
    moment = sum(np.einsum('i,ij,ik->jk', vol, x, x) for x in (a, b, c, s)) / 20.0
    volume = float(vol.sum())
    w, vec = np.linalg.eigh(moment / volume)
    w, vec = np.maximum(w[::-1], 0.0), vec[:, ::-1]
    extents = np.ptp((v[np.unique(shape.faces)] - o) @ vec, axis=0)
    top = max(float(w[0]), 1e-300)
    return np.array([math.sqrt(w[1] / top), math.sqrt(w[2] / top), volume / max(float(np.prod(extents)), 1e-300),
                     abs(float(vec[2, 0])), sharp_edges(shape)])



#: Faces meeting at more than this angle (rad) make a sharp edge (:func:`sharp_edges`): a box's 90 degrees, a 5-7-sided
#: prism's 50-75, not a 24-segment cylinder's 15 between its side's facets.
SHARP_EDGE_ANGLE = math.radians(40.0)


def sharp_edges(shape: Shape) -> float:
    """The length of a closed mesh's sharp edges over the square root of its area (unit-free).

    An edge is sharp where its two faces' normals differ by more than :data:`SHARP_EDGE_ANGLE`.
    0 for a smooth mesh (a sphere's, a capsule's), about 2 for a cylinder (its rims), 5 for a box, 6-7
    for a prism of 5-7 sides: the form descriptor that tells a many-sided prism from a cylinder, whose
    second moments and fill are alike. Edges with one face (an open mesh) or more than two are left out.

    Measured (the shipped examples; held-out seeds 1-4, 7, 11, on which it was chosen): the 3 examples
    nearest the query in form name its object's class in 540 of the gripper's 540 queries (517 without:
    prisms taken for cylinders or capsules) and in 144 of the four-finger hand's 144 (139); imitate's
    posture match 457 -> 459 and 108 -> 109, assignment 531 -> 533 and 134 -> 133. Fresh seeds 8-10, 12,
    13: the gripper's (450 queries) assignment 447 -> 449, posture 393 -> 394; the hand's (120) 117 -> 118
    and 94 = 94.
    """
    v, f = shape.vertices, shape.faces
    cross = cross3(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    double_area = np.linalg.norm(cross, axis=1)
    total = float(double_area.sum())
    if not len(f) or total <= 0.0:
        return 0.0
    normals = cross / np.maximum(double_area, 1e-300)[:, None]
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    faces = np.tile(np.arange(len(f)), 3)
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    edges, faces = edges[order], faces[order]
    same = np.all(edges[1:] == edges[:-1], axis=1)
    pair = same.copy()
    pair[1:] &= ~same[:-1]  # the first of a run of equal edges...
    pair[:-1] &= ~same[1:]  # ...that is exactly two long
    i = np.nonzero(pair)[0]
    cos = np.einsum('ij,ij->i', normals[faces[i]], normals[faces[i + 1]])
    length = np.linalg.norm(v[edges[i, 0]] - v[edges[i, 1]], axis=1)
    return float(length[cos < math.cos(SHARP_EDGE_ANGLE)].sum() / math.sqrt(0.5 * total))
