"""Feasibility tests beside the closed form: the friction pre-check and collisions with the contour.

* **Friction pre-check** -- a necessary condition, checked before an assignment is scanned:
  some abduction must let every pair of fingers sit in their friction cones
  (:func:`friction_pairs` once per hand, :func:`friction_possible` per assignment).
* **Collisions** -- a finger body (its base to just before its tip) or the palm plate through
  the object's contour (:func:`collisions`, batched; :func:`pose_collides`, one hand pose).

The polygon tests are this robot's own and not :mod:`grasp_ik_ros.core.geometry`'s, which
answers a different question: ``segment_intersects_polygon`` is distance based (a segment
within ``tol`` of the boundary touches it) and ``ContourGeometry.contains`` computes its edge
crossings in another order, so both can decide grazing cases the other way. Here a segment
hits the polygon when it crosses or touches an edge exactly (orientation tests) or starts
inside it, with the edges prepared once per contact set (:class:`PolygonEdges`) since the
scans test thousands of hand poses against one contour.
"""

from __future__ import annotations

import math

import numpy as np

from grasp_ik_ros.robots.scara.short_axis import any_last, sum_last

#: Slack (m) of the bounding-box tests that skip the exact ones: far above rounding, far below any geometry.
BOX_PAD = 1e-9


class PolygonEdges:
    """A closed polygon with its edges precomputed (for repeated collision tests).

    Attributes:
        e0: (k, 2) edge start points (the contour's vertices).
        e1: (k, 2) edge end points.
        e: (k, 2) edge vectors.
        xa: (1, k) start x.
        ya: (1, k) start y.
        xb: (1, k) end x.
        yb: (1, k) end y.
        dx: (1, k) x change per unit of y along each edge (inf or NaN for horizontal edges).
        lo: (k, 2) lower corner of each edge's bounding box, less :data:`BOX_PAD`.
        hi: (k, 2) upper corner, plus :data:`BOX_PAD`.
        box: ``(x_lo, y_lo, x_hi, y_hi)`` of the whole polygon, padded the same way (plain floats).
        cols: the columns the batched tests gather from, each (k,): ``e0x, e0y, e1x, e1y, ex, ey``
            (of ``e0``, ``e1``, ``e``), ``lox, loy, hix, hiy`` (of ``lo``, ``hi``), and ``slope``:
            ``dx`` with 0 for the horizontal edges (which no horizontal ray crosses, so their
            value never counts; without the NaN the test needs no floating-point error state).
        matrix: (11, k) the columns as rows (``cols`` are its rows).
        packed: None, or the compiled evaluation's ``(cols (11, k), box)`` (set by it).
    """

    __slots__ = ('e0', 'e1', 'e', 'xa', 'ya', 'xb', 'yb', 'dx', 'lo', 'hi', 'box', 'cols', 'matrix', 'packed')

    def __init__(self, contour: np.ndarray):
        """Precompute the edges of a (k, 2) contour."""
        self.e0 = np.asarray(contour, dtype=float)
        self.e1 = np.concatenate((self.e0[1:], self.e0[:1]))  # np.roll(e0, -1, axis=0)
        self.e = self.e1 - self.e0
        self.xa, self.ya = self.e0[None, :, 0], self.e0[None, :, 1]
        self.xb, self.yb = self.e1[None, :, 0], self.e1[None, :, 1]
        with np.errstate(divide='ignore', invalid='ignore'):
            self.dx = (self.xb - self.xa) / (self.yb - self.ya)
        self.lo = np.minimum(self.e0, self.e1) - BOX_PAD
        self.hi = np.maximum(self.e0, self.e1) + BOX_PAD
        x_lo, y_lo = self.lo.min(axis=0).tolist()
        x_hi, y_hi = self.hi.max(axis=0).tolist()
        self.box = (x_lo, y_lo, x_hi, y_hi)
        # the columns as the rows of one (11, k) array (each row a contiguous 1-D array)
        mat = np.empty((11, len(self.e0)))
        mat[0:2] = self.e0.T
        mat[2:4] = self.e1.T
        mat[4:6] = self.e.T
        mat[6:8] = self.lo.T
        mat[8:10] = self.hi.T
        mat[10] = np.where(np.isfinite(self.dx[0]), self.dx[0], 0.0)
        self.cols = tuple(mat)
        self.matrix = mat
        self.packed = None  # the compiled scan's copy of cols and box (robots/scara/compiled.py), made there


def _pair_hits(p0x, p0y, p1x, p1y, e0x, e0y, e1x, e1y, ex, ey):
    """The orientation test of aligned segment / edge pairs: (M,) coordinate columns -> (M,) True where they touch."""
    dx, dy = p1x - p0x, p1y - p0y
    w0x = e0x - p0x
    w0y = e0y - p0y
    w1x = e1x - p0x
    w1y = e1y - p0y
    o1 = dx * w0y - dy * w0x
    o2 = dx * w1y - dy * w1x
    v1x = p1x - e0x
    v1y = p1y - e0y
    o3 = -(ex * w0y - ey * w0x)
    o4 = ex * v1y - ey * v1x
    return (o1 * o2 <= 0) & (o3 * o4 <= 0) & ((o1 != 0) | (o2 != 0))


def segments_hit_polygon(p0: np.ndarray, p1: np.ndarray, poly: PolygonEdges) -> np.ndarray:
    """True where segment p0-p1 crosses or touches an edge of the polygon, or starts inside it.

    Only the segment / edge pairs whose bounding boxes overlap (within :data:`BOX_PAD`) get the
    orientation test, and only the start points inside the polygon's box the crossing-number
    test: pairs farther apart cannot cross, points outside the box are outside. (Two segments
    collinear to within rounding but apart are the one case where the all-pairs orientation test
    could, by rounding, say they touch; here they do not.) The coordinates are handled as
    columns (gathers of 1-D arrays cost a fraction of 2-D ones).

    Args:
        p0: (K, 2) start points.
        p1: (K, 2) end points.
        poly: the polygon.

    Returns:
        (K,) bool.
    """
    ax, ay, bx, by = p0[:, 0], p0[:, 1], p1[:, 0], p1[:, 1]
    lox, hix = np.minimum(ax, bx), np.maximum(ax, bx)
    loy, hiy = np.minimum(ay, by), np.maximum(ay, by)
    x_lo, y_lo, x_hi, y_hi = poly.box
    hit = np.zeros(len(p0), dtype=bool)
    near = np.nonzero((lox <= x_hi) & (hix >= x_lo) & (loy <= y_hi) & (hiy >= y_lo))[0]
    if not len(near):
        return hit
    e0x, e0y, e1x, e1y, ex, ey, elox, eloy, ehix, ehiy, _slope = poly.cols
    cand = ((lox[near][:, None] <= ehix) & (hix[near][:, None] >= elox)
            & (loy[near][:, None] <= ehiy) & (hiy[near][:, None] >= eloy))
    si, ei = np.nonzero(cand)
    if len(si):
        seg = near[si]
        crossed = _pair_hits(ax[seg], ay[seg], bx[seg], by[seg], e0x[ei], e0y[ei], e1x[ei], e1y[ei], ex[ei], ey[ei])
        hit[seg[crossed]] = True
    x, y = ax[near], ay[near]
    test = near[(x >= x_lo) & (x <= x_hi) & (y >= y_lo) & (y <= y_hi) & ~hit[near]]
    if len(test):
        hit[test] = points_in_polygon(p0[test], poly)
    return hit


def points_in_polygon(p: np.ndarray, poly: PolygonEdges) -> np.ndarray:
    """Crossing-number point-in-polygon test, (K, 2) points -> (K,) bool."""
    x, y = p[:, 0:1], p[:, 1:2]
    cond = (poly.ya > y) != (poly.yb > y)  # the edge spans the point's height (never a horizontal one)
    xint = poly.xa + (y - poly.ya) * poly.cols[10]
    return (np.count_nonzero(cond & (x < xint), axis=1) & 1) == 1


def collisions(palm_half_width: float, bases, tips, dirs, palm, poly: PolygonEdges, eps: float = 1e-6):
    """(K,) True where a finger body (base to ``eps`` before the tip) or the palm plate hits the object.

    Args:
        palm_half_width: half the palm plate's length along palm y (m).
        bases: (K, n, 2) finger base points, base frame.
        tips: (K, n, 2) fingertips.
        dirs: (K, n, 2) unit closing directions.
        palm: (K, 3) palm poses (x, y, phi).
        poly: the object's contour.
        eps: length of the finger's end allowed to touch the object (a shorter finger has no body).
    """
    kk, n = bases.shape[:2]
    ends = tips - eps * dirs
    p0 = bases.reshape(-1, 2)
    p1 = ends.reshape(-1, 2)
    length = sum_last((tips - bases) * dirs).reshape(-1)
    w = palm_half_width
    c, s = np.cos(palm[:, 2]), np.sin(palm[:, 2])
    a0 = palm[:, :2] + np.stack([w * s, -w * c], axis=-1)
    a1 = palm[:, :2] + np.stack([-w * s, w * c], axis=-1)
    # one test for the finger bodies and the palm plates together
    hit = segments_hit_polygon(np.concatenate([p0, a0]), np.concatenate([p1, a1]), poly)
    fingers_hit = any_last((hit[: kk * n] & (length > eps)).reshape(kk, n))
    return fingers_hit | hit[kk * n:]


def pose_collides(palm_half_width: float, poly: PolygonEdges, th: float, t_x: float, t_y: float, slides,
                  dxs, dys, bxs, bys) -> bool:
    """:func:`collisions` of one hand pose given in plain floats.

    Args:
        palm_half_width: half the palm plate's length (m).
        poly: the object's contour.
        th: palm angle.
        t_x: palm x, base frame.
        t_y: palm y, base frame.
        slides: (n,) finger slides.
        dxs: (n,) closing directions' x in the palm frame.
        dys: (n,) closing directions' y in the palm frame.
        bxs: (n,) finger bases' x in the palm frame.
        bys: (n,) finger bases' y in the palm frame.
    """
    return poses_collide(palm_half_width, poly, [(th, t_x, t_y, slides, dxs, dys, bxs, bys)])[0]


def poses_collide(palm_half_width: float, poly: PolygonEdges, poses, eps: float = 1e-6) -> list[bool]:
    """:func:`pose_collides` of several poses in one test (the same answers, one pose or many).

    Args:
        palm_half_width: half the palm plate's length (m).
        poly: the object's contour.
        poses: ``(th, t_x, t_y, slides, dxs, dys, bxs, bys)`` per pose (see :func:`pose_collides`).
        eps: as in :func:`collisions`.

    Returns:
        One bool per pose.
    """
    ths = np.array([pose[0] for pose in poses], dtype=float)
    palm_c, palm_s = np.cos(ths).tolist(), np.sin(ths).tolist()  # as collisions computes them
    w = palm_half_width
    x_lo, y_lo, x_hi, y_hi = poly.box
    segs, owners = [], []
    for k, (th, t_x, t_y, slides, dxs, dys, bxs, bys) in enumerate(poses):
        ct, st = math.cos(th), math.sin(th)
        c, s = palm_c[k], palm_s[k]
        mine = [(t_x + w * s, t_y - w * c, t_x - w * s, t_y + w * c)]
        for bx, by, dx, dy, sl in zip(bxs, bys, dxs, dys, slides):
            bwx, bwy = ct * bx - st * by + t_x, st * bx + ct * by + t_y
            dwx, dwy = ct * dx - st * dy, st * dx + ct * dy
            tip_x, tip_y = bwx + sl * dwx, bwy + sl * dwy
            if (tip_x - bwx) * dwx + (tip_y - bwy) * dwy > eps:  # a finger shorter than eps has no body
                mine.append((bwx, bwy, tip_x - eps * dwx, tip_y - eps * dwy))
        for sg in mine:  # a segment off the polygon's box hits nothing
            if min(sg[0], sg[2]) <= x_hi and max(sg[0], sg[2]) >= x_lo and min(sg[1], sg[3]) <= y_hi \
                    and max(sg[1], sg[3]) >= y_lo:
                segs.append(sg)
                owners.append(k)
    out = [False] * len(poses)
    if segs:
        arr = np.array(segs)
        for k in np.asarray(owners)[segments_hit_polygon(arr[:, :2], arr[:, 2:], poly)].tolist():
            out[k] = True
    return out


def friction_pairs(angle0: np.ndarray, gain: np.ndarray, a_lo: float, a_hi: float, parallel_abductions,
                   friction: float, samples: int = 257) -> list[tuple[int, int, np.ndarray, float]]:
    """Per finger pair, its closing-angle difference over a fine abduction grid and the slack allowed.

    Args:
        angle0: (n,) closing-direction angles at abduction 0 (palm frame).
        gain: (n,) d(angle)/d(abduction) of each finger.
        a_lo: lowest abduction.
        a_hi: highest abduction.
        parallel_abductions: abductions where every finger line is parallel (added to the grid).
        friction: Coulomb friction coefficient.
        samples: uniform grid points over the abduction range.

    Returns:
        ``(i, j, closing-angle differences (G,), tolerance)`` for every pair i < j.
    """
    fa = np.unique(np.concatenate([np.linspace(a_lo, a_hi, samples),
                                   np.asarray(parallel_abductions, dtype=float)]))
    step = (a_hi - a_lo) / (samples - 1)
    beta = 2.0 * math.atan(friction)
    pairs = []
    n = len(angle0)
    for i in range(n):
        for j in range(i + 1, n):
            dg = float(gain[i] - gain[j])
            pairs.append((i, j, (angle0[i] - angle0[j]) + dg * fa, beta + abs(dg) * step + 1e-9))
    return pairs


def friction_possible(pairs, normals_x: np.ndarray, normals_y: np.ndarray) -> np.ndarray:
    """Necessary condition: some abduction lets every pair of fingers sit in its friction cones.

    Finger i's closing direction makes angle ``angle0_i + gain_i * a + theta`` in the world;
    it must lie within atan(mu) of the inward normal's angle for one palm angle theta, so
    each pair of fingers needs its closing-angle difference within 2 atan(mu) of its
    inward-normal difference. Checked on a fine abduction grid with slack for the gaps;
    an assignment failing it has no solution and is not scanned.

    Args:
        pairs: :func:`friction_pairs` of the hand.
        normals_x: (P, n) outward contact normals' x, in finger order, per assignment.
        normals_y: (P, n) their y.

    Returns:
        (P,) False where the assignment cannot meet the friction cones.
    """
    nu = np.arctan2(-normals_y, -normals_x)  # (P,n) inward normal angles
    ok = None
    for i, j, closing, tol in pairs:
        dev = np.abs(((nu[:, i] - nu[:, j])[:, None] - closing[None, :] + np.pi) % (2 * np.pi) - np.pi)
        ok = dev <= tol if ok is None else ok & (dev <= tol)
    return ok.any(axis=1)
