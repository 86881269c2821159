"""Planar polygon utilities for object contours.

A *contour* is a closed simple polygon given as a ``(k, 2)`` array of vertices in
counter-clockwise (CCW) order, without repeating the first vertex at the end (the convention
of :class:`~grasp_ik_ros.core.contacts.ContactSet`). Edge ``j`` joins vertex ``j`` to vertex
``j + 1`` (mod k). For a CCW contour the outward normal of an edge with direction
``e = (e_x, e_y)`` is ``(e_y, -e_x) / |e|`` (the right-hand side of the direction of travel).

Arc length ``s`` is measured along the contour from vertex 0 in the CCW direction and is taken
modulo the perimeter ``P``, so any real ``s`` names a point.

Every function is vectorized over its query points (rays, segments) and uses numpy only.
:class:`ContourGeometry` caches the per-edge data of one contour; the module-level functions
build one per call, so hold a :class:`ContourGeometry` when querying the same contour often.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from grasp_ik_ros.core.contacts import polygon_centroid, polygon_signed_area
from grasp_ik_ros.errors import InvalidParameterError

__all__ = [
    'ContourGeometry',
    'Projection',
    'arclength_of_point',
    'as_contour',
    'closest_point',
    'convex_hull',
    'cumulative_arclength',
    'distance_to_contour',
    'hull_centre',
    'is_ccw',
    'is_convex',
    'orient_ccw',
    'outward_normal',
    'perimeter',
    'point_at_arclength',
    'point_in_polygon',
    'polygon_centroid',
    'polygon_signed_area',
    'ray_cast',
    'rotation',
    'segment_contour_distance',
    'segment_intersects_polygon',
    'transform_points',
    'vertex_normals',
]

#: Relative tolerance used to decide that a triangle or hull has no area.
DEGENERATE_AREA_RTOL = 1e-9
#: Parametric slack (fraction of an edge) accepted when a ray hits an edge end exactly.
EDGE_PARAM_TOL = 1e-12
_TINY = float(np.finfo(float).tiny)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def as_contour(contour) -> np.ndarray:
    """Validate a contour and return it as a float ``(k, 2)`` array.

    Args:
        contour: ``(k, 2)`` vertices, k >= 3, finite; a repeated closing vertex is dropped.

    Returns:
        The contour as a C-contiguous float array (orientation unchanged).

    Raises:
        InvalidParameterError: when the shape is wrong, values are not finite or k < 3.
    """
    try:
        arr = np.asarray(contour, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f'contour must be a (k, 2) array of numbers: {exc}') from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidParameterError(f'contour must have shape (k, 2), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError('contour has NaN or infinite coordinates')
    if arr.shape[0] >= 2 and np.array_equal(arr[0], arr[-1]):
        arr = arr[:-1]
    if arr.shape[0] < 3:
        raise InvalidParameterError(f'contour has {arr.shape[0]} vertices: a polygon needs at least 3')
    return np.ascontiguousarray(arr)


def is_ccw(contour) -> bool:
    """True when the contour is counter-clockwise (positive signed area)."""
    return polygon_signed_area(np.asarray(contour, dtype=float)) > 0.0


def orient_ccw(contour) -> np.ndarray:
    """The contour, reversed if needed so that it is counter-clockwise."""
    arr = as_contour(contour)
    return arr if polygon_signed_area(arr) > 0.0 else np.ascontiguousarray(arr[::-1])


def is_convex(contour, tol: float = 1e-12) -> bool:
    """True when no vertex turns clockwise by more than ``tol`` (cross product of unit edges).

    Args:
        contour: ``(k, 2)`` CCW contour.
        tol: tolerance on the normalized turn (collinear vertices count as convex).
    """
    arr = as_contour(contour)
    e = np.roll(arr, -1, axis=0) - arr
    lengths = np.linalg.norm(e, axis=1)
    u = e / np.where(lengths > 0.0, lengths, 1.0)[:, None]
    turn = _cross(u, np.roll(u, -1, axis=0))
    return bool(np.all(turn >= -tol))


def rotation(theta: float) -> np.ndarray:
    """The 2x2 rotation matrix of angle ``theta`` (rad)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def transform_points(points, pose) -> np.ndarray:
    """Apply the planar pose ``(x, y, theta)`` to points given in the local frame.

    Args:
        points: ``(..., 2)`` local coordinates.
        pose: ``(x, y, theta)``: world = R(theta) @ local + (x, y).

    Returns:
        ``(..., 2)`` world coordinates.
    """
    x, y, theta = (float(v) for v in pose)
    return np.asarray(points, dtype=float) @ rotation(theta).T + np.array([x, y])


class Projection(NamedTuple):
    """The nearest point of a contour to each query point.

    Attributes:
        points: ``(m, 2)`` nearest points on the contour.
        edge: ``(m,)`` index of the edge holding the nearest point.
        t: ``(m,)`` position on that edge, 0 at its first vertex, 1 at the next.
        distance: ``(m,)`` distance from the query point to the contour.
        arclength: ``(m,)`` arc length of the nearest point, in ``[0, P)``.
    """

    points: np.ndarray
    edge: np.ndarray
    t: np.ndarray
    distance: np.ndarray
    arclength: np.ndarray


class ContourGeometry:
    """Per-edge data of one contour, cached for repeated queries.

    Attributes:
        vertices: ``(k, 2)`` the contour.
        edges: ``(k, 2)`` edge vectors, ``vertices[j + 1] - vertices[j]``.
        lengths: ``(k,)`` edge lengths.
        lengths_sq: ``(k,)`` squared edge lengths.
        cumulative: ``(k + 1,)`` arc length at each vertex, ``cumulative[0] = 0``,
            ``cumulative[k] = perimeter``.
        perimeter: total length.
        edge_normals: ``(k, 2)`` outward unit normals of the edges (for a CCW contour).
    """

    __slots__ = ('vertices', 'edges', 'lengths', 'lengths_sq', 'cumulative', 'perimeter',
                 'vertices_c', 'edges_c', '_edges_conj', '_safe_lengths', '_inv_lengths_sq',
                 '_edge_normals', '_last_index')

    def __init__(self, contour, validate: bool = True) -> None:
        """Precompute edge data.

        Args:
            contour: ``(k, 2)`` CCW contour.
            validate: check shape and values (skip only for arrays already validated).
        """
        v = as_contour(contour) if validate else np.ascontiguousarray(contour, dtype=float)
        vc = v.view(np.complex128)[:, 0]
        ec = np.empty_like(vc)
        np.subtract(vc[1:], vc[:-1], out=ec[:-1])
        ec[-1] = vc[0] - vc[-1]
        self.vertices = v
        self.vertices_c = vc
        self.edges_c = ec
        self.edges = ec.view(np.float64).reshape(-1, 2)
        self._edges_conj = ec.conj()
        self.lengths = np.abs(ec)
        self.lengths_sq = self.lengths * self.lengths
        cumulative = np.empty(v.shape[0] + 1)
        cumulative[0] = 0.0
        np.cumsum(self.lengths, out=cumulative[1:])
        self.cumulative = cumulative
        self.perimeter = float(cumulative[-1])
        self._last_index = v.shape[0] - 1
        if not self.perimeter > 0.0:
            raise InvalidParameterError('contour has zero perimeter: all vertices coincide')
        if self.lengths_sq.min() >= _TINY:
            self._safe_lengths = self.lengths
            self._inv_lengths_sq = 1.0 / self.lengths_sq
        else:
            positive = self.lengths_sq >= _TINY
            self._safe_lengths = np.where(self.lengths > 0.0, self.lengths, 1.0)
            self._inv_lengths_sq = np.where(positive, 1.0 / np.where(positive, self.lengths_sq, 1.0), 0.0)
        self._edge_normals = None

    @property
    def edge_normals(self) -> np.ndarray:
        """``(k, 2)`` outward unit normals of the edges (for a CCW contour)."""
        if self._edge_normals is None:
            n = (-1j * self.edges_c) / self._safe_lengths
            self._edge_normals = n.view(np.float64).reshape(-1, 2)
        return self._edge_normals

    def point_complex(self, s) -> np.ndarray:
        """Points at arc lengths ``s`` (a 1-D or n-D array, wrapped modulo the perimeter) as ``x + iy``."""
        s = np.mod(s, self.perimeter)
        idx = np.searchsorted(self.cumulative, s, side='right')
        idx -= 1
        np.minimum(idx, self._last_index, out=idx)
        t = (s - self.cumulative[idx]) / self._safe_lengths[idx]
        return self.vertices_c[idx] + t * self.edges_c[idx]

    def point_at(self, s) -> np.ndarray:
        """Points at arc lengths ``s`` (any shape, wrapped modulo the perimeter) -> ``(..., 2)``."""
        s = np.asarray(s, dtype=float)
        z = self.point_complex(s.reshape(-1))
        return z.view(np.float64).reshape(s.shape + (2,))

    def project(self, points) -> Projection:
        """Nearest contour point of each of ``points`` (``(m, 2)`` or ``(2,)``); see :class:`Projection`."""
        p = np.ascontiguousarray(points, dtype=float).reshape(-1, 2)
        w = p.view(np.complex128) - self.vertices_c
        t = (w * self._edges_conj).real * self._inv_lengths_sq
        np.maximum(t, 0.0, out=t)
        np.minimum(t, 1.0, out=t)
        w -= t * self.edges_c
        d = np.abs(w)
        j = d.argmin(axis=1)
        flat = j + np.arange(0, d.size, d.shape[1])
        tj = t.ravel()[flat]
        nearest = self.vertices_c[j] + tj * self.edges_c[j]
        s = self.cumulative[j] + tj * self.lengths[j]
        s[s >= self.perimeter] -= self.perimeter
        return Projection(nearest.view(np.float64).reshape(-1, 2), j, tj, d.ravel()[flat], s)

    def normal_at(self, points, vertex_tol: float = 1e-9) -> np.ndarray:
        """Outward unit normals at the contour points nearest to ``points`` -> ``(m, 2)``.

        On an edge the normal is the edge's; within ``vertex_tol`` (fraction of the edge) of a
        vertex it is the normalized mean of the two adjacent edge normals.
        """
        proj = self.project(points)
        k = self.lengths.shape[0]
        edge_normals = self.edge_normals
        n = edge_normals[proj.edge].copy()
        at_start = proj.t <= vertex_tol
        at_end = proj.t >= 1.0 - vertex_tol
        if np.any(at_start):
            n[at_start] += edge_normals[(proj.edge[at_start] - 1) % k]
        if np.any(at_end):
            n[at_end] += edge_normals[(proj.edge[at_end] + 1) % k]
        norm = np.linalg.norm(n, axis=1)
        bad = norm < 1e-12
        if np.any(bad):
            n[bad] = edge_normals[proj.edge[bad]]
            norm[bad] = 1.0
        return n / norm[:, None]

    def ray_cast(self, origins, directions, t_min: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """First intersection of rays with the contour.

        Args:
            origins: ``(m, 2)`` ray origins.
            directions: ``(m, 2)`` non-zero directions (normalized here).
            t_min: hits closer than this distance along the ray are ignored.

        Returns:
            ``(distance (m,), edge (m,))``: the metric distance to the first hit (``inf`` when
            the ray misses) and the index of the edge hit (-1 when it misses). An edge parallel to
            a ray is never hit by it (grazing contact along an edge is not reported).
        """
        o = np.asarray(origins, dtype=float).reshape(-1, 2)
        d = np.asarray(directions, dtype=float).reshape(-1, 2)
        o, d = np.broadcast_arrays(o, d)
        norm = np.linalg.norm(d, axis=1)
        if np.any(norm <= 0.0) or not np.all(np.isfinite(norm)):
            raise InvalidParameterError('ray directions must be finite and non-zero')
        d = d / norm[:, None]
        denom = _cross(d[:, None, :], self.edges[None, :, :])
        w = self.vertices[None, :, :] - o[:, None, :]
        ok = np.abs(denom) > 1e-15
        safe = np.where(ok, denom, 1.0)
        t = _cross(w, self.edges[None, :, :]) / safe
        u = _cross(w, d[:, None, :]) / safe
        hit = ok & (t >= t_min) & (u >= -EDGE_PARAM_TOL) & (u <= 1.0 + EDGE_PARAM_TOL)
        t = np.where(hit, t, np.inf)
        j = np.argmin(t, axis=1)
        dist = t[np.arange(t.shape[0]), j]
        return dist, np.where(np.isfinite(dist), j, -1)

    def contains(self, points) -> np.ndarray:
        """Even-odd point-in-polygon test -> ``(m,)`` bool (points on the boundary: either)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        x0, y0 = self.vertices[:, 0], self.vertices[:, 1]
        x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
        px, py = p[:, 0:1], p[:, 1:2]
        straddle = (y0 > py) != (y1 > py)
        dy = np.where(y1 != y0, y1 - y0, 1.0)
        x_cross = x0 + (py - y0) * (x1 - x0) / dy
        return (np.count_nonzero(straddle & (px < x_cross), axis=1) % 2) == 1

    def segment_distance(self, a, b) -> np.ndarray:
        """Distance between each segment ``a[i] -> b[i]`` and the contour boundary -> ``(m,)``.

        Zero when the segment crosses or touches an edge.
        """
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        a, b = np.broadcast_arrays(a, b)
        v, e = self.vertices, self.edges
        seg = b - a
        dist = np.minimum(_point_edge_distance(a, v, e, self._inv_lengths_sq),
                          _point_edge_distance(b, v, e, self._inv_lengths_sq))
        seg_len_sq = np.einsum('ij,ij->i', seg, seg)
        safe_seg = np.where(seg_len_sq > 0.0, seg_len_sq, 1.0)
        w = v[None, :, :] - a[:, None, :]
        tv = np.clip(np.einsum('mkj,mj->mk', w, seg) / safe_seg[:, None], 0.0, 1.0)
        diff = w - tv[..., None] * seg[:, None, :]
        dist = np.minimum(dist, np.sqrt(np.einsum('mkj,mkj->mk', diff, diff)))
        o1 = _cross(seg[:, None, :], w)
        o2 = np.roll(o1, -1, axis=1)
        o3 = _cross(e[None, :, :], a[:, None, :] - v[None, :, :])
        o4 = _cross(e[None, :, :], b[:, None, :] - v[None, :, :])
        proper = (o1 * o2 < 0.0) & (o3 * o4 < 0.0)
        dist = np.where(proper, 0.0, dist)
        return dist.min(axis=1)


def _point_edge_distance(p: np.ndarray, v: np.ndarray, e: np.ndarray, inv_len_sq: np.ndarray) -> np.ndarray:
    w = p[:, None, :] - v[None, :, :]
    t = np.clip(np.einsum('mkj,kj->mk', w, e) * inv_len_sq, 0.0, 1.0)
    diff = w - t[..., None] * e[None, :, :]
    return np.sqrt(np.einsum('mkj,mkj->mk', diff, diff))


def _squeeze(value: np.ndarray, single: bool):
    return value[0] if single else value


def _is_single(points) -> bool:
    return np.ndim(points) == 1


def perimeter(contour) -> float:
    """Total edge length of the closed contour."""
    return ContourGeometry(contour).perimeter


def cumulative_arclength(contour) -> np.ndarray:
    """``(k + 1,)`` arc length at each vertex (0 at vertex 0; the last entry is the perimeter)."""
    return ContourGeometry(contour).cumulative


def point_at_arclength(contour, s) -> np.ndarray:
    """Points at arc lengths ``s`` along the contour (wrapped modulo the perimeter).

    Args:
        contour: ``(k, 2)`` CCW contour.
        s: scalar or array of arc lengths (m).

    Returns:
        ``s.shape + (2,)`` points.
    """
    return ContourGeometry(contour).point_at(s)


def closest_point(contour, points) -> Projection:
    """Project points onto the contour (the nearest edge point); see :class:`Projection`."""
    return ContourGeometry(contour).project(points)


def arclength_of_point(contour, points):
    """Arc length of the contour point nearest to each point.

    Args:
        contour: ``(k, 2)`` CCW contour.
        points: ``(2,)`` or ``(m, 2)``.

    Returns:
        A float for one point, else ``(m,)``, in ``[0, perimeter)``.
    """
    s = ContourGeometry(contour).project(points).arclength
    return float(s[0]) if _is_single(points) else s


def distance_to_contour(contour, points):
    """Distance from each point to the contour boundary (a float for one point)."""
    d = ContourGeometry(contour).project(points).distance
    return float(d[0]) if _is_single(points) else d


def outward_normal(contour, points) -> np.ndarray:
    """Outward unit normal at the contour point nearest to each point (``(2,)`` or ``(m, 2)``).

    At a vertex the normal is the normalized mean of the two adjacent edge normals.
    """
    return _squeeze(ContourGeometry(contour).normal_at(points), _is_single(points))


def vertex_normals(contour) -> np.ndarray:
    """``(k, 2)`` outward unit normals at the vertices (mean of the adjacent edge normals)."""
    geo = ContourGeometry(contour)
    n = geo.edge_normals + np.roll(geo.edge_normals, 1, axis=0)
    norm = np.linalg.norm(n, axis=1)
    return np.where(norm[:, None] > 1e-12, n / np.where(norm > 1e-12, norm, 1.0)[:, None], geo.edge_normals)


def ray_cast(contour, origin, direction, t_min: float = 0.0, return_edge: bool = False):
    """Distance along each ray to its first hit with the contour.

    Args:
        contour: ``(k, 2)`` contour.
        origin: ``(2,)`` or ``(m, 2)`` ray origins.
        direction: ``(2,)`` or ``(m, 2)`` non-zero directions (broadcast against the origins).
        t_min: hits closer than this along the ray are ignored (e.g. a small positive value to
            leave a point that is on the contour).
        return_edge: also return the index of the edge hit (-1 for a miss).

    Returns:
        The metric distance (``inf`` when the ray misses): a float when both ``origin`` and
        ``direction`` are single vectors, else ``(m,)``; with ``return_edge`` a pair.
    """
    single = _is_single(origin) and _is_single(direction)
    dist, edge = ContourGeometry(contour).ray_cast(origin, direction, t_min)
    if single:
        return (float(dist[0]), int(edge[0])) if return_edge else float(dist[0])
    return (dist, edge) if return_edge else dist


def point_in_polygon(contour, points):
    """Even-odd test: is each point inside the polygon (a bool for one point, else ``(m,)``)."""
    inside = ContourGeometry(contour).contains(points)
    return bool(inside[0]) if _is_single(points) else inside


def segment_contour_distance(a, b, contour):
    """Distance between segment(s) ``a -> b`` and the contour boundary (0 when they cross)."""
    d = ContourGeometry(contour).segment_distance(a, b)
    return float(d[0]) if (_is_single(a) and _is_single(b)) else d


def segment_intersects_polygon(a, b, contour, exclude_end_eps: float = 0.0, tol: float = 1e-9):
    """Does the segment ``a -> b`` touch the closed polygon region (boundary or interior)?

    Used for collision checks: a finger body (base ``a`` to tip ``b``) may touch the object only
    at its tip, so pass ``exclude_end_eps > 0`` to ignore the last ``exclude_end_eps`` metres of
    the segment before ``b``; a part that must not touch the object at all passes ``0``.

    Args:
        a: ``(2,)`` or ``(m, 2)`` segment starts.
        b: ``(2,)`` or ``(m, 2)`` segment ends.
        contour: ``(k, 2)`` contour.
        exclude_end_eps: length (m) cut off the ``b`` end before testing; a segment no longer
            than this is reported as not intersecting.
        tol: a segment within this distance (m) of the boundary counts as touching it.

    Returns:
        A bool for one segment, else ``(m,)`` bool.
    """
    if exclude_end_eps < 0.0 or tol < 0.0:
        raise InvalidParameterError('exclude_end_eps and tol must be >= 0')
    single = _is_single(a) and _is_single(b)
    geo = ContourGeometry(contour)
    pa = np.asarray(a, dtype=float).reshape(-1, 2)
    pb = np.asarray(b, dtype=float).reshape(-1, 2)
    pa, pb = np.broadcast_arrays(pa, pb)
    seg = pb - pa
    length = np.linalg.norm(seg, axis=1)
    keep = length > exclude_end_eps
    if exclude_end_eps > 0.0:
        scale = np.where(keep, (length - exclude_end_eps) / np.where(length > 0.0, length, 1.0), 0.0)
        pb = pa + scale[:, None] * seg
    touches = (geo.segment_distance(pa, pb) <= tol) | geo.contains(pa)
    result = touches & keep if exclude_end_eps > 0.0 else touches
    return bool(result[0]) if single else result


def convex_hull(points) -> np.ndarray:
    """Convex hull of 2-D points (Andrew's monotone chain), CCW, collinear points dropped.

    Args:
        points: ``(m, 2)``.

    Returns:
        ``(h, 2)`` hull vertices; fewer than 3 rows when the points are collinear or fewer than 3.
    """
    p = np.unique(np.asarray(points, dtype=float).reshape(-1, 2), axis=0)
    if p.shape[0] <= 2:
        return p
    pts = [tuple(row) for row in p]

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def chain(ordered) -> list:
        hull: list = []
        for point in ordered:
            while len(hull) >= 2 and cross(hull[-2], hull[-1], point) <= 0.0:
                hull.pop()
            hull.append(point)
        return hull[:-1]

    return np.array(chain(pts) + chain(reversed(pts)), dtype=float)


def hull_centre(points) -> np.ndarray:
    """Centre of the convex hull of points: the area centroid of the hull polygon.

    For 3 points this is the triangle's centroid (the mean of its vertices). When the hull has
    no area (1 or 2 points, collinear points) it is the mean of the points.

    Args:
        points: ``(m, 2)``, m >= 1.

    Returns:
        ``(2,)``.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    mean = p.sum(axis=0) / p.shape[0]
    if p.shape[0] <= 3:
        return mean
    extent = float(np.max(np.ptp(p, axis=0)))
    if extent <= 0.0:
        return mean
    hull = convex_hull(p)
    if hull.shape[0] < 3 or abs(polygon_signed_area(hull)) <= DEGENERATE_AREA_RTOL * extent * extent:
        return mean
    return polygon_centroid(hull)
