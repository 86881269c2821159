"""Partial inverse kinematics for the IK tree, and grasp feasibility.

The tree (paper Sec. IV-B1) asks, for a finger assignment and the joint values fixed so far
(a prefix of the joint hierarchy), which values of the next joint are valid: one value, a
finite set, or ranges. :class:`PartialIK` is that interface; :class:`PlanarHandIK` answers it
in closed form for the robots of :mod:`grasp_ik_ros.robot`.

How :class:`PlanarHandIK` works. For a fixed abduction ``a`` finger i moves on a line of the
palm frame (base ``b_i``, direction ``d_i``, normal ``m_i``). A palm pose ``(theta, t)`` puts
contact ``p_i`` on line i when ``(R(theta) m_i) . (p_i - t) = m_i . b_i``. With three fingers
the three equations in ``t`` are consistent only when a 3x3 determinant vanishes; since
rotations keep cross products, it is ``A(a) cos(theta) + B(a) sin(theta) + C(a)``: zero, one
(tangent) or two palm angles. ``t`` then follows by least squares, each slide from
``d_i . (R^T (p_i - t) - b_i)``, and the arm from planar two-link IK (elbow up and down).
Fingers beyond the third add equality constraints (their residual must vanish). When all
finger lines are parallel (abduction 0 for the reference hand), ``A = B = C = 0``: the contacts
fix the palm angle (up to two) and the hand can slide along the fingers, a one-parameter
family.

So the solution set of an assignment is a finite union of *branches*, each a curve
``q(lambda)`` over a parameter (``lambda = a`` on the spread branches, the slide offset on the
parallel family) times the two elbow postures. A branch's valid parameter set is found by a
scan at a fine internal resolution (independent of the tree's resolution), refined by
bisection at every change of feasibility, plus a local search for narrow feasible windows
between scan points where the continuous constraint margin peaks near zero. Fixing a joint
value restricts each branch to the parameters that give it (root finding); the valid values of
the next joint are then the image of what remains: an interval per piece of a continuous
parameter set (a range), or the values at isolated parameters (a finite set or a single
value). Every value returned is attained by a full solution that respects the joint limits,
finger strokes, friction cones and, when the contour is known, no collision of the finger
bodies or the palm plate with the object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from grasp_ik_ros.contacts import ContactSet
from grasp_ik_ros.errors import InvalidContactsError, InvalidParameterError
from grasp_ik_ros.robot import RobotModel, wrap_angle

#: Default Coulomb friction coefficient at the contacts.
DEFAULT_FRICTION = 0.5
#: Largest distance (m) of a contact from its finger line accepted in a solution.
RESIDUAL_TOL = 1e-10


# ---------------------------------------------------------------------------- domains
@dataclass(frozen=True)
class JointDomain:
    """The valid values of one joint given the joints fixed before it.

    Attributes:
        joint: joint name.
        values: isolated valid values (sorted, distinct).
        intervals: (k, 2) valid ranges of positive length (sorted, disjoint).
    """

    joint: str
    values: np.ndarray
    intervals: np.ndarray

    @property
    def kind(self) -> str:
        """``'empty'``, ``'single'`` (one value), ``'finite'`` (a set) or ``'range'``."""
        if len(self.intervals):
            return 'range'
        if len(self.values) == 0:
            return 'empty'
        return 'single' if len(self.values) == 1 else 'finite'

    @property
    def empty(self) -> bool:
        """True when no value is valid."""
        return self.kind == 'empty'

    def discretize(self, resolution: int) -> np.ndarray:
        """Valid values for the tree: the isolated values plus the ranges discretized.

        ``resolution`` values are spread over the ranges in proportion to their lengths, each
        range getting at least its two end points (which are valid). Every returned value has
        a completion.
        """
        if resolution < 2:
            raise InvalidParameterError(f'resolution must be >= 2, got {resolution}')
        parts = [self.values]
        if len(self.intervals):
            lengths = self.intervals[:, 1] - self.intervals[:, 0]
            total = float(lengths.sum())
            for (lo, hi), ln in zip(self.intervals, lengths):
                k = max(2, int(round(resolution * ln / total)))
                parts.append(np.linspace(lo, hi, k))
        out = np.unique(np.concatenate(parts))
        return out

    def contains(self, value: float, tol: float = 1e-9) -> bool:
        """True when ``value`` is one of the valid values or inside a range."""
        if len(self.values) and np.min(np.abs(self.values - value)) <= tol:
            return True
        return bool(np.any((self.intervals[:, 0] - tol <= value) & (value <= self.intervals[:, 1] + tol)))


def _merge_domain(joint: str, values: list[float], intervals: list[tuple[float, float]],
                  tol: float = 1e-10) -> JointDomain:
    ivs = sorted((lo, hi) for lo, hi in intervals if hi - lo > tol)
    merged: list[list[float]] = []
    for lo, hi in ivs:
        if merged and lo <= merged[-1][1] + tol:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    singles = [lo for lo, hi in intervals if hi - lo <= tol] + list(values)
    vals = np.unique(np.round(np.asarray(singles, dtype=float), 12)) if singles else np.zeros(0)
    # drop isolated values lying inside a range
    if len(vals) and merged:
        arr = np.asarray(merged)
        inside = np.any((vals[:, None] >= arr[None, :, 0] - tol) & (vals[:, None] <= arr[None, :, 1] + tol), axis=1)
        vals = vals[~inside]
    return JointDomain(joint, vals, np.asarray(merged, dtype=float).reshape(-1, 2))


# ---------------------------------------------------------------------------- interfaces
class AssignmentIK(Protocol):
    """Partial IK for one finger assignment (what the tree calls)."""

    robot: RobotModel
    assignment: tuple[int, ...]
    calls: int

    def domain(self, prefix) -> JointDomain:
        """Valid values of ``robot.hierarchy[len(prefix)]`` given the prefix's values."""

    def solution(self, prefix) -> np.ndarray:
        """The joint vector (``robot.joint_names`` order) for a complete hierarchy prefix."""


class PartialIK(Protocol):
    """A robot's partial inverse kinematics; another robot plugs in by implementing this."""

    robot: RobotModel

    def for_assignment(self, contacts: ContactSet, assignment) -> AssignmentIK:
        """Prepare the partial IK of one finger-to-contact assignment."""


# ---------------------------------------------------------------------------- geometry helpers
def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def segments_hit_polygon(p0: np.ndarray, p1: np.ndarray, contour: np.ndarray) -> np.ndarray:
    """True where segment p0-p1 crosses an edge of the polygon or starts inside it.

    Args:
        p0: (K, 2) start points.
        p1: (K, 2) end points.
        contour: (k, 2) closed polygon.

    Returns:
        (K,) bool.
    """
    e0 = contour
    e1 = np.roll(contour, -1, axis=0)
    d = p1 - p0  # (K,2)
    e = e1 - e0  # (k,2)
    # orientation tests
    w0 = e0[None, :, :] - p0[:, None, :]
    w1 = e1[None, :, :] - p0[:, None, :]
    o1 = _cross(d[:, None, :], w0)
    o2 = _cross(d[:, None, :], w1)
    v0 = p0[:, None, :] - e0[None, :, :]
    v1 = p1[:, None, :] - e0[None, :, :]
    o3 = _cross(e[None, :, :], v0)
    o4 = _cross(e[None, :, :], v1)
    hit = np.any((o1 * o2 <= 0) & (o3 * o4 <= 0) & ((o1 != 0) | (o2 != 0)), axis=1)
    return hit | points_in_polygon(p0, contour)


def points_in_polygon(p: np.ndarray, contour: np.ndarray) -> np.ndarray:
    """Crossing-number point-in-polygon test, (K, 2) points -> (K,) bool."""
    x, y = p[:, 0:1], p[:, 1:2]
    xa, ya = contour[None, :, 0], contour[None, :, 1]
    xb, yb = np.roll(contour[:, 0], -1)[None, :], np.roll(contour[:, 1], -1)[None, :]
    cond = (ya > y) != (yb > y)
    with np.errstate(divide='ignore', invalid='ignore'):
        xint = xa + (y - ya) * (xb - xa) / (yb - ya)
    return (np.sum(cond & (x < xint), axis=1) % 2) == 1


def violations(robot: RobotModel, q, contacts: ContactSet, assignment, friction: float = DEFAULT_FRICTION,
               tol: float = 1e-6, check_collisions: bool = True) -> list[str]:
    """Independent check of a grasp by forward kinematics; empty list means valid.

    Checks: every fingertip within ``tol`` of its assigned contact, joint limits (1e-9),
    friction cones, and (when the contour is known) no finger body or palm plate through the
    object.
    """
    q = np.asarray(q, dtype=float)
    out: list[str] = []
    if q.shape != (len(robot.joints),) or not np.all(np.isfinite(q)):
        return [f'joint vector must be {len(robot.joints)} finite values, got {q.tolist()}']
    k = robot.fk(q)
    assignment = tuple(int(i) for i in assignment)
    pts = contacts.points[list(assignment)]
    nrm = contacts.normals[list(assignment)]
    err = np.linalg.norm(k.tips - pts, axis=1)
    for i, f in enumerate(robot.fingers):
        if err[i] > tol:
            out.append(f'{f.name} tip is {err[i]:.3g} m from contact {assignment[i]}')
    for j, v in zip(robot.joints, q):
        if v < j.lower - 1e-9 or v > j.upper + 1e-9:
            out.append(f'{j.name} = {v:.6g} outside [{j.lower:g}, {j.upper:g}]')
    cos_mu = 1.0 / math.sqrt(1.0 + friction * friction)
    dots = np.sum(k.directions * -nrm, axis=1)
    for i, f in enumerate(robot.fingers):
        if dots[i] < cos_mu - 1e-9:
            ang = math.degrees(math.acos(max(-1.0, min(1.0, dots[i]))))
            out.append(f'{f.name} closes {ang:.1f} deg off the inward normal (cone half-angle '
                       f'{math.degrees(math.atan(friction)):.1f} deg)')
    if check_collisions and contacts.contour is not None:
        hits = _collisions(robot, k.bases[None], k.tips[None], k.directions[None], k.palm[None], contacts.contour)
        if hits[0]:
            out.append('a finger or the palm passes through the object')
    return out


def _collisions(robot, bases, tips, dirs, palm, contour, eps: float = 1e-6):
    """(K,) True where a finger body (base to just before the tip) or the palm hits the object."""
    kk, n = bases.shape[:2]
    ends = tips - eps * dirs
    # a finger of zero length is just its tip: no body to collide
    p0 = bases.reshape(-1, 2)
    p1 = ends.reshape(-1, 2)
    length = np.sum((tips - bases) * dirs, axis=-1).reshape(-1)
    hit = segments_hit_polygon(p0, p1, contour) & (length > eps)
    fingers_hit = hit.reshape(kk, n).any(axis=1)
    w = robot.palm_half_width
    c, s = np.cos(palm[:, 2]), np.sin(palm[:, 2])
    a0 = palm[:, :2] + np.stack([w * s, -w * c], axis=-1)
    a1 = palm[:, :2] + np.stack([-w * s, w * c], axis=-1)
    palm_hit = segments_hit_polygon(a0, a1, contour)
    return fingers_hit | palm_hit


# ---------------------------------------------------------------------------- the closed form
@dataclass
class _Eval:
    """Evaluation of a branch family at parameters lam (K,); last axis = branch."""

    q: np.ndarray  # (K, B, m)
    margin: np.ndarray  # (K, B) continuous constraint margin (>= 0 feasible), -inf if undefined
    ok: np.ndarray  # (K, B) fully feasible (incl. collisions and equality residuals)


@dataclass
class _Family:
    """A set of branches sharing one parameter: spread (lambda = abduction) or parallel (slide)."""

    name: str
    lo: float
    hi: float
    n_branches: int
    evaluate: callable  # lam (K,) -> _Eval
    param_joint: int | None  # index in q equal to lambda, or None
    equality: bool = False  # feasible set is isolated points (extra fingers)
    residual: callable | None = None  # lam -> (K, B) signed residual for equality families
    intervals: list = field(default_factory=list)  # per branch: list of (lo, hi)
    points: list = field(default_factory=list)  # per branch: list of lam


class PlanarHandIK:
    """Closed-form partial IK of a planar 3R arm with prismatic fingers and one abduction joint.

    Args:
        robot: the robot model.
        friction: Coulomb friction coefficient (friction cone half-angle atan(mu)).
        check_collisions: reject finger bodies or the palm passing through a known contour.
        scan_points: internal scan resolution of a branch parameter (independent of the tree's R).
        parallel_tol: how far (m) contacts may be from exactly fitting the parallel-finger family.
    """

    def __init__(self, robot: RobotModel, friction: float = DEFAULT_FRICTION, check_collisions: bool = True,
                 scan_points: int = 97, parallel_tol: float = 1e-7):
        """Validate the parameters and precompute the hand's parallel configurations."""
        if isinstance(friction, bool) or not isinstance(friction, (int, float)) or not math.isfinite(friction) \
                or friction < 0:
            raise InvalidParameterError(f'friction coefficient must be a finite number >= 0, got {friction!r}')
        if int(scan_points) < 8:
            raise InvalidParameterError(f'scan_points must be >= 8, got {scan_points}')
        if robot.n_fingers < 3:
            raise InvalidParameterError('PlanarHandIK needs at least 3 fingers')
        self.robot = robot
        self.friction = float(friction)
        self.cos_mu = 1.0 / math.sqrt(1.0 + self.friction ** 2)
        self.check_collisions = bool(check_collisions)
        self.scan_points = int(scan_points)
        self.parallel_tol = float(parallel_tol)
        ja = robot.joints[robot.index(robot.abduction_joint)]
        self.a_lo, self.a_hi = ja.lower, ja.upper
        self.parallel_abductions = self._parallel_abductions()
        self.scan_grid = self._grid()

    def _parallel_abductions(self) -> list[float]:
        fs = self.robot.fingers
        ref = fs[0]
        cands: set[float] | None = None
        for f in fs[1:]:
            dg = f.abduction_gain - ref.abduction_gain
            if abs(dg) < 1e-12:
                if abs(math.sin(f.angle0 - ref.angle0)) > 1e-12:
                    return []
                continue
            vals = set()
            for kk in range(-4, 5):
                a = (ref.angle0 - f.angle0 + kk * math.pi) / dg
                if self.a_lo - 1e-12 <= a <= self.a_hi + 1e-12:
                    vals.add(round(min(max(a, self.a_lo), self.a_hi), 12))
            cands = vals if cands is None else {c for c in cands if any(abs(c - v) < 1e-9 for v in vals)}
        return sorted(cands or [])

    def _grid(self) -> np.ndarray:
        """Scan grid of the abduction: uniform, graded towards the parallel configurations."""
        g = [np.linspace(self.a_lo, self.a_hi, self.scan_points)]
        for a0 in self.parallel_abductions:
            steps = np.geomspace(1e-6, 0.03, 16)
            g.append(a0 + steps)
            g.append(a0 - steps)
        grid = np.unique(np.concatenate(g))
        return grid[(grid >= self.a_lo) & (grid <= self.a_hi)]

    def for_contacts(self, contacts: ContactSet) -> ContactIK:
        """Prepare the partial IK of every assignment of one contact set."""
        contacts.require_count(self.robot.n_fingers)
        return ContactIK(self, contacts)

    def for_assignment(self, contacts: ContactSet, assignment) -> PlanarAssignmentIK:
        """Prepare the partial IK of one assignment (``assignment[i]`` = contact of finger i)."""
        return self.for_contacts(contacts).assignment(assignment)


class ContactIK:
    """Partial IK of one contact set for all its assignments.

    The first scan (the branch parameter over its whole range) is batched over all the
    assignments the caller asks about at once, since deciding which assignments are
    kinematically feasible at all needs it for each of them.
    """

    def __init__(self, ik: PlanarHandIK, contacts: ContactSet):
        """Store the contact set; nothing is computed until asked."""
        self.ik = ik
        self.robot = ik.robot
        self.contacts = contacts
        self.contour = contacts.contour if ik.check_collisions else None
        self.evaluations = 0
        self._aik: dict[tuple[int, ...], PlanarAssignmentIK] = {}
        r = self.robot
        self._slide_lo = r.lower[4:]
        self._slide_hi = r.upper[4:]
        self._arm_lo = r.lower[:3]
        self._arm_hi = r.upper[:3]
        fs = r.fingers
        self._angle0 = np.array([f.angle0 for f in fs])
        self._gain = np.array([f.abduction_gain for f in fs])
        self._pivx = np.array([f.pivot[0] for f in fs])
        self._pivy = np.array([f.pivot[1] for f in fs])
        self._offx = np.array([f.offset[0] for f in fs])
        self._offy = np.array([f.offset[1] for f in fs])
        self._has_offset = bool(np.any(self._offx != 0) or np.any(self._offy != 0))
        self._perms: list[tuple[int, ...]] = []
        self._pindex: dict[tuple[int, ...], int] = {}
        self._CX = np.zeros((0, r.n_fingers))
        self._CY = self._NX = self._NY = self._CX

    def assignment(self, assignment) -> PlanarAssignmentIK:
        """The partial IK of one assignment (``assignment[i]`` = contact held by finger i)."""
        assignment = tuple(int(i) for i in assignment)
        if sorted(assignment) != list(range(self.contacts.n)):
            raise InvalidContactsError(f'assignment {assignment} must be a permutation of 0..{self.contacts.n - 1}')
        if assignment not in self._aik:
            self._register([assignment])
        return self._aik[assignment]

    def assignments(self, assignments) -> list[PlanarAssignmentIK]:
        """The partial IKs of several assignments, their first scans batched in one evaluation."""
        assignments = [tuple(int(i) for i in a) for a in assignments]
        for a in assignments:
            if sorted(a) != list(range(self.contacts.n)):
                raise InvalidContactsError(f'assignment {a} must be a permutation of 0..{self.contacts.n - 1}')
        new = [a for a in dict.fromkeys(assignments) if a not in self._aik]
        if new:
            self._register(new)
        return [self._aik[a] for a in assignments]

    def _register(self, new):
        base = len(self._perms)
        for a in new:
            self._pindex[a] = len(self._perms)
            self._perms.append(a)
        idx = np.array(new)
        pts, nrm = self.contacts.points, self.contacts.normals
        self._CX = np.vstack([self._CX, pts[idx, 0]])
        self._CY = np.vstack([self._CY, pts[idx, 1]])
        self._NX = np.vstack([self._NX, nrm[idx, 0]])
        self._NY = np.vstack([self._NY, nrm[idx, 1]])
        aiks = [PlanarAssignmentIK(self, a, base + i) for i, a in enumerate(new)]
        for a, aik in zip(new, aiks):
            self._aik[a] = aik
        cone_ok = self._friction_possible(np.array([x.pidx for x in aiks]))
        for aik, possible in zip(aiks, cone_ok):
            if not possible:
                aik.pruned = True
                aik.spread.intervals = [[] for _ in range(4)]
                aik.spread.points = [[] for _ in range(4)]
        self._scan_spread([x for x, possible in zip(aiks, cone_ok) if possible])

    def _friction_possible(self, rows: np.ndarray, samples: int = 257) -> np.ndarray:
        """Necessary condition: some abduction lets every pair of fingers sit in its friction cones.

        Finger i's closing direction makes angle ``angle0_i + gain_i * a + theta`` in the world;
        it must lie within atan(mu) of the inward normal's angle for one palm angle theta, so
        each pair of fingers needs its closing-angle difference within 2 atan(mu) of its
        inward-normal difference. Checked on a fine abduction grid with slack for the gaps;
        an assignment failing it has no solution and is not scanned.
        """
        n = self.robot.n_fingers
        nu = np.arctan2(-self._NY[rows], -self._NX[rows])  # (P,n) inward normal angles
        a = np.unique(np.concatenate([np.linspace(self.ik.a_lo, self.ik.a_hi, samples),
                                      np.asarray(self.ik.parallel_abductions, dtype=float)]))
        step = (self.ik.a_hi - self.ik.a_lo) / (samples - 1)
        beta = 2.0 * math.atan(self.ik.friction)
        ok = np.ones((len(rows), len(a)), dtype=bool)
        for i in range(n):
            for j in range(i + 1, n):
                dg = self._gain[i] - self._gain[j]
                ang = (nu[:, i] - nu[:, j])[:, None] - (self._angle0[i] - self._angle0[j]) - dg * a[None, :]
                dev = np.abs((ang + np.pi) % (2 * np.pi) - np.pi)
                ok &= dev <= beta + abs(dg) * step + 1e-9
        return ok.any(axis=1)

    # ------------------------------------------------------------------ evaluation (rows = (assignment, lambda))
    def _lines(self, a):
        """Finger lines at abduction values a (K,): base and direction components, each (K, n)."""
        a = np.asarray(a, dtype=float).reshape(-1, 1)
        ang = self._angle0 + self._gain * a
        dx, dy = np.cos(ang), np.sin(ang)
        if self._has_offset:
            rot = self._gain * a
            cr, sr = np.cos(rot), np.sin(rot)
            bx = self._pivx + cr * self._offx - sr * self._offy
            by = self._pivy + sr * self._offx + cr * self._offy
        else:
            bx = np.broadcast_to(self._pivx, ang.shape)
            by = np.broadcast_to(self._pivy, ang.shape)
        return bx, by, dx, dy

    def _finish(self, rows, a, lines, theta, tx, ty, exist_margin, extra_ok):
        """From palm poses (K, R) to joint vectors, margins and feasibility of (K, R*2) branches."""
        self.evaluations += 1
        r = self.robot
        bx, by, dx, dy = (v[:, None, :] for v in lines)
        kk, nr = theta.shape
        ct, st = np.cos(theta), np.sin(theta)
        ct3, st3 = ct[..., None], st[..., None]
        cx, cy = self._CX[rows][:, None, :], self._CY[rows][:, None, :]
        relx = cx - tx[..., None]
        rely = cy - ty[..., None]
        lx = ct3 * relx + st3 * rely
        ly = ct3 * rely - st3 * relx
        slides = (lx - bx) * dx + (ly - by) * dy  # (K,R,n)
        m_sl = np.minimum(slides - self._slide_lo, self._slide_hi - slides).min(axis=-1)
        dwx = ct3 * dx - st3 * dy
        dwy = st3 * dx + ct3 * dy
        m_fr = (-(dwx * self._NX[rows][:, None, :] + dwy * self._NY[rows][:, None, :])).min(axis=-1) \
            - self.ik.cos_mu
        hand = np.minimum(np.minimum(m_sl, m_fr), exist_margin)
        hand = np.where(np.isfinite(hand), hand, -np.inf)
        # arm: wrist point, two postures (index 0 elbow up: elbow < 0), only where the hand
        # is feasible or nearly so (elsewhere the hand's margin already says infeasible)
        flat = hand.reshape(-1)
        near = np.nonzero(flat > -0.05)[0]
        sh = np.full((kk * nr, 2), np.nan)
        el = np.full((kk * nr, 2), np.nan)
        wr = np.full((kk * nr, 2), np.nan)
        margin = np.repeat(flat[:, None], 2, axis=1)
        if len(near):
            l1, l2 = r.link_lengths
            cn, sn_, th = ct.reshape(-1)[near], st.reshape(-1)[near], theta.reshape(-1)[near]
            wx = tx.reshape(-1)[near] - r.palm_offset * cn
            wy = ty.reshape(-1)[near] - r.palm_offset * sn_
            ce = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
            m_reach = 1.0 - np.abs(ce)
            e = np.arccos(np.clip(ce, -1.0, 1.0))
            base_ang = np.arctan2(wy, wx)
            off = np.arctan2(l2 * np.sin(e), l1 + l2 * np.cos(e))
            two_pi = 2.0 * np.pi
            s_ = np.stack([base_ang + off, base_ang - off], axis=-1)
            s_ = (s_ + np.pi) % two_pi - np.pi
            e_ = np.stack([-e, e], axis=-1)
            w_ = (th[:, None] - s_ - e_ + np.pi) % two_pi - np.pi
            lo, hi = self._arm_lo, self._arm_hi
            m_arm = np.minimum(np.minimum(np.minimum(s_ - lo[0], hi[0] - s_), np.minimum(e_ - lo[1], hi[1] - e_)),
                               np.minimum(w_ - lo[2], hi[2] - w_))
            margin[near] = np.minimum(np.minimum(flat[near], m_reach)[:, None], m_arm)
            sh[near], el[near], wr[near] = s_, e_, w_
        margin = margin.reshape(kk, nr, 2)
        sh, el, wr = sh.reshape(kk, nr, 2), el.reshape(kk, nr, 2), wr.reshape(kk, nr, 2)
        ok = (margin >= -1e-12) & extra_ok[..., None]
        if self.contour is not None and ok.any():
            hand_ok = ok.any(axis=-1).reshape(-1)
            sel = np.nonzero(hand_ok)[0]
            ks = sel // nr
            cs, sn = ct.reshape(-1)[sel][:, None], st.reshape(-1)[sel][:, None]
            b_x, b_y = bx[ks, 0], by[ks, 0]
            d_x, d_y = dx[ks, 0], dy[ks, 0]
            t_x, t_y = tx.reshape(-1)[sel][:, None], ty.reshape(-1)[sel][:, None]
            bwx = cs * b_x - sn * b_y + t_x
            bwy = sn * b_x + cs * b_y + t_y
            dwx_ = cs * d_x - sn * d_y
            dwy_ = sn * d_x + cs * d_y
            sl = slides.reshape(-1, slides.shape[-1])[sel]
            bw = np.stack([bwx, bwy], axis=-1)
            dw = np.stack([dwx_, dwy_], axis=-1)
            tips = bw + sl[..., None] * dw
            palm = np.stack([t_x[:, 0], t_y[:, 0], theta.reshape(-1)[sel]], axis=-1)
            hit = _collisions(r, bw, tips, dw, palm, self.contour)
            free = np.ones(kk * nr, dtype=bool)
            free[sel] = ~hit
            ok &= free.reshape(kk, nr)[..., None]
        q = np.empty((kk, nr, 2, len(r.joints)))
        q[..., 0] = sh
        q[..., 1] = el
        q[..., 2] = wr
        q[..., 3] = np.asarray(a, dtype=float).reshape(-1, 1, 1)
        q[..., 4:] = slides[:, :, None, :]
        return _Eval(q.reshape(kk, nr * 2, -1), margin.reshape(kk, nr * 2), ok.reshape(kk, nr * 2))

    def _spread_core(self, a, rows):
        """Palm poses of the spread branches at abduction values a (K,) for assignment rows (K,)."""
        a = np.asarray(a, dtype=float).reshape(-1)
        lines = self._lines(a)
        bx, by, dx, dy = lines
        mx, my = -dy, dx
        kv = mx * bx + my * by  # (K,n)
        cx, cy = self._CX[rows], self._CY[rows]
        al = mx * cx + my * cy
        be = mx * cy - my * cx
        c0 = mx[:, 1] * my[:, 2] - my[:, 1] * mx[:, 2]
        c1 = mx[:, 2] * my[:, 0] - my[:, 2] * mx[:, 0]
        c2 = mx[:, 0] * my[:, 1] - my[:, 0] * mx[:, 1]
        A = c0 * al[:, 0] + c1 * al[:, 1] + c2 * al[:, 2]
        B = c0 * be[:, 0] + c1 * be[:, 1] + c2 * be[:, 2]
        C = -(c0 * kv[:, 0] + c1 * kv[:, 1] + c2 * kv[:, 2])
        rho = np.hypot(A, B)
        scale = np.maximum(np.maximum(np.abs(c0), np.abs(c1)), np.abs(c2))
        with np.errstate(divide='ignore', invalid='ignore'):
            ratio = -C / rho
            exist = (rho - np.abs(C)) / rho
        exist = np.where(scale > 1e-9, exist, -np.inf)
        phi0 = np.arctan2(B, A)
        dth = np.arccos(np.clip(ratio, -1.0, 1.0))
        theta = np.stack([phi0 + dth, phi0 - dth], axis=-1)  # (K,2)
        ct, st = np.cos(theta)[..., None], np.sin(theta)[..., None]
        mx3, my3 = mx[:, None, :], my[:, None, :]
        ux = ct * mx3 - st * my3  # (K,2,n)
        uy = st * mx3 + ct * my3
        rhs = ux * cx[:, None, :] + uy * cy[:, None, :] - kv[:, None, :]
        u3x, u3y, r3 = ux[..., :3], uy[..., :3], rhs[..., :3]
        sxx = (u3x * u3x).sum(-1)
        sxy = (u3x * u3y).sum(-1)
        syy = (u3y * u3y).sum(-1)
        bbx = (u3x * r3).sum(-1)
        bby = (u3y * r3).sum(-1)
        det = sxx * syy - sxy * sxy
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            tx = (syy * bbx - sxy * bby) / det
            ty = (sxx * bby - sxy * bbx) / det
            resid = ux * tx[..., None] + uy * ty[..., None] - rhs  # (K,2,n)
        good = np.isfinite(tx) & np.isfinite(ty)
        exist_m = np.where(good, exist[:, None], -np.inf)
        tx = np.where(good, tx, 0.0)
        ty = np.where(good, ty, 0.0)
        resid = np.where(np.isfinite(resid), resid, np.inf)
        return a, lines, theta, tx, ty, exist_m, resid

    def _spread_eval(self, lam, rows):
        a, lines, theta, tx, ty, exist_m, resid = self._spread_core(lam, rows)
        extra_ok = np.all(np.abs(resid) <= RESIDUAL_TOL, axis=-1) if resid.shape[-1] <= 3 else \
            np.all(np.abs(resid[..., :3]) <= RESIDUAL_TOL, axis=-1) & np.all(np.abs(resid[..., 3:]) <= 1e-9, axis=-1)
        return self._finish(rows, a, lines, theta, tx, ty, exist_m, extra_ok)

    def _spread_residual(self, lam, rows):
        _, _, _, _, _, exist_m, resid = self._spread_core(lam, rows)
        res = resid[..., 3]  # (K,2) the first extra finger's residual
        res = np.where(np.isfinite(exist_m) & (exist_m >= -1e-12), res, np.nan)
        return np.repeat(res, 2, axis=1)  # per (root, elbow) branch

    # ------------------------------------------------------------------ scanning
    def _scan_spread(self, aiks):
        """Scan the spread family of several assignments at once and store their valid sets."""
        if not aiks:
            return
        grid = self.ik.scan_grid
        g = len(grid)
        npa = len(aiks)
        pidx = np.repeat([a.pidx for a in aiks], g)
        lam = np.tile(grid, npa)
        ev = self._spread_eval(lam, pidx)
        ok = ev.ok.reshape(npa, g, -1)
        margin = ev.margin.reshape(npa, g, -1)
        nb = ok.shape[2]
        n = self.robot.n_fingers
        if n > 3:
            for aik in aiks:
                aik.spread.intervals = [[] for _ in range(nb)]
                aik.spread.points = [[] for _ in range(nb)]
                self._scan_equality(aik, grid)
            return
        # every change of feasibility between neighbouring grid points, as (ok, bad) brackets
        ch_i, ch_c, ch_b = np.nonzero(ok[:, 1:, :] != ok[:, :-1, :])
        left_ok = ok[ch_i, ch_c, ch_b]
        c_ok = np.where(left_ok, ch_c, ch_c + 1)
        c_bad = np.where(left_ok, ch_c + 1, ch_c)
        brackets = list(zip(ch_i.tolist(), ch_b.tolist(), grid[c_ok].tolist(), grid[c_bad].tolist(),
                            margin[ch_i, c_ok, ch_b].tolist(), margin[ch_i, c_bad, ch_b].tolist()))
        # narrow windows between grid points: infeasible neighbours, margin peaking close to zero
        mid_m = margin[:, 1:-1, :]
        # a local maximum of the margin is a candidate when the local slope could carry it
        # above zero within a grid step (a Lipschitz estimate with a safety factor of 2)
        with np.errstate(invalid='ignore'):
            slope = np.maximum(np.abs(mid_m - margin[:, :-2, :]), np.abs(margin[:, 2:, :] - mid_m))
            slope = np.where(np.isfinite(slope), slope, 0.0)
            cand = (~ok[:, 1:-1, :] & ~ok[:, :-2, :] & ~ok[:, 2:, :] & (mid_m >= margin[:, :-2, :])
                    & (mid_m >= margin[:, 2:, :]) & (mid_m + 2.0 * slope > 0) & np.isfinite(mid_m))
        pk_i, pk_c, pk_b = np.nonzero(cand)
        peaks = [(i, b, grid[c], grid[c + 2]) for i, c, b in zip(pk_i.tolist(), pk_c.tolist(), pk_b.tolist())]
        if peaks:
            brackets.extend(self._find_peaks(aiks, peaks))
        edges = self._refine(aiks, brackets)
        for i, aik in enumerate(aiks):
            fam = aik.spread
            fam.intervals = [[] for _ in range(nb)]
            fam.points = [[] for _ in range(nb)]
            for b in range(nb):
                col = ok[i, :, b]
                starts = [float(grid[0])] if col[0] else []
                ends = [float(grid[-1])] if col[-1] else []
                for ii, bb, e, kind in edges:
                    if ii == i and bb == b:
                        (starts if kind == 'start' else ends).append(e)
                starts.sort()
                ends.sort()
                for s_, e_ in zip(starts, ends):
                    if e_ - s_ > 1e-12:
                        fam.intervals[b].append((s_, e_))
                    else:
                        fam.points[b].append(s_)

    def _find_peaks(self, aiks, peaks, sub: int = 24):
        """Look for feasible points inside candidate windows; returns brackets around them.

        Two batched passes: a sub-grid over each window, then a finer one around the best
        point of the windows still without a feasible point.
        """
        out = []
        todo = [(i, b, lo, hi) for i, b, lo, hi in peaks]
        for _level in range(2):
            if not todo:
                break
            rows = np.repeat([aiks[p[0]].pidx for p in todo], sub)
            grids = [np.linspace(p[2], p[3], sub + 2)[1:-1] for p in todo]
            ev = self._spread_eval(np.concatenate(grids), rows)
            ok = ev.ok.reshape(len(todo), sub, -1)
            mar = ev.margin.reshape(len(todo), sub, -1)
            again = []
            for k, (i, b, lo, hi) in enumerate(todo):
                sl = grids[k]
                hits = np.nonzero(ok[k, :, b])[0]
                if len(hits) == 0:
                    m = mar[k, :, b]
                    if np.isfinite(m).any():
                        c = int(np.nanargmax(np.where(np.isfinite(m), m, -np.inf)))
                        step = sl[1] - sl[0]
                        again.append((i, b, sl[c] - step, sl[c] + step))
                    continue
                first, last = hits[0], hits[-1]
                left = sl[first - 1] if first > 0 else lo
                right = sl[last + 1] if last < sub - 1 else hi
                ml = mar[k, first - 1, b] if first > 0 else -np.inf
                mr = mar[k, last + 1, b] if last < sub - 1 else -np.inf
                out.append((i, b, sl[first], left, mar[k, first, b], ml))
                out.append((i, b, sl[last], right, mar[k, last, b], mr))
            todo = again
        return out

    def _refine(self, aiks, brackets, iters: int = 4, xtol: float = 1e-9):
        """Refine (ok, bad) brackets: regula falsi (Illinois) on the margin, bisection otherwise.

        The ok end always stays feasible, so every edge returned is a valid value.
        """
        if not brackets:
            return []
        arr = np.array([(x[0], x[1], x[2], x[3], x[4], x[5]) for x in brackets], dtype=float)
        ia = arr[:, 0].astype(int)
        b = arr[:, 1].astype(int)
        good, bad, mg, mb = arr[:, 2].copy(), arr[:, 3].copy(), arr[:, 4].copy(), arr[:, 5].copy()
        kind = np.where(good < bad, 'end', 'start')
        rows = np.array([aiks[i].pidx for i in ia])
        side = np.zeros(len(b), dtype=int)
        ar = np.arange(len(b))
        for _ in range(iters):
            width = np.abs(bad - good)
            active = (width > xtol) & (mg > 1e-9)
            if not active.any():
                break
            smooth = np.isfinite(mg) & np.isfinite(mb) & (mg >= 0) & (mb < 0)
            with np.errstate(divide='ignore', invalid='ignore'):
                x = good + mg * (bad - good) / (mg - mb)
            frac = np.where(smooth, (x - good) / (bad - good), 0.5)
            frac = np.clip(np.where(np.isfinite(frac), frac, 0.5), 0.02, 0.98)
            mid = good + frac * (bad - good)
            sel = np.nonzero(active)[0]
            ev = self._spread_eval(mid[sel], rows[sel])
            okm = ev.ok[np.arange(len(sel)), b[sel]]
            mm = ev.margin[np.arange(len(sel)), b[sel]]
            for s_, o, m_ in zip(sel, okm, mm):
                if o:
                    good[s_], mg[s_] = mid[s_], max(m_, 0.0)
                    if side[s_] == 1:
                        mb[s_] *= 0.5
                    side[s_] = 1
                else:
                    bad[s_] = mid[s_]
                    mb[s_] = m_ if m_ < 0 else np.nan
                    if side[s_] == -1:
                        mg[s_] *= 0.5
                    side[s_] = -1
        del ar
        return [(int(i), int(bb), float(g), str(k)) for i, bb, g, k in zip(ia, b, good, kind)]

    def _scan_equality(self, aik, grid):
        """Hands with more than three fingers: isolated abductions where the extra residuals vanish."""
        fam = aik.spread
        rows = np.full(len(grid), aik.pidx)
        res = self._spread_residual(grid, rows)
        nb = res.shape[1]
        for bidx in range(nb):
            col = res[:, bidx]
            for i in range(len(grid) - 1):
                r0, r1 = col[i], col[i + 1]
                if not (np.isfinite(r0) and np.isfinite(r1)):
                    continue
                if r0 == 0.0:
                    root = grid[i]
                elif r0 * r1 < 0:
                    lo, hi, flo = grid[i], grid[i + 1], r0
                    for _ in range(60):
                        mid = 0.5 * (lo + hi)
                        fm = self._spread_residual(np.array([mid]), rows[:1])[0, bidx]
                        if not np.isfinite(fm):
                            break
                        if fm * flo <= 0:
                            hi = mid
                        else:
                            lo, flo = mid, fm
                        if hi - lo < 1e-15:
                            break
                    root = 0.5 * (lo + hi)
                else:
                    continue
                e = self._spread_eval(np.array([root]), rows[:1])
                if e.ok[0, bidx]:
                    fam.points[bidx].append(float(root))

    def _parallel_families(self, aik) -> list[_Family]:
        """The sliding families at abductions where all finger lines are parallel."""
        fams = []
        for a_par in self.ik.parallel_abductions:
            fams.extend(self._parallel_family(aik, a_par))
        return fams

    def _parallel_family(self, aik, a_par: float) -> list[_Family]:
        r = self.robot
        bases, dirs = r.finger_lines(np.array(a_par))
        m = np.stack([-dirs[:, 1], dirs[:, 0]], axis=-1)
        eps = np.sign(m @ m[0])
        kv = np.sum(m * bases, axis=-1)
        e = eps * kv - kv[0]  # v . (c_i - c_0) = e_i
        c = np.stack([self._CX[aik.pidx], self._CY[aik.pidx]], axis=-1)
        delta = c - c[0]
        i = int(np.argmax(np.linalg.norm(delta, axis=1)))
        dn = float(np.linalg.norm(delta[i]))
        if dn < 1e-12 or abs(e[i]) > dn:
            return []
        ang = math.atan2(delta[i, 1], delta[i, 0])
        acs = math.acos(max(-1.0, min(1.0, e[i] / dn)))
        roots = sorted({round(ang + acs, 14), round(ang - acs, 14)})
        m_ang = math.atan2(m[0, 1], m[0, 0])
        fams = []
        for psi in roots:
            v = np.array([math.cos(psi), math.sin(psi)])
            if np.max(np.abs(delta @ v - e)) > self.ik.parallel_tol:
                continue
            theta = psi - m_ang
            w = np.array([-v[1], v[0]])
            h = float(np.mean(c @ v - eps * kv))
            ct, st = math.cos(theta), math.sin(theta)
            rt = np.array([[ct, st], [-st, ct]])
            s0 = np.sum(((c - h * v) @ rt.T - bases) * dirs, axis=1)
            kap = -(dirs @ (rt @ w))
            lo, hi = -np.inf, np.inf
            for s0i, ki, slo, shi in zip(s0, kap, self._slide_lo, self._slide_hi):
                if abs(ki) < 1e-12:
                    if not (slo - 1e-12 <= s0i <= shi + 1e-12):
                        lo, hi = 1.0, -1.0
                    continue
                b1, b2 = sorted(((slo - s0i) / ki, (shi - s0i) / ki))
                lo, hi = max(lo, b1), min(hi, b2)
            if not (hi >= lo) or not np.isfinite(lo):
                continue

            def evaluate(lam, theta=theta, h=h, v=v, w=w, lo=lo, hi=hi, row=aik.pidx):
                lam = np.clip(np.asarray(lam, dtype=float).reshape(-1), lo, hi)
                kk = lam.shape[0]
                a = np.full(kk, a_par)
                tx = (h * v[0] + lam * w[0])[:, None]
                ty = (h * v[1] + lam * w[1])[:, None]
                th = np.full((kk, 1), theta)
                return self._finish(np.full(kk, row), a, self._lines(a), th, tx, ty, np.zeros((kk, 1)),
                                    np.ones((kk, 1), bool))

            fam = _Family(f'parallel@{a_par:g}', lo, hi, 2, evaluate, None)
            self._scan_generic(fam)
            fams.append(fam)
        return fams

    def _scan_generic(self, fam: _Family):
        """Scan one family alone (bisection refinement); used for the sliding families."""
        g = self.ik.scan_points
        lam = np.array([fam.lo]) if fam.hi - fam.lo < 1e-12 else np.linspace(fam.lo, fam.hi, g)
        ev = fam.evaluate(lam)
        nb = ev.ok.shape[1]
        fam.intervals = [[] for _ in range(nb)]
        fam.points = [[] for _ in range(nb)]
        for b in range(nb):
            col = ev.ok[:, b]
            if len(lam) == 1:
                if col[0]:
                    fam.points[b].append(float(lam[0]))
                continue
            starts = [float(lam[0])] if col[0] else []
            ends = [float(lam[-1])] if col[-1] else []
            for c in np.nonzero(col[1:] != col[:-1])[0]:
                good, bad = (lam[c], lam[c + 1]) if col[c] else (lam[c + 1], lam[c])
                for _ in range(45):
                    if abs(bad - good) < 1e-12:
                        break
                    mid = 0.5 * (good + bad)
                    if fam.evaluate(np.array([mid])).ok[0, b]:
                        good = mid
                    else:
                        bad = mid
                (ends if col[c] else starts).append(float(good))
            starts.sort()
            ends.sort()
            for s_, e_ in zip(starts, ends):
                if e_ - s_ > 1e-12:
                    fam.intervals[b].append((s_, e_))
                else:
                    fam.points[b].append(s_)


class PlanarAssignmentIK:
    """Partial IK of :class:`PlanarHandIK` for one assignment; see the module docstring."""

    def __init__(self, ctx: ContactIK, assignment: tuple[int, ...], pidx: int):
        """Created by :class:`ContactIK`; the spread family is scanned there."""
        self.ctx = ctx
        self.robot = ctx.robot
        self.contacts = ctx.contacts
        self.assignment = assignment
        self.pidx = pidx
        self.calls = 0
        row = pidx
        self.spread = _Family('spread', ctx.ik.a_lo, ctx.ik.a_hi, 4,
                              lambda lam: ctx._spread_eval(lam, np.full(np.size(lam), row)), 3)
        self._families: list[_Family] | None = None
        self._states: dict[tuple, list] = {}
        self._cache: dict[tuple[int, int, float], tuple[np.ndarray, bool]] = {}
        self.pruned = False

    @property
    def evaluations(self) -> int:
        """Closed-form evaluations made so far for this contact set (all assignments)."""
        return self.ctx.evaluations

    @property
    def families(self) -> list[_Family]:
        """The branch families (spread first, then any sliding families)."""
        if self._families is None:
            self._families = [self.spread] + ([] if self.pruned else self.ctx._parallel_families(self))
        return self._families

    def feasible(self) -> bool:
        """True when the assignment has at least one solution."""
        return bool(self._state(()))

    def _initial_state(self):
        state = []
        for fi, fam in enumerate(self.families):
            for b in range(len(fam.intervals)):
                if fam.intervals[b] or fam.points[b]:
                    state.append((fi, b, list(fam.intervals[b]), list(fam.points[b])))
        return state

    def _values_at(self, fi, b, pts):
        """Joint vectors and feasibility at branch parameters (cached per exact parameter)."""
        pts = [float(p) for p in pts]
        miss = [p for p in pts if (fi, b, p) not in self._cache]
        if miss:
            ev = self.families[fi].evaluate(np.asarray(miss))
            nb = ev.ok.shape[1]
            for k, p in enumerate(miss):
                for bb in range(nb):
                    self._cache[(fi, bb, p)] = (ev.q[k, bb], bool(ev.ok[k, bb]))
        q = np.array([self._cache[(fi, b, p)][0] for p in pts]).reshape(len(pts), -1)
        ok = np.array([self._cache[(fi, b, p)][1] for p in pts], dtype=bool)
        return q, ok

    def _restrict(self, state, joint_idx: int, value: float, tol: float = 1e-9):
        out = []
        for fi, b, ivs, pts in state:
            fam = self.families[fi]
            new_pts: list[float] = []
            if fam.param_joint == joint_idx:
                inside = any(lo - tol <= value <= hi + tol for lo, hi in ivs) or any(
                    abs(p - value) <= tol for p in pts)
                if inside:
                    _, ok = self._values_at(fi, b, [value])
                    if ok[0]:
                        out.append((fi, b, [], [float(value)]))
                continue
            if pts:
                q, ok = self._values_at(fi, b, pts)
                for p, qq, o in zip(pts, q, ok):
                    if o and _angdiff(qq[joint_idx], value, joint_idx) <= tol:
                        new_pts.append(p)
            keep_ivs = []
            for lo, hi in ivs:
                roots, const = self._solve_on_interval(fi, b, lo, hi, joint_idx, value, tol)
                if const:
                    keep_ivs.append((lo, hi))
                else:
                    new_pts.extend(roots)
            if keep_ivs or new_pts:
                out.append((fi, b, keep_ivs, new_pts))
        return out

    def _solve_on_interval(self, fi, b, lo, hi, j, value, tol, samples: int = 33):
        fam = self.families[fi]
        lam = np.linspace(lo, hi, samples)
        ev = fam.evaluate(lam)
        qcol = ev.q[:, b, j]
        if np.ptp(qcol) < 1e-12:
            return [], bool(_angdiff(qcol[0], value, j) <= tol)
        f = qcol - value
        if j < 3:  # revolute arm joints: difference on the circle
            f = wrap_angle(f)
        roots = []
        for i in range(samples - 1):
            f0, f1 = f[i], f[i + 1]
            if abs(f0) <= tol:
                roots.append(float(lam[i]))
                continue
            if f0 * f1 < 0 and abs(f1 - f0) < math.pi:
                a_, b_, fa = lam[i], lam[i + 1], f0
                for _ in range(60):
                    mid = 0.5 * (a_ + b_)
                    fm = fam.evaluate(np.array([mid])).q[0, b, j] - value
                    if j < 3:
                        fm = float(wrap_angle(fm))
                    if fm * fa <= 0:
                        b_ = mid
                    else:
                        a_, fa = mid, fm
                    if b_ - a_ < 1e-15:
                        break
                roots.append(0.5 * (a_ + b_))
        if abs(f[-1]) <= tol:
            roots.append(float(lam[-1]))
        good = []
        if roots:
            qr, okr = self._values_at(fi, b, roots)
            for rr, qq, o in zip(roots, qr, okr):
                if o and _angdiff(qq[j], value, j) <= max(tol, 1e-9):
                    good.append(rr)
        return good, False

    def _state(self, prefix: tuple) -> list:
        st = self._states.get(prefix)
        if st is not None:
            return st
        if not prefix:
            st = self._initial_state()
        else:
            parent = self._state(prefix[:-1])
            j = self.robot.index(self.robot.hierarchy[len(prefix) - 1])
            st = self._restrict(parent, j, float(prefix[-1]))
        self._states[prefix] = st
        return st

    def domain(self, prefix=()) -> JointDomain:
        """Valid values of the next joint in the hierarchy given the values of the prefix.

        Args:
            prefix: values of ``robot.hierarchy[:len(prefix)]``, in hierarchy order.

        Returns:
            The joint's :class:`JointDomain` (empty when no completion exists).
        """
        prefix = tuple(float(v) for v in prefix)
        if len(prefix) >= len(self.robot.hierarchy):
            raise InvalidParameterError('the prefix already fixes every joint')
        self.calls += 1
        st = self._state(prefix)
        name = self.robot.hierarchy[len(prefix)]
        j = self.robot.index(name)
        values: list[float] = []
        intervals: list[tuple[float, float]] = []
        for fi, b, ivs, pts in st:
            fam = self.families[fi]
            if pts:
                q, ok = self._values_at(fi, b, pts)
                values.extend(float(v) for v in q[ok, j])
            for lo, hi in ivs:
                if fam.param_joint == j:
                    intervals.append((lo, hi))
                    continue
                lam = np.linspace(lo, hi, 65)
                ev = fam.evaluate(lam)
                col = ev.q[ev.ok[:, b], b, j]
                if len(col) == 0:
                    continue
                if np.ptp(col) < 1e-12:
                    values.append(float(col[0]))
                    continue
                # split where a wrapped angle jumps; the image of each piece is an interval
                cut = np.nonzero(np.abs(np.diff(col)) > math.pi)[0] + 1
                for piece in np.split(col, cut):
                    intervals.append((float(piece.min()), float(piece.max())))
        return _merge_domain(name, values, intervals)

    def solution(self, prefix) -> np.ndarray:
        """Joint vector (``robot.joint_names`` order) for a prefix fixing every joint."""
        prefix = tuple(float(v) for v in prefix)
        if len(prefix) != len(self.robot.hierarchy):
            raise InvalidParameterError(f'a solution needs all {len(self.robot.hierarchy)} hierarchy values')
        st = self._state(prefix)
        for fi, b, _ivs, pts in st:
            if pts:
                q, ok = self._values_at(fi, b, pts[:1])
                if ok[0]:
                    return q[0].copy()
        raise InvalidParameterError(f'no solution with joint values {prefix} (not produced by this tree)')

    def all_solutions(self, resolution: int = 20) -> np.ndarray:
        """Every leaf of the full tree at ``resolution``: (L, m) joint vectors (for tests, statistics)."""
        out = []

        def rec(prefix):
            if len(prefix) == len(self.robot.hierarchy):
                out.append(self.solution(prefix))
                return
            for v in self.domain(prefix).discretize(resolution):
                rec(prefix + (float(v),))

        rec(())
        return np.array(out).reshape(-1, len(self.robot.joints))


def _angdiff(a: float, b: float, j: int) -> float:
    d = a - b
    if j < 3:
        d = (d + math.pi) % (2 * math.pi) - math.pi
    return abs(d)


def all_assignments(n: int) -> list[tuple[int, ...]]:
    """All n! finger assignments in the tree's order (finger 1's contact varies slowest)."""
    from itertools import permutations

    return list(permutations(range(n)))


__all__ = [
    'DEFAULT_FRICTION', 'JointDomain', 'PartialIK', 'AssignmentIK', 'PlanarHandIK', 'ContactIK',
    'PlanarAssignmentIK', 'violations', 'segments_hit_polygon', 'points_in_polygon', 'all_assignments',
]
