"""Partial inverse kinematics for the IK tree, and grasp feasibility.

The tree (paper Sec. IV-B1) asks, for a finger assignment and the joint values fixed so far
(a prefix of the joint hierarchy), which values of the next joint are valid: one value, a
finite set, or ranges. :class:`PartialIK` is that interface; :class:`PlanarHandIK` answers it
in closed form for the robots of :mod:`grasp_ik_ros.robots.scara.model`.

How :class:`PlanarHandIK` works. For a fixed abduction ``a`` finger i moves on a line of the
palm frame (base ``b_i``, direction ``d_i``, normal ``m_i``). A palm pose ``(theta, t)`` puts
contact ``p_i`` on line i when ``(R(theta) m_i) . (p_i - t) = m_i . b_i``. With three fingers
the three equations in ``t`` are consistent only when a 3x3 determinant vanishes; since
rotations keep cross products, it is ``A(a) cos(theta) + B(a) sin(theta) + C(a)``: zero, one
(tangent) or two palm angles. ``t`` then solves the two best-conditioned equations (the third
holds by the choice of theta), each slide is ``d_i . (R^T (p_i - t) - b_i)``, and the arm
follows from planar two-link IK (elbow up and down). Fingers beyond the third add equality
constraints (their residual must vanish): isolated abductions. When all finger lines are
parallel (abduction 0 for the reference hand), ``A = B = C = 0``: the contacts fix the palm
angle and the hand can slide along the fingers, a one-parameter family. (For the reference
hand the three finger lines always meet in one point, so ``C = 0`` and the two palm angles are
always half a turn apart; at an abduction where ``A = B = 0`` too, every palm angle fits, which
shows up as a narrow window of valid abductions.)

So the solution set of an assignment is a finite union of *branches*, each a curve
``q(lambda)`` over a parameter (``lambda = a`` on the spread branches, the slide offset on the
parallel family) times the two elbow postures. A branch's valid parameter set is found by a
scan at a fine internal resolution (independent of the tree's resolution; refined where the
palm angle sweeps fast), with every change of feasibility refined to ``EDGE_TOL`` (secant and
regula falsi steps on a continuous constraint margin, bisection where the margin says
nothing), plus a local search for narrow feasible windows between scan points where the margin
peaks near zero. Fixing a joint value restricts each branch to the parameters that give it
(root finding); the valid values of the next joint are then the image of what remains: an
interval per piece of a continuous parameter set (a range), or the values at isolated
parameters (a finite set or a single value). Every value returned is attained by a full
solution that respects the joint limits, finger strokes, friction cones and, when the contour
is known, no collision of the finger bodies or the palm plate with the object. (The converse
holds up to the resolution of the narrow-window search: within about 2e-3 rad of a parallel
configuration, where a branch varies like 1 / abduction, a valid window narrower than about
1e-5 rad can be missed; 2 of 20000 random configurations in the round-trip measurements.)

Speed: single points (the refinement, the tree's restrictions) are evaluated in plain floats,
batches (the scan) with numpy; both compute the same formulas in the same order.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from grasp_ik_ros.core.config import DEFAULT_FRICTION
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.domain import JointDomain, merge_domain
from grasp_ik_ros.core.robot import all_assignments
from grasp_ik_ros.errors import InvalidContactsError, InvalidParameterError
from grasp_ik_ros.robots.scara.model import RobotModel, wrap_angle

#: Largest distance (m) of a contact from its finger line accepted in a solution.
RESIDUAL_TOL = 1e-10
#: Two palm angles closer to a double root than this (in cos of their half difference) are one.
TANGENT_TOL = 1e-13
#: Largest residual (m) of a finger beyond the third (an equality constraint) accepted in a solution.
EQUALITY_TOL = 1e-9
#: Width (rad or m of the branch parameter) to which feasibility edges are refined.
EDGE_TOL = 1e-9
#: Evaluations of at most this many points go through the plain-float path (numpy's overhead dominates).
SMALL_BATCH = 4


# ---------------------------------------------------------------------------- geometry helpers
def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


class Polygon:
    """A closed polygon with its edges precomputed (for repeated collision tests)."""

    __slots__ = ('e0', 'e1', 'e', 'xa', 'ya', 'xb', 'yb', 'dx')

    def __init__(self, contour: np.ndarray):
        """Precompute the edges of a (k, 2) contour."""
        self.e0 = np.asarray(contour, dtype=float)
        self.e1 = np.roll(self.e0, -1, axis=0)
        self.e = self.e1 - self.e0
        self.xa, self.ya = self.e0[None, :, 0], self.e0[None, :, 1]
        self.xb, self.yb = self.e1[None, :, 0], self.e1[None, :, 1]
        with np.errstate(divide='ignore', invalid='ignore'):
            self.dx = (self.xb - self.xa) / (self.yb - self.ya)


def _as_polygon(contour) -> Polygon:
    return contour if isinstance(contour, Polygon) else Polygon(contour)


def segments_hit_polygon(p0: np.ndarray, p1: np.ndarray, contour) -> np.ndarray:
    """True where segment p0-p1 crosses an edge of the polygon or starts inside it.

    Args:
        p0: (K, 2) start points.
        p1: (K, 2) end points.
        contour: (k, 2) closed polygon, or a :class:`Polygon`.

    Returns:
        (K,) bool.
    """
    poly = _as_polygon(contour)
    e0, e1, e = poly.e0, poly.e1, poly.e
    d = p1 - p0  # (K,2)
    # orientation tests
    w0x = e0[None, :, 0] - p0[:, None, 0]
    w0y = e0[None, :, 1] - p0[:, None, 1]
    w1x = e1[None, :, 0] - p0[:, None, 0]
    w1y = e1[None, :, 1] - p0[:, None, 1]
    o1 = d[:, None, 0] * w0y - d[:, None, 1] * w0x
    o2 = d[:, None, 0] * w1y - d[:, None, 1] * w1x
    v1x = p1[:, None, 0] - e0[None, :, 0]
    v1y = p1[:, None, 1] - e0[None, :, 1]
    o3 = -(e[None, :, 0] * w0y - e[None, :, 1] * w0x)
    o4 = e[None, :, 0] * v1y - e[None, :, 1] * v1x
    hit = np.any((o1 * o2 <= 0) & (o3 * o4 <= 0) & ((o1 != 0) | (o2 != 0)), axis=1)
    return hit | points_in_polygon(p0, poly)


def points_in_polygon(p: np.ndarray, contour) -> np.ndarray:
    """Crossing-number point-in-polygon test, (K, 2) points -> (K,) bool."""
    poly = _as_polygon(contour)
    x, y = p[:, 0:1], p[:, 1:2]
    cond = (poly.ya > y) != (poly.yb > y)
    with np.errstate(invalid='ignore'):
        xint = poly.xa + (y - poly.ya) * poly.dx
    return (np.sum(cond & (x < xint), axis=1) % 2) == 1


def collisions(robot, bases, tips, dirs, palm, contour, eps: float = 1e-6):
    """(K,) True where a finger body (base to just before the tip) or the palm hits the object."""
    kk, n = bases.shape[:2]
    ends = tips - eps * dirs
    # a finger of zero length is just its tip: no body to collide
    p0 = bases.reshape(-1, 2)
    p1 = ends.reshape(-1, 2)
    length = np.sum((tips - bases) * dirs, axis=-1).reshape(-1)
    w = robot.palm_half_width
    c, s = np.cos(palm[:, 2]), np.sin(palm[:, 2])
    a0 = palm[:, :2] + np.stack([w * s, -w * c], axis=-1)
    a1 = palm[:, :2] + np.stack([-w * s, w * c], axis=-1)
    # one test for the finger bodies and the palm plates together
    hit = segments_hit_polygon(np.concatenate([p0, a0]), np.concatenate([p1, a1]), contour)
    fingers_hit = (hit[: kk * n] & (length > eps)).reshape(kk, n).any(axis=1)
    return fingers_hit | hit[kk * n:]


def _arm_point(wx: float, wy: float, l1: float, l2: float) -> tuple[float, float, float, float]:
    """Two-link IK of the wrist point (wx, wy): (reach margin, |elbow|, base angle, shoulder offset).

    The shoulder is ``base -+ offset`` for elbow ``-+|elbow|`` (elbow up, elbow down).
    """
    ce = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    e = math.acos(1.0 if ce > 1.0 else (-1.0 if ce < -1.0 else ce))
    return 1.0 - abs(ce), e, math.atan2(wy, wx), math.atan2(l2 * math.sin(e), l1 + l2 * math.cos(e))


def _palm_roots(big_a: float, big_b: float, big_c: float, rho: float, scale: float) -> tuple[float, float, float]:
    """Roots ``phi0 +- dth`` of ``A cos(theta) + B sin(theta) + C = 0`` and their existence margin.

    ``rho`` is ``hypot(A, B)`` and ``scale`` the largest pairwise sine between the finger lines
    (no roots are reported when the lines are parallel). A double (tangent) root within
    :data:`TANGENT_TOL` gives ``dth = 0``.
    """
    if rho != 0.0:
        ratio = -big_c / rho
        exist = (rho - abs(big_c)) / rho
    elif big_c == 0.0:
        ratio = exist = math.nan
    else:
        ratio, exist = (-math.inf if big_c > 0 else math.inf), -math.inf
    if not scale > 1e-9:
        exist = -math.inf
    phi0 = math.atan2(big_b, big_a)
    if ratio == ratio:
        ratio = 1.0 if ratio > 1.0 else (-1.0 if ratio < -1.0 else ratio)
    if ratio >= 1.0 - TANGENT_TOL:
        dth = 0.0
    elif ratio <= TANGENT_TOL - 1.0:
        dth = math.pi
    else:
        dth = math.acos(ratio)
    return phi0, dth, exist


# ---------------------------------------------------------------------------- the closed form
@dataclass
class _Eval:
    """Evaluation of a branch family at parameters lam (K,); last axis = branch."""

    q: np.ndarray  # (K, B, m)
    margin: np.ndarray  # (K, B) continuous constraint margin (>= 0 feasible), -inf if undefined
    ok: np.ndarray  # (K, B) fully feasible (incl. collisions and equality residuals)
    theta: np.ndarray | None = None  # (K, B) palm angle of each branch
    extra: np.ndarray | None = None  # (K, B, n-3) residuals of the fingers beyond the third (NaN: undefined)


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
    point: callable | None = None  # lam (float) -> (q (B, m), margin (B,), ok (B,)), cached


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
        if isinstance(friction, (bool, np.bool_)) or not isinstance(friction, numbers.Real) \
                or not math.isfinite(friction) or friction < 0:
            raise InvalidParameterError(f'friction coefficient must be a finite number >= 0, got {friction!r}')
        if isinstance(scan_points, bool) or not isinstance(scan_points, numbers.Integral) or scan_points < 8:
            raise InvalidParameterError(f'scan_points must be an integer >= 8, got {scan_points!r}')
        if isinstance(parallel_tol, bool) or not isinstance(parallel_tol, numbers.Real) \
                or not 0 < parallel_tol < 1e-3:
            raise InvalidParameterError(f'parallel_tol must be a distance in (0, 1e-3) m, got {parallel_tol!r}')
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
        self._const = _HandConstants(self)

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

    def for_contacts(self, contacts: ContactSet, seeds: np.ndarray | None = None) -> ContactIK:
        """Prepare the partial IK of every assignment of one contact set (closed form: no seeds needed)."""
        contacts.require_count(self.robot.n_fingers)
        return ContactIK(self, contacts)

    def for_assignment(self, contacts: ContactSet, assignment) -> PlanarAssignmentIK:
        """Prepare the partial IK of one assignment (``assignment[i]`` = contact of finger i)."""
        return self.for_contacts(contacts).assignment(assignment)


class _HandConstants:
    """Per-robot quantities the evaluations use, as arrays and as plain floats (computed once per IK)."""

    def __init__(self, ik: PlanarHandIK):
        r = ik.robot
        fs = r.fingers
        lower, upper = r.lower, r.upper
        self._n = r.n_fingers
        self._slide_lo, self._slide_hi = lower[4:], upper[4:]
        self._arm_lo, self._arm_hi = lower[:3], upper[:3]
        self._lower, self._upper = lower, upper
        self._angle0 = np.array([f.angle0 for f in fs])
        self._gain = np.array([f.abduction_gain for f in fs])
        self._pivx = np.array([f.pivot[0] for f in fs])
        self._pivy = np.array([f.pivot[1] for f in fs])
        self._offx = np.array([f.offset[0] for f in fs])
        self._offy = np.array([f.offset[1] for f in fs])
        self._has_offset = bool(np.any(self._offx != 0) or np.any(self._offy != 0))
        # c_i = m_{i+1} x m_{i+2} = sin(phi_{i+2} - phi_{i+1}) for the first three fingers
        nxt, nxt2 = np.array([1, 2, 0]), np.array([2, 0, 1])
        self._dang = self._angle0[nxt2] - self._angle0[nxt]
        self._dgain = self._gain[nxt2] - self._gain[nxt]
        # plain-float copies for the single-point evaluation
        self._fing = [(f.angle0, f.abduction_gain, f.pivot[0], f.pivot[1], f.offset[0], f.offset[1]) for f in fs]
        self._dang_l, self._dgain_l = self._dang.tolist(), self._dgain.tolist()
        self._slo_l, self._shi_l = self._slide_lo.tolist(), self._slide_hi.tolist()
        self._alo_l, self._ahi_l = self._arm_lo.tolist(), self._arm_hi.tolist()
        self._lo_l, self._hi_l = lower.tolist(), upper.tolist()
        self._l1, self._l2 = (float(v) for v in r.link_lengths)
        self._lp = float(r.palm_offset)
        # the friction pre-check: per finger pair, its closing-angle difference over a fine abduction grid
        samples = 257
        fa = np.unique(np.concatenate([np.linspace(ik.a_lo, ik.a_hi, samples),
                                       np.asarray(ik.parallel_abductions, dtype=float)]))
        step = (ik.a_hi - ik.a_lo) / (samples - 1)
        beta = 2.0 * math.atan(ik.friction)
        self._fric_pairs = []
        for i in range(self._n):
            for j in range(i + 1, self._n):
                dg = float(self._gain[i] - self._gain[j])
                self._fric_pairs.append((i, j, (self._angle0[i] - self._angle0[j]) + dg * fa,
                                         beta + abs(dg) * step + 1e-9))
        # the parallel families' fixed geometry: lines at each parallel abduction
        self._par_geo = []
        for a_par in ik.parallel_abductions:
            bases, dirs = r.finger_lines(np.array(a_par))
            m = np.stack([-dirs[:, 1], dirs[:, 0]], axis=-1)
            eps = np.sign(m @ m[0])
            kv = np.sum(m * bases, axis=-1)
            self._par_geo.append((a_par, bases, dirs, m, eps, kv, (eps * kv - kv[0]).tolist()))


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
        self._poly = Polygon(self.contour) if self.contour is not None else None
        self.evaluations = 0
        self._aik: dict[tuple[int, ...], PlanarAssignmentIK] = {}
        self.__dict__.update(ik._const.__dict__)  # per-robot constants (arrays and plain floats)
        # coordinates are relative to the contacts' centroid (better conditioned sums)
        self._ox, self._oy = (float(v) for v in contacts.points.mean(axis=0))
        self._perms: list[tuple[int, ...]] = []
        self._pindex: dict[tuple[int, ...], int] = {}
        self._CX = np.zeros((0, self._n))
        self._CY = self._NX = self._NY = self._CX
        self._points: dict[tuple[int, float, int], tuple] = {}  # (row, abduction, root) -> one root's result
        self._rowc: list[tuple[list, list, list, list]] = []

    def assignment(self, assignment) -> PlanarAssignmentIK:
        """The partial IK of one assignment (``assignment[i]`` = contact held by finger i)."""
        assignment = _as_assignment(assignment, self.contacts.n)
        if assignment not in self._aik:
            self._register([assignment])
        return self._aik[assignment]

    def assignments(self, assignments) -> list[PlanarAssignmentIK]:
        """The partial IKs of several assignments, their first scans batched in one evaluation."""
        assignments = [_as_assignment(a, self.contacts.n) for a in assignments]
        new = [a for a in dict.fromkeys(assignments) if a not in self._aik]
        if new:
            self._register(new)
        return [self._aik[a] for a in assignments]

    def infeasible_reason(self) -> str:
        """Why no assignment is feasible: reach, hand span, friction cones, or the rest."""
        r = self.robot
        contacts = self.contacts
        slides = [r.index(f.slide_joint) for f in r.fingers]
        l1, l2 = r.link_lengths
        slide_max = float(max(r.upper[slides]))
        reach = l1 + l2 + r.palm_offset + max(np.hypot(*f.pivot) for f in r.fingers) + slide_max
        dist = np.linalg.norm(contacts.points, axis=1)
        if dist.max() > reach:
            i = int(np.argmax(dist))
            return (f'contacts out of reach: contact {i} is {dist[i]:.3f} m from the base, the fingertips '
                    f'reach at most {reach:.3f} m')
        span = float(np.max(np.linalg.norm(contacts.points[:, None] - contacts.points[None], axis=2)))
        bases = np.array([f.pivot for f in r.fingers])
        hand = float(np.max(np.linalg.norm(bases[:, None] - bases[None], axis=2))) + 2 * slide_max
        if span > hand:
            return f'contacts {span:.3f} m apart: wider than the hand can span ({hand:.3f} m)'
        aiks = self.assignments(all_assignments(r.n_fingers))  # already scanned by the tree: cached
        if all(a.pruned for a in aiks):
            friction = self.ik.friction
            return (f'no finger assignment fits the friction cones (mu = {friction:g}, half-angle '
                    f'{math.degrees(math.atan(friction)):.1f} deg): check the contact normals point out '
                    f'of the object')
        return ('no assignment is kinematically feasible: every finger-to-contact assignment breaks a joint '
                'limit, a finger stroke, a friction cone or collides with the object')

    def _register(self, new):
        base = len(self._perms)
        for a in new:
            self._pindex[a] = len(self._perms)
            self._perms.append(a)
        idx = np.array(new)
        pts, nrm = self.contacts.points, self.contacts.normals
        self._CX = np.vstack([self._CX, pts[idx, 0] - self._ox])
        self._CY = np.vstack([self._CY, pts[idx, 1] - self._oy])
        self._NX = np.vstack([self._NX, nrm[idx, 0]])
        self._NY = np.vstack([self._NY, nrm[idx, 1]])
        for a in new:
            sel = list(a)
            self._rowc.append(((pts[sel, 0] - self._ox).tolist(), (pts[sel, 1] - self._oy).tolist(),
                               nrm[sel, 0].tolist(), nrm[sel, 1].tolist()))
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

    def _friction_possible(self, rows: np.ndarray) -> np.ndarray:
        """Necessary condition: some abduction lets every pair of fingers sit in its friction cones.

        Finger i's closing direction makes angle ``angle0_i + gain_i * a + theta`` in the world;
        it must lie within atan(mu) of the inward normal's angle for one palm angle theta, so
        each pair of fingers needs its closing-angle difference within 2 atan(mu) of its
        inward-normal difference. Checked on a fine abduction grid with slack for the gaps;
        an assignment failing it has no solution and is not scanned.
        """
        nu = np.arctan2(-self._NY[rows], -self._NX[rows])  # (P,n) inward normal angles
        ok = None
        for i, j, closing, tol in self._fric_pairs:
            dev = np.abs(((nu[:, i] - nu[:, j])[:, None] - closing[None, :] + np.pi) % (2 * np.pi) - np.pi)
            ok = dev <= tol if ok is None else ok & (dev <= tol)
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

    def _finish(self, rows, a, lines, theta, tx, ty, exist_margin, extra_ok, dw=None, aux=None, want_q=True):
        """From palm poses (K, R) to joint vectors, margins and feasibility of (K, R*2) branches.

        ``tx, ty`` are relative to the contacts' centroid (``self._ox, self._oy``), like ``self._CX``;
        ``dw`` optionally gives the world closing directions (K, R, n) and ``aux`` the palm
        angle's cos and sin (K, R) and the contacts (K, n) already computed; without ``want_q``
        the joint vectors are left out (``q`` is None).
        """
        self.evaluations += 1
        r = self.robot
        bx, by, dx, dy = lines
        kk, nr = theta.shape
        if aux is None:
            ct, st = np.cos(theta), np.sin(theta)
            cx, cy = self._CX[rows][:, None, :], self._CY[rows][:, None, :]
        else:
            ct, st, cx, cy = aux
            cx, cy = cx[:, None, :], cy[:, None, :]
        if dw is None:
            ct3, st3 = ct[..., None], st[..., None]
            dx3, dy3 = dx[:, None, :], dy[:, None, :]
            dwx = ct3 * dx3 - st3 * dy3  # world closing directions (K,R,n)
            dwy = st3 * dx3 + ct3 * dy3
        else:
            dwx, dwy = dw
        db = (dx * bx + dy * by)[:, None, :]
        slides = dwx * (cx - tx[..., None]) + dwy * (cy - ty[..., None]) - db  # (K,R,n)
        m_sl = np.minimum(slides - self._slide_lo, self._slide_hi - slides).min(axis=-1)
        m_fr = (-(dwx * self._NX[rows][:, None, :] + dwy * self._NY[rows][:, None, :])).min(axis=-1) \
            - self.ik.cos_mu
        hand = np.minimum(np.minimum(m_sl, m_fr), exist_margin)
        hand[~np.isfinite(hand)] = -np.inf
        # arm: wrist point, two postures (index 0 elbow up: elbow < 0), only where the hand
        # is feasible or nearly so (elsewhere the hand's margin already says infeasible)
        flat = hand.reshape(-1)
        near = np.nonzero(flat > -0.05)[0]
        if want_q:
            q = np.empty((kk * nr, 2, len(r.joints)))
            q[:, :, :3] = np.nan
        margin = np.empty((kk * nr, 2))
        margin[:, 0] = flat
        margin[:, 1] = flat
        if len(near):
            l1, l2 = r.link_lengths
            cn, sn_, th = ct.reshape(-1)[near], st.reshape(-1)[near], theta.reshape(-1)[near]
            wx = tx.reshape(-1)[near] + (self._ox - r.palm_offset * cn)
            wy = ty.reshape(-1)[near] + (self._oy - r.palm_offset * sn_)
            ce = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
            m_reach = 1.0 - np.abs(ce)
            e = np.arccos(np.clip(ce, -1.0, 1.0))
            base_ang = np.arctan2(wy, wx)
            off = np.arctan2(l2 * np.sin(e), l1 + l2 * np.cos(e))
            two_pi = 2.0 * np.pi
            lo, hi = self._arm_lo, self._arm_hi
            hr = np.minimum(flat[near], m_reach)
            for p, (s_, e_) in enumerate(((base_ang + off, -e), (base_ang - off, e))):
                s_ = (s_ + np.pi) % two_pi - np.pi
                w_ = (th - s_ - e_ + np.pi) % two_pi - np.pi
                m_arm = np.minimum(np.minimum(np.minimum(s_ - lo[0], hi[0] - s_), np.minimum(e_ - lo[1], hi[1] - e_)),
                                   np.minimum(w_ - lo[2], hi[2] - w_))
                margin[near, p] = np.minimum(hr, m_arm)
                if want_q:
                    q[near, p, 0] = s_
                    q[near, p, 1] = e_
                    q[near, p, 2] = w_
        margin = margin.reshape(kk, nr, 2)
        ok = (margin >= -1e-12) & extra_ok[..., None]
        if self.contour is not None and ok.any():
            hand_ok = ok.any(axis=-1).reshape(-1)
            sel = np.nonzero(hand_ok)[0]
            ks = sel // nr
            cs, sn = ct.reshape(-1)[sel][:, None], st.reshape(-1)[sel][:, None]
            b_x, b_y = np.broadcast_to(bx, dx.shape)[ks], np.broadcast_to(by, dx.shape)[ks]
            t_x, t_y = tx.reshape(-1)[sel][:, None] + self._ox, ty.reshape(-1)[sel][:, None] + self._oy
            bwx = cs * b_x - sn * b_y + t_x
            bwy = sn * b_x + cs * b_y + t_y
            dwx_ = dwx.reshape(-1, dwx.shape[-1])[sel]
            dwy_ = dwy.reshape(-1, dwy.shape[-1])[sel]
            sl = slides.reshape(-1, slides.shape[-1])[sel]
            bw = np.stack([bwx, bwy], axis=-1)
            dwv = np.stack([dwx_, dwy_], axis=-1)
            tips = bw + sl[..., None] * dwv
            palm = np.stack([t_x[:, 0], t_y[:, 0], theta.reshape(-1)[sel]], axis=-1)
            hit = collisions(r, bw, tips, dwv, palm, self._poly)
            free = np.ones(kk * nr, dtype=bool)
            free[sel] = ~hit
            ok &= free.reshape(kk, nr)[..., None]
        ok = ok.reshape(kk, nr * 2)
        if not want_q:
            return _Eval(None, margin.reshape(kk, nr * 2), ok, np.repeat(theta, 2, axis=1))
        q[:, :, 3] = np.repeat(np.asarray(a, dtype=float).reshape(-1), nr)[:, None]
        q[:, :, 4:] = slides.reshape(kk * nr, 1, -1)
        q = q.reshape(kk, nr * 2, -1)
        if ok.any():  # feasible within the 1e-12 margin tolerance: report values inside the limits
            q[ok] = np.clip(q[ok], self._lower, self._upper)
        return _Eval(q, margin.reshape(kk, nr * 2), ok, np.repeat(theta, 2, axis=1))

    def _spread_core(self, a, rows):
        """Palm poses of the spread branches at abduction values a (K,) for assignment rows (K,).

        Numerics: the cross products of the finger normals come from angle differences (exact
        near parallel fingers), the contacts are taken relative to their centroid, and the palm
        position solves the two best-conditioned finger equations (Cramer; the third equation
        holds by the choice of the palm angle, its residual is returned as a check).

        Returns:
            (a, lines, theta (K,2), tx, ty (K,2), exist margin (K,2), residuals (K,2,n), world
            closing directions (dwx, dwy) each (K,2,n)).
        """
        a = np.asarray(a, dtype=float).reshape(-1)
        kk = len(a)
        n = self._n
        lines = self._lines(a)
        bx, by, dx, dy = lines
        mx = -dy
        kv = mx * bx + dx * by  # (K,n)
        cx, cy = self._CX[rows], self._CY[rows]
        al = mx * cx + dx * cy
        be = mx * cy - dx * cx
        cc = np.sin(self._dang + self._dgain * a[:, None])  # (K,3): c_i = m_{i+1} x m_{i+2}
        if n > 3:
            al, be, kv3 = al[:, :3], be[:, :3], kv[:, :3]
        else:
            kv3 = kv
        A = (cc * al).sum(axis=1)  # c0 al0 + c1 al1 + c2 al2, summed in that order
        B = (cc * be).sum(axis=1)
        C = -(cc * kv3).sum(axis=1)
        rho = np.hypot(A, B)
        acc = np.abs(cc)
        piv = np.argmax(acc, axis=1)  # the finger whose equation is implied by the other two
        ar = np.arange(kk)
        scale = acc[ar, piv]
        det = cc[ar, piv][:, None]
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            ratio = -C / rho
            exist = (rho - np.abs(C)) / rho
            exist[~(scale > 1e-9)] = -np.inf
            phi0 = np.arctan2(B, A)
            ratio = np.clip(ratio, -1.0, 1.0)
            dth = np.arccos(ratio)
            # tangent case: the two palm angles coincide (within rounding of the root)
            dth[ratio >= 1.0 - TANGENT_TOL] = 0.0
            dth[ratio <= TANGENT_TOL - 1.0] = np.pi
            theta = np.empty((kk, 2))
            theta[:, 0] = phi0 + dth
            theta[:, 1] = phi0 - dth
            ct2, st2 = np.cos(theta), np.sin(theta)
            ct, st = ct2[..., None], st2[..., None]
            dx3, dy3 = dx[:, None, :], dy[:, None, :]
            ux = -(ct * dy3 + st * dx3)  # R(theta) m_i (K,2,n)
            uy = ct * dx3 - st * dy3  # = the world closing direction's x; its y is -ux
            rhs = ux * cx[:, None, :] + uy * cy[:, None, :] - kv[:, None, :]
            base = (ar * (2 * n))[:, None] + np.array([0, n])
            ij = base + ((piv + 1) % 3)[:, None]
            ik = base + ((piv + 2) % 3)[:, None]
            uxf, uyf, rf = ux.reshape(-1), uy.reshape(-1), rhs.reshape(-1)
            ujx, ujy, rj = uxf[ij], uyf[ij], rf[ij]
            ukx, uky, rk = uxf[ik], uyf[ik], rf[ik]
            tx = (rj * uky - rk * ujy) / det
            ty = (ujx * rk - ukx * rj) / det
            resid = ux * tx[..., None] + uy * ty[..., None] - rhs  # (K,2,n)
        good = np.isfinite(tx) & np.isfinite(ty) & (scale > 1e-9)[:, None]
        exist_m = np.where(good, exist[:, None], -np.inf)
        if not good.all():
            tx = np.where(good, tx, 0.0)
            ty = np.where(good, ty, 0.0)
            resid[~good] = np.inf
        resid[~np.isfinite(resid)] = np.inf
        return a, lines, theta, tx, ty, exist_m, resid, (uy, -ux), (ct2, st2, cx, cy)

    def _spread_eval(self, lam, rows, want_q: bool = True):
        """The spread branches at abductions lam (K,) of assignment rows (K,) (``want_q``: joint vectors too)."""
        lam = np.asarray(lam, dtype=float).reshape(-1)
        if len(lam) <= SMALL_BATCH:
            return self._points_eval(lam, rows)
        a, lines, theta, tx, ty, exist_m, resid, dw, aux = self._spread_core(lam, rows)
        if resid.shape[-1] <= 3:
            extra_ok = np.all(np.abs(resid) <= RESIDUAL_TOL, axis=-1)
            return self._finish(rows, a, lines, theta, tx, ty, exist_m, extra_ok, dw, aux, want_q)
        extra_ok = np.all(np.abs(resid[..., :3]) <= RESIDUAL_TOL, axis=-1) & np.all(
            np.abs(resid[..., 3:]) <= EQUALITY_TOL, axis=-1)
        ev = self._finish(rows, a, lines, theta, tx, ty, exist_m, extra_ok, dw, aux, want_q)
        extra = np.where((np.isfinite(exist_m) & (exist_m >= -1e-12))[..., None], resid[..., 3:], np.nan)
        ev.extra = np.repeat(extra, 2, axis=1)
        return ev

    def _points_eval(self, lam, rows):
        """:meth:`_spread_eval` of a few points through the (cached) single-point evaluation."""
        pts = [self._spread_point(int(r), float(x)) for x, r in zip(lam, np.broadcast_to(rows, lam.shape))]
        ev = _Eval(np.array([p[0] for p in pts], dtype=float).reshape(len(pts), 4, -1),
                   np.array([p[1] for p in pts], dtype=float).reshape(len(pts), 4),
                   np.array([p[2] for p in pts], dtype=bool).reshape(len(pts), 4),
                   np.array([p[3] for p in pts], dtype=float).reshape(len(pts), 4))
        if self._n > 3:
            ev.extra = np.array([p[4] for p in pts], dtype=float).reshape(len(pts), 4, self._n - 3)
        return ev

    def _spread_residual(self, lam, rows):
        """Residuals (K, 2, n-3) of the fingers beyond the third on each palm-angle root (NaN: undefined)."""
        _, _, _, _, _, exist_m, resid, _, _ = self._spread_core(lam, rows)
        self.evaluations += 1
        return np.where((np.isfinite(exist_m) & (exist_m >= -1e-12))[..., None], resid[..., 3:], np.nan)

    def _spread_point(self, row: int, x: float):
        """All spread branches of assignment row at abduction x, cached.

        Returns:
            (q: 4 rows of joint values, margin (4,), ok (4,), theta (4,), extra: 4 rows or None).
        """
        x = float(x)
        r0 = self._points.get((row, x, 0))
        r1 = self._points.get((row, x, 1))
        if r0 is None or r1 is None:
            miss = tuple(r for r, hit in ((0, r0), (1, r1)) if hit is None)
            got = self._point_scalar(row, x, miss)
            for r, res in zip(miss, got):
                self._points[(row, x, r)] = res
            r0, r1 = self._points[(row, x, 0)], self._points[(row, x, 1)]
        ex = (r0[4] + r1[4]) if self._n > 3 else None
        return r0[0] + r1[0], r0[1] + r1[1], r0[2] + r1[2], r0[3] + r1[3], ex

    def _root_point(self, row: int, x: float, root: int):
        """One palm-angle root of the spread family at abduction x (both elbows), cached.

        Returns:
            (q: 2 rows, margin (2,), ok (2,), theta (2,), extra: 2 rows or None).
        """
        x = float(x)
        hit = self._points.get((row, x, root))
        if hit is None:
            hit = self._point_scalar(row, x, (root,))[0]
            self._points[(row, x, root)] = hit
        return hit

    def _point_scalar(self, row: int, x: float, roots=(0, 1)):
        """The spread evaluation of :meth:`_spread_core` and :meth:`_finish` for one point, in plain floats.

        The same formulas in the same order (numpy's per-call overhead dominates single points);
        ``test_kinematics`` checks that both agree.

        Returns:
            Per requested palm-angle root: (q: 2 rows, margin (2,), ok (2,), theta (2,), extra or None),
            the two elbow postures (up, down).
        """
        if self._n == 3:
            return self._point3(row, x, roots)
        return self._point_general(row, x, roots)

    def _point_general(self, row: int, x: float, roots=(0, 1)):
        """:meth:`_point_scalar` for any number of fingers."""
        self.evaluations += 1
        cos, sin = math.cos, math.sin
        nan, inf = math.nan, math.inf
        cx, cy, nx, ny = self._rowc[row]
        n = self._n
        dxs, dys, bxs, bys, kvs, dbs, als, bes = [], [], [], [], [], [], [], []
        for i, (ang0, gain, px, py, ofx, ofy) in enumerate(self._fing):
            ang = ang0 + gain * x
            dx, dy = cos(ang), sin(ang)
            if self._has_offset:
                rot = gain * x
                cr, sr = cos(rot), sin(rot)
                bx = px + cr * ofx - sr * ofy
                by = py + sr * ofx + cr * ofy
            else:
                bx, by = px, py
            mx, my = -dy, dx
            dxs.append(dx)
            dys.append(dy)
            bxs.append(bx)
            bys.append(by)
            kvs.append(mx * bx + my * by)
            dbs.append(dx * bx + dy * by)
            als.append(mx * cx[i] + my * cy[i])
            bes.append(mx * cy[i] - my * cx[i])
        dang, dgain = self._dang_l, self._dgain_l
        c0, c1, c2 = sin(dang[0] + dgain[0] * x), sin(dang[1] + dgain[1] * x), sin(dang[2] + dgain[2] * x)
        cc = (c0, c1, c2)
        big_a = c0 * als[0] + c1 * als[1] + c2 * als[2]
        big_b = c0 * bes[0] + c1 * bes[1] + c2 * bes[2]
        big_c = -(c0 * kvs[0] + c1 * kvs[1] + c2 * kvs[2])
        rho = math.hypot(big_a, big_b)
        a0, a1, a2 = abs(c0), abs(c1), abs(c2)
        piv = 0 if (a0 >= a1 and a0 >= a2) else (1 if a1 >= a2 else 2)
        scale = (a0, a1, a2)[piv]
        phi0, dth, exist = _palm_roots(big_a, big_b, big_c, rho, scale)
        j, k = (piv + 1) % 3, (piv + 2) % 3
        det = cc[piv]
        lo_s, hi_s = self._slo_l, self._shi_l
        cos_mu = self.ik.cos_mu
        l1, l2, lp = self._l1, self._l2, self._lp
        alo, ahi = self._alo_l, self._ahi_l
        pi, two_pi = math.pi, 2.0 * math.pi
        out = []
        for root in roots:
            th = phi0 + dth if root == 0 else phi0 - dth
            qs, margins, oks, thetas, extras = [], [], [], [], []
            ct, st = cos(th), sin(th)
            uxs = [-(ct * dys[i] + st * dxs[i]) for i in range(n)]
            uys = [ct * dxs[i] - st * dys[i] for i in range(n)]
            rhs = [uxs[i] * cx[i] + uys[i] * cy[i] - kvs[i] for i in range(n)]
            tx = ty = nan
            if det != 0.0:
                tx = (rhs[j] * uys[k] - rhs[k] * uys[j]) / det
                ty = (uxs[j] * rhs[k] - uxs[k] * rhs[j]) / det
            good = math.isfinite(tx) and math.isfinite(ty) and scale > 1e-9
            if good:
                resid = [uxs[i] * tx + uys[i] * ty - rhs[i] for i in range(n)]
                resid = [r if math.isfinite(r) else inf for r in resid]
                exist_m = exist
            else:
                tx = ty = 0.0
                resid = [inf] * n
                exist_m = -inf
            extra_ok = all(abs(r) <= RESIDUAL_TOL for r in resid[:3]) and all(
                abs(r) <= EQUALITY_TOL for r in resid[3:])
            slides, m_sl, m_fr = [], inf, inf
            for i in range(n):
                dwx = ct * dxs[i] - st * dys[i]
                dwy = st * dxs[i] + ct * dys[i]
                s_ = dwx * (cx[i] - tx) + dwy * (cy[i] - ty) - dbs[i]
                slides.append(s_)
                v = s_ - lo_s[i]
                w_ = hi_s[i] - s_
                v = v if v < w_ else w_
                m_sl = v if (v < m_sl or v != v) else m_sl
                f_ = -(dwx * nx[i] + dwy * ny[i])
                m_fr = f_ if (f_ < m_fr or f_ != f_) else m_fr
            m_fr -= cos_mu
            hand = m_sl if m_sl < m_fr else m_fr
            hand = hand if hand < exist_m else exist_m
            if not (math.isfinite(hand) and m_sl == m_sl and m_fr == m_fr and exist_m == exist_m):
                hand = -inf
            if hand > -0.05:
                m_reach, e, base, off = _arm_point(tx + (self._ox - lp * ct), ty + (self._oy - lp * st), l1, l2)
                hr = hand if hand < m_reach else m_reach
                for s_, e_ in ((base + off, -e), (base - off, e)):
                    s_ = (s_ + pi) % two_pi - pi
                    w_ = (th - s_ - e_ + pi) % two_pi - pi
                    m_arm = min(min(s_ - alo[0], ahi[0] - s_), min(e_ - alo[1], ahi[1] - e_))
                    m_arm = min(m_arm, min(w_ - alo[2], ahi[2] - w_))
                    mg = hr if hr < m_arm else m_arm
                    qs.append([s_, e_, w_, x] + slides)
                    margins.append(mg)
                    oks.append(mg >= -1e-12 and extra_ok)
            else:
                for _ in range(2):
                    qs.append([nan, nan, nan, x] + slides)
                    margins.append(hand)
                    oks.append(False)
            thetas += [th, th]
            if n > 3:
                ex = resid[3:] if (exist_m == exist_m and exist_m != -inf and exist_m >= -1e-12) else [nan] * (n - 3)
                extras += [ex, ex]
            if self.contour is not None and any(oks) and self._collide_one(th, tx, ty, slides, dxs, dys, bxs, bys):
                oks = [False, False]
            lo_q, hi_q = self._lo_l, self._hi_l
            for b in range(2):
                if oks[b]:
                    qs[b] = [lo_q[t] if v < lo_q[t] else (hi_q[t] if v > hi_q[t] else v) for t, v in enumerate(qs[b])]
            out.append((qs, margins, oks, thetas, (extras if n > 3 else None)))
        return out

    def _point3(self, row: int, x: float, roots):
        """:meth:`_point_scalar` unrolled for three fingers (the same operations in the same order)."""
        self.evaluations += 1
        cos, sin, isfinite = math.cos, math.sin, math.isfinite
        inf = math.inf
        (cx0, cx1, cx2), (cy0, cy1, cy2), (nx0, nx1, nx2), (ny0, ny1, ny2) = self._rowc[row]
        (a00, g0, px0, py0, ox0, oy0), (a01, g1, px1, py1, ox1, oy1), (a02, g2, px2, py2, ox2, oy2) = self._fing
        an0, an1, an2 = a00 + g0 * x, a01 + g1 * x, a02 + g2 * x
        dx0, dy0, dx1, dy1, dx2, dy2 = cos(an0), sin(an0), cos(an1), sin(an1), cos(an2), sin(an2)
        if self._has_offset:
            r0, r1, r2 = g0 * x, g1 * x, g2 * x
            c_, s_ = cos(r0), sin(r0)
            bx0, by0 = px0 + c_ * ox0 - s_ * oy0, py0 + s_ * ox0 + c_ * oy0
            c_, s_ = cos(r1), sin(r1)
            bx1, by1 = px1 + c_ * ox1 - s_ * oy1, py1 + s_ * ox1 + c_ * oy1
            c_, s_ = cos(r2), sin(r2)
            bx2, by2 = px2 + c_ * ox2 - s_ * oy2, py2 + s_ * ox2 + c_ * oy2
        else:
            bx0, by0, bx1, by1, bx2, by2 = px0, py0, px1, py1, px2, py2
        kv0, kv1, kv2 = -dy0 * bx0 + dx0 * by0, -dy1 * bx1 + dx1 * by1, -dy2 * bx2 + dx2 * by2
        db0, db1, db2 = dx0 * bx0 + dy0 * by0, dx1 * bx1 + dy1 * by1, dx2 * bx2 + dy2 * by2
        dang, dgain = self._dang_l, self._dgain_l
        c0, c1, c2 = sin(dang[0] + dgain[0] * x), sin(dang[1] + dgain[1] * x), sin(dang[2] + dgain[2] * x)
        big_a = c0 * (-dy0 * cx0 + dx0 * cy0) + c1 * (-dy1 * cx1 + dx1 * cy1) + c2 * (-dy2 * cx2 + dx2 * cy2)
        big_b = c0 * (-dy0 * cy0 - dx0 * cx0) + c1 * (-dy1 * cy1 - dx1 * cx1) + c2 * (-dy2 * cy2 - dx2 * cx2)
        big_c = -(c0 * kv0 + c1 * kv1 + c2 * kv2)
        rho = math.hypot(big_a, big_b)
        e0, e1, e2 = abs(c0), abs(c1), abs(c2)
        piv = 0 if (e0 >= e1 and e0 >= e2) else (1 if e1 >= e2 else 2)
        scale, det = ((e0, c0), (e1, c1), (e2, c2))[piv]
        phi0, dth, exist = _palm_roots(big_a, big_b, big_c, rho, scale)
        lo0, lo1, lo2 = self._slo_l
        hi0, hi1, hi2 = self._shi_l
        cos_mu = self.ik.cos_mu
        l1, l2, lp = self._l1, self._l2, self._lp
        (alo0, alo1, alo2), (ahi0, ahi1, ahi2) = self._alo_l, self._ahi_l
        pi, two_pi = math.pi, 2.0 * math.pi
        lo_q, hi_q = self._lo_l, self._hi_l
        out = []
        for root in roots:
            th = phi0 + dth if root == 0 else phi0 - dth
            ct, st = cos(th), sin(th)
            ux0, ux1, ux2 = -(ct * dy0 + st * dx0), -(ct * dy1 + st * dx1), -(ct * dy2 + st * dx2)
            uy0, uy1, uy2 = ct * dx0 - st * dy0, ct * dx1 - st * dy1, ct * dx2 - st * dy2
            rh0, rh1, rh2 = ux0 * cx0 + uy0 * cy0 - kv0, ux1 * cx1 + uy1 * cy1 - kv1, ux2 * cx2 + uy2 * cy2 - kv2
            tx = ty = math.nan
            if det != 0.0:
                if piv == 0:
                    tx = (rh1 * uy2 - rh2 * uy1) / det
                    ty = (ux1 * rh2 - ux2 * rh1) / det
                elif piv == 1:
                    tx = (rh2 * uy0 - rh0 * uy2) / det
                    ty = (ux2 * rh0 - ux0 * rh2) / det
                else:
                    tx = (rh0 * uy1 - rh1 * uy0) / det
                    ty = (ux0 * rh1 - ux1 * rh0) / det
            if isfinite(tx) and isfinite(ty) and scale > 1e-9:
                q0_, q1_, q2_ = ux0 * tx + uy0 * ty - rh0, ux1 * tx + uy1 * ty - rh1, ux2 * tx + uy2 * ty - rh2
                extra_ok = abs(q0_) <= RESIDUAL_TOL and abs(q1_) <= RESIDUAL_TOL and abs(q2_) <= RESIDUAL_TOL
                exist_m = exist
            else:
                tx = ty = 0.0
                extra_ok = False
                exist_m = -inf
            # world closing directions: (uy, -ux)
            s0 = uy0 * (cx0 - tx) + (-ux0) * (cy0 - ty) - db0
            s1 = uy1 * (cx1 - tx) + (-ux1) * (cy1 - ty) - db1
            s2 = uy2 * (cx2 - tx) + (-ux2) * (cy2 - ty) - db2
            m_sl = min(s0 - lo0, hi0 - s0, s1 - lo1, hi1 - s1, s2 - lo2, hi2 - s2)
            m_fr = min(-(uy0 * nx0 + (-ux0) * ny0), -(uy1 * nx1 + (-ux1) * ny1), -(uy2 * nx2 + (-ux2) * ny2)) - cos_mu
            hand = m_sl if m_sl < m_fr else m_fr
            hand = hand if hand < exist_m else exist_m
            if not (isfinite(hand) and s0 == s0 and s1 == s1 and s2 == s2 and m_fr == m_fr and exist_m == exist_m):
                hand = -inf
            if hand > -0.05:
                m_reach, e, base, off = _arm_point(tx + (self._ox - lp * ct), ty + (self._oy - lp * st), l1, l2)
                hr = hand if hand < m_reach else m_reach
                qs, margins, oks = [], [], []
                for sh, el in ((base + off, -e), (base - off, e)):
                    sh = (sh + pi) % two_pi - pi
                    wr = (th - sh - el + pi) % two_pi - pi
                    m_arm = min(min(sh - alo0, ahi0 - sh), min(el - alo1, ahi1 - el))
                    m_arm = min(m_arm, min(wr - alo2, ahi2 - wr))
                    mg = hr if hr < m_arm else m_arm
                    qs.append([sh, el, wr, x, s0, s1, s2])
                    margins.append(mg)
                    oks.append(mg >= -1e-12 and extra_ok)
                if self.contour is not None and (oks[0] or oks[1]) and self._collide_one(
                        th, tx, ty, [s0, s1, s2], [dx0, dx1, dx2], [dy0, dy1, dy2], [bx0, bx1, bx2], [by0, by1, by2]):
                    oks = [False, False]
                for b in (0, 1):
                    if oks[b]:
                        qs[b] = [lo_q[t] if v < lo_q[t] else (hi_q[t] if v > hi_q[t] else v)
                                 for t, v in enumerate(qs[b])]
            else:
                nan = math.nan
                qs = [[nan, nan, nan, x, s0, s1, s2], [nan, nan, nan, x, s0, s1, s2]]
                margins = [hand, hand]
                oks = [False, False]
            out.append((qs, margins, oks, [th, th], None))
        return out

    def _collide_one(self, th, tx, ty, slides, dxs, dys, bxs, bys) -> bool:
        """Collision test of one hand pose (palm angle th, position relative to the centroid)."""
        ct, st = math.cos(th), math.sin(th)
        t_x, t_y = tx + self._ox, ty + self._oy
        bw = np.array([[ct * bx - st * by + t_x, st * bx + ct * by + t_y] for bx, by in zip(bxs, bys)])
        dw = np.array([[ct * dx - st * dy, st * dx + ct * dy] for dx, dy in zip(dxs, dys)])
        tips = bw + np.asarray(slides)[:, None] * dw
        palm = np.array([[t_x, t_y, th]])
        return bool(collisions(self.robot, bw[None], tips[None], dw[None], palm, self._poly)[0])

    # ------------------------------------------------------------------ scanning
    def _scan_spread(self, aiks):
        """Scan the spread family of several assignments at once and store their valid sets.

        The scan grid is refined adaptively where the palm angle or a slide moves fast between
        neighbouring points (near contacts consistent with every palm angle at one abduction the
        palm angle sweeps half a turn within a tiny abduction range), so that the margin is
        resolved well enough for the peak test of :func:`_transitions`.
        """
        if not aiks:
            return
        grid = self.ik.scan_grid
        g = len(grid)
        npa = len(aiks)
        n = self.robot.n_fingers
        rows = np.array([a.pidx for a in aiks])
        ev = self._spread_eval(np.tile(grid, npa), np.repeat(rows, g), want_q=False)
        nb = ev.ok.shape[1]
        lams = [grid] * npa
        oks = list(ev.ok.reshape(npa, g, nb))
        mars = list(ev.margin.reshape(npa, g, nb))
        ths = list(ev.theta.reshape(npa, g, nb))
        extras = list(ev.extra.reshape(npa, g, nb, -1)) if n > 3 else None
        self._adapt(aiks, lams, oks, mars, ths, extras)
        if n > 3:
            self._scan_equality(aiks, lams, extras)
            return
        brackets, peaks = [], []
        for i in range(npa):
            br, pk = _transitions(lams[i], oks[i], mars[i])
            brackets.extend((i,) + x for x in br)
            peaks.extend((i,) + x for x in pk)

        def probe_batch(x, owners):
            e = self._spread_eval(x, rows[owners], want_q=False)
            return e.ok, e.margin

        def probe(owner, x, b):
            p = self._root_point(int(rows[owner]), x, b >> 1)
            return p[2][b & 1], p[1][b & 1]

        if peaks:
            brackets.extend(_find_peaks(probe_batch, peaks))
        edges = _refine(probe, brackets)
        for i, aik in enumerate(aiks):
            aik.spread.intervals, aik.spread.points = _assemble(
                lams[i][0], lams[i][-1], oks[i][0], oks[i][-1], [e for e in edges if e[0] == i], nb)

    @staticmethod
    def _jumps(th, dtheta: float):
        """How many times larger than ``dtheta`` the palm-angle steps of a sampled family are.

        Args:
            th: (..., G, nb) palm angles of the branches (the elbow postures share one per root).
            dtheta: palm-angle step resolved.

        Returns:
            (..., G-1) ratio of the largest step of any root to ``dtheta`` (0 where undefined).
        """
        d = np.diff(th[..., ::2], axis=-2)
        d -= (2.0 * np.pi) * np.round(d * (0.5 / np.pi))  # on the circle
        d = np.abs(d)
        jump = d[..., 0] if d.shape[-1] == 1 else np.fmax(d[..., 0], d[..., 1])
        jump *= 1.0 / dtheta
        jump[np.isnan(jump)] = 0.0
        return jump

    def _adapt(self, aiks, lams, oks, mars, ths, extras=None, passes: int = 4, dtheta: float = 0.1,
               most: int = 16):
        """Refine the scan where a branch's palm angle jumps between neighbours (in place).

        All assignments share the scan grid on entry; a cell whose palm-angle step is k times
        ``dtheta`` gets up to ``most`` points, and its new sub-cells are checked again
        (``passes`` times). (Near contacts consistent with every palm angle at one abduction the
        palm angle sweeps half a turn within a tiny abduction range; the margin is then not
        resolved by the grid.)
        """
        grid = lams[0]
        jump = self._jumps(np.stack(ths), dtheta)  # (npa, G-1)
        bad_cell = np.diff(grid) < 1e-9
        par = np.asarray(self.ik.parallel_abductions, dtype=float)
        if len(par):
            near = np.min(np.abs(grid[:, None] - par[None, :]), axis=1) < 1e-12
            bad_cell |= near[:-1] | near[1:]
        jump[:, bad_cell] = 0.0
        ci, cc = np.nonzero(jump > 1.0)
        # a cell: (assignment, lo, hi, k, palm angles at both ends)
        cells = [(i, grid[c], grid[c + 1], int(min(most, math.ceil(jump[i, c]))),
                  ths[i][c], ths[i][c + 1]) for i, c in zip(ci.tolist(), cc.tolist())]
        added: dict[int, list] = {}
        for _ in range(passes):
            if not cells:
                break
            pts = [np.linspace(lo, hi, k + 1)[1:-1] for _i, lo, hi, k, *_ in cells]
            owner = np.concatenate([np.full(len(p), c[0]) for p, c in zip(pts, cells)])
            ev = self._spread_eval(np.concatenate(pts), np.array([aiks[i].pidx for i in owner], dtype=int),
                                   want_q=False)
            # every cell's samples, end to end, so that one call measures all the sub-cells
            lam_parts, th_parts, start = [], [], 0
            for p, (i, lo, hi, _k, th0, th1) in zip(pts, cells):
                sel = slice(start, start + len(p))
                start += len(p)
                added.setdefault(i, []).append((p, ev, sel))
                lam_parts += [[lo], p, [hi]]
                th_parts += [th0[None], ev.theta[sel], th1[None]]
            lam = np.concatenate(lam_parts)
            th = np.concatenate(th_parts)
            sub = self._jumps(th, dtheta)
            ends = np.cumsum([len(p) + 2 for p in pts]) - 1  # the last sample of each cell
            sub[ends[:-1]] = 0.0  # from one cell's last sample to the next cell's first: not a step
            sub[np.diff(lam) < 1e-9] = 0.0
            owner_of = np.repeat([c[0] for c in cells], [len(p) + 2 for p in pts])
            cells = [(int(owner_of[c]), lam[c], lam[c + 1], int(min(most, math.ceil(sub[c]))), th[c], th[c + 1])
                     for c in np.nonzero(sub > 1.0)[0]]
        for i, parts in added.items():
            lam = np.concatenate([lams[i]] + [p for p, _ev, _s in parts])
            order = np.argsort(lam, kind='stable')
            lams[i] = lam[order]
            oks[i] = np.concatenate([oks[i]] + [ev.ok[s] for _p, ev, s in parts])[order]
            mars[i] = np.concatenate([mars[i]] + [ev.margin[s] for _p, ev, s in parts])[order]
            ths[i] = np.concatenate([ths[i]] + [ev.theta[s] for _p, ev, s in parts])[order]
            if extras is not None:
                extras[i] = np.concatenate([extras[i]] + [ev.extra[s] for _p, ev, s in parts])[order]

    def _scan_equality(self, aiks, lams, extras, iters: int = 100):
        """Hands with more than three fingers: isolated abductions where the extra residuals vanish.

        Each extra finger's residual (a smooth function of the abduction on each palm-angle
        root) is bracketed on the scan grid: at sign changes, and around a local minimum of its
        magnitude that could touch zero (a near-double root), where the residual's extremum is
        found (Brent) and brackets the two roots when it crosses zero.
        Roots are polished by regula falsi (Illinois, batched, with a bisection guard) and kept
        for each elbow posture where the whole solution (every extra finger within
        ``EQUALITY_TOL``) is feasible.
        """
        nb = 4
        br = []  # (assignment, root, extra finger, xa, xb, fa, fb)
        exact = []  # (assignment, root, x)
        windows = []  # (assignment, root, extra finger, lo, sample, hi, residual at the sample)
        for i, (lam, ex) in enumerate(zip(lams, extras)):
            aiks[i].spread.intervals = [[] for _ in range(nb)]
            aiks[i].spread.points = [[] for _ in range(nb)]
            for r in range(2):
                for e in range(ex.shape[-1]):
                    col = ex[:, 2 * r, e]
                    fin = np.isfinite(col)
                    for c in np.nonzero(fin & (col == 0.0))[0]:
                        exact.append((i, r, float(lam[c])))
                    for c in np.nonzero(fin[:-1] & fin[1:] & (col[:-1] * col[1:] < 0))[0]:
                        br.append((i, r, e, float(lam[c]), float(lam[c + 1]), float(col[c]), float(col[c + 1])))
                    ab = np.abs(col)
                    with np.errstate(invalid='ignore'):
                        mid = ab[1:-1]
                        slope = np.maximum(np.abs(col[1:-1] - col[:-2]), np.abs(col[2:] - col[1:-1]))
                        cand = (fin[1:-1] & fin[:-2] & fin[2:] & (mid <= ab[:-2]) & (mid <= ab[2:])
                                & (col[:-2] * col[1:-1] > 0) & (col[2:] * col[1:-1] > 0) & (mid < 2.0 * slope))
                    for c in np.nonzero(cand)[0]:
                        windows.append((i, r, e, float(lam[c]), float(lam[c + 1]), float(lam[c + 2]),
                                        float(col[c + 1])))
        for i, r, e, lo, mid, hi, f_mid in windows:
            # a near-double root: find the residual's extremum between the neighbours; if it
            # crosses zero there are two roots around it, if it touches zero a tangent one
            row, sign = aiks[i].pidx, (1.0 if f_mid > 0 else -1.0)

            def f(x, row=row, r=r, e=e):
                return self._root_point(row, x, r)[4][0][e]

            def g(x, f=f, sign=sign):
                v = f(x)
                return sign * v if v == v else math.inf

            x_star = _brent_min(g, lo, hi, mid, sign * f_mid, xtol=1e-15)
            f_star = f(x_star)
            if not math.isfinite(f_star):
                continue
            if abs(f_star) <= EQUALITY_TOL:
                exact.append((i, r, float(x_star)))
            if sign * f_star < 0:
                f_lo, f_hi = f(lo), f(hi)
                if math.isfinite(f_lo) and f_lo * f_star < 0:
                    br.append((i, r, e, lo, x_star, f_lo, f_star))
                if math.isfinite(f_hi) and f_hi * f_star < 0:
                    br.append((i, r, e, x_star, hi, f_star, f_hi))
        if br:
            arr = np.array(br, dtype=float)
            ia, root, fe = arr[:, 0].astype(int), arr[:, 1].astype(int), arr[:, 2].astype(int)
            xa, xb, fa, fb = arr[:, 3].copy(), arr[:, 4].copy(), arr[:, 5].copy(), arr[:, 6].copy()
            rows = np.array([aiks[i].pidx for i in ia])
            prev = [2.0 * np.abs(xb - xa)] * 2
            done = np.zeros(len(ia), dtype=bool)
            for _ in range(iters):
                w = np.abs(xb - xa)
                done |= w <= 4e-16 * np.maximum(1.0, np.maximum(np.abs(xa), np.abs(xb)))
                act = np.nonzero(~done)[0]
                if not len(act):
                    break
                with np.errstate(divide='ignore', invalid='ignore'):
                    x = xb - fb * (xb - xa) / (fb - fa)
                inside = (x > np.minimum(xa, xb)) & (x < np.maximum(xa, xb)) & (w <= 0.5 * prev[0])
                x = np.where(inside, x, 0.5 * (xa + xb))
                prev = [prev[1], w]
                fx = self._spread_residual(x[act], rows[act])[np.arange(len(act)), root[act], fe[act]]
                for k, s_ in enumerate(act):
                    f = fx[k]
                    if not np.isfinite(f):
                        done[s_] = True  # left the domain of the residual: keep the bracket's best end
                        continue
                    if f == 0.0:
                        xb[s_], fb[s_] = x[s_], 0.0
                        done[s_] = True
                        continue
                    if f * fb[s_] < 0:
                        xa[s_], fa[s_] = xb[s_], fb[s_]
                    else:
                        fa[s_] *= 0.5
                    xb[s_], fb[s_] = x[s_], f
            best = np.where(np.abs(fb) <= np.abs(fa), xb, xa)
            exact.extend(zip(ia.tolist(), root.tolist(), best.tolist()))
        if not exact:
            return
        ia = np.array([e[0] for e in exact])
        root = np.array([e[1] for e in exact])
        x = np.array([e[2] for e in exact])
        ev = self._spread_eval(x, np.array([aiks[i].pidx for i in ia]))
        for k in range(len(x)):
            for b in (2 * root[k], 2 * root[k] + 1):
                if ev.ok[k, b]:
                    aiks[ia[k]].spread.points[b].append(float(x[k]))
        for aik in aiks:
            for b, pts in enumerate(aik.spread.points):
                pts.sort()
                aik.spread.points[b] = [p for k, p in enumerate(pts) if k == 0 or p - pts[k - 1] > 1e-12]

    def _parallel_families(self, aik) -> list[_Family]:
        """The sliding families at abductions where all finger lines are parallel."""
        fams = []
        for geo in self._par_geo:
            fams.extend(self._parallel_family(aik, *geo))
        return fams

    def _parallel_family(self, aik, a_par, bases, dirs, m, eps, kv, e_l) -> list[_Family]:
        """Contacts on parallel finger lines: v . (c_i - c_0) = e_i for the common line normal v.

        A quick test in plain floats rejects almost every contact set (most do not fit a
        parallel grasp); the families are built only for those that do.
        """
        cx, cy = self._rowc[aik.pidx][:2]
        dxs = [x - cx[0] for x in cx]
        dys = [y - cy[0] for y in cy]
        norms = [math.hypot(x, y) for x, y in zip(dxs, dys)]
        i = max(range(len(norms)), key=norms.__getitem__)
        dn = norms[i]
        if dn < 1e-12 or abs(e_l[i]) > dn:
            return []
        ang = math.atan2(dys[i], dxs[i])
        acs = math.acos(max(-1.0, min(1.0, e_l[i] / dn)))
        roots = []
        for psi in sorted({round(ang + acs, 14), round(ang - acs, 14)}):
            vx, vy = math.cos(psi), math.sin(psi)
            if max(abs(x * vx + y * vy - e) for x, y, e in zip(dxs, dys, e_l)) <= self.ik.parallel_tol:
                roots.append(psi)
        if not roots:
            return []
        c = np.stack([self._CX[aik.pidx], self._CY[aik.pidx]], axis=-1)
        m_ang = math.atan2(m[0, 1], m[0, 0])
        fams = []
        for psi in roots:
            v = np.array([math.cos(psi), math.sin(psi)])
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
                return self._finish(np.full(kk, row), a, self._lines(a), th, tx, ty, np.full((kk, 1), np.inf),
                                    np.ones((kk, 1), bool))

            fam = _Family(f'parallel@{a_par:g}', lo, hi, 2, evaluate, None)
            self._scan_generic(fam)
            fams.append(fam)
        return fams

    def _scan_generic(self, fam: _Family):
        """Scan one sliding family alone: transitions, narrow windows, refined edges."""
        if fam.hi - fam.lo < 1e-12:
            ev = fam.evaluate(np.array([fam.lo]))
            nb = ev.ok.shape[1]
            fam.intervals = [[] for _ in range(nb)]
            fam.points = [[float(fam.lo)] if ev.ok[0, b] else [] for b in range(nb)]
            return
        lam = np.linspace(fam.lo, fam.hi, self.ik.scan_points)
        ev = fam.evaluate(lam)
        nb = ev.ok.shape[1]
        br, pk = _transitions(lam, ev.ok, ev.margin)
        brackets = [(0,) + x for x in br]

        def probe_batch(x, owners):
            e = fam.evaluate(x)
            return e.ok, e.margin

        def probe(owner, x, b):
            e = fam.evaluate(np.array([x]))
            return bool(e.ok[0, b]), float(e.margin[0, b])

        if pk:
            brackets.extend(_find_peaks(probe_batch, [(0,) + x for x in pk]))
        edges = _refine(probe, brackets)
        fam.intervals, fam.points = _assemble(lam[0], lam[-1], ev.ok[0], ev.ok[-1], edges, nb)


def _transitions(lam, ok, margin):
    """Brackets and narrow-window candidates of one family sampled at lam (G,); ok, margin (G, B).

    Returns:
        (brackets, peaks): brackets ``(b, good, bad, margin_good, margin_bad)`` at every change
        of feasibility between neighbouring samples; peaks ``(b, lo, hi)``: windows around a
        local maximum of the margin between infeasible samples that the local slope could
        carry above zero within a step (a Lipschitz estimate with a safety factor of 2; slopes
        per unit of the parameter, as the samples need not be evenly spaced).
    """
    ch_c, ch_b = np.nonzero(ok[1:, :] != ok[:-1, :])
    left_ok = ok[ch_c, ch_b]
    c_ok = np.where(left_ok, ch_c, ch_c + 1)
    c_bad = np.where(left_ok, ch_c + 1, ch_c)
    brackets = list(zip(ch_b.tolist(), lam[c_ok].tolist(), lam[c_bad].tolist(),
                        margin[c_ok, ch_b].tolist(), margin[c_bad, ch_b].tolist()))
    if len(lam) < 3:
        return brackets, []
    mid_m = margin[1:-1, :]
    step = np.diff(lam)
    w_l, w_r = step[:-1, None], step[1:, None]
    with np.errstate(invalid='ignore', divide='ignore'):
        # the steepest neighbouring slope (per unit of the parameter) over the wider neighbouring
        # step: how far the margin could rise between the samples (the grid need not be uniform)
        slope = np.maximum(np.abs(mid_m - margin[:-2, :]) / w_l, np.abs(margin[2:, :] - mid_m) / w_r)
        rise = np.where(np.isfinite(slope), slope, 0.0) * np.maximum(w_l, w_r)
        cand = (~ok[1:-1, :] & ~ok[:-2, :] & ~ok[2:, :] & (mid_m >= margin[:-2, :])
                & (mid_m >= margin[2:, :]) & (mid_m + 2.0 * rise > 0) & np.isfinite(mid_m))
    pk_c, pk_b = np.nonzero(cand)
    peaks = [(b, float(lam[c]), float(lam[c + 2])) for c, b in zip(pk_c.tolist(), pk_b.tolist())]
    return brackets, peaks


def _find_peaks(probe_batch, peaks, sub: int = 24):
    """Look for feasible points inside candidate windows; returns brackets around them.

    Two batched passes: a sub-grid over each window, then a finer one around the best point of
    the windows still without a feasible point. Every change of feasibility inside a window
    (whose ends are infeasible) becomes a bracket.

    Args:
        probe_batch: ``(x (K,), owners (K,)) -> (ok (K, B), margin (K, B))``.
        peaks: ``(owner, b, lo, hi)`` windows.
        sub: sub-grid points per window and pass.
    """
    out = []
    todo = list(peaks)
    for _level in range(2):
        if not todo:
            break
        owners = np.repeat([p[0] for p in todo], sub)
        grids = [np.linspace(p[2], p[3], sub + 2)[1:-1] for p in todo]
        ok, mar = probe_batch(np.concatenate(grids), owners)
        ok = ok.reshape(len(todo), sub, -1)
        mar = mar.reshape(len(todo), sub, -1)
        again = []
        for k, (i, b, lo, hi) in enumerate(todo):
            sl = grids[k]
            col, m = ok[k, :, b], mar[k, :, b]
            if not col.any():
                if np.isfinite(m).any():
                    c = int(np.argmax(np.where(np.isfinite(m), m, -np.inf)))
                    step = sl[1] - sl[0]
                    again.append((i, b, sl[c] - step, sl[c] + step))
                continue
            xs = np.concatenate([[lo], sl, [hi]])
            oks = np.concatenate([[False], col, [False]])
            ms = np.concatenate([[-np.inf], m, [-np.inf]])
            for c in np.nonzero(oks[1:] != oks[:-1])[0]:
                g_, b_ = (c, c + 1) if oks[c] else (c + 1, c)
                out.append((i, b, float(xs[g_]), float(xs[b_]), float(ms[g_]), float(ms[b_])))
        todo = again
    return out


def _refine(probe, brackets, xtol: float = EDGE_TOL, iters: int = 200):
    """Refine (ok, bad) brackets to feasibility edges within ``xtol``.

    Secant steps through the last two probes while the continuous margin brackets a sign change
    (falling back on regula falsi, Illinois, when the secant leaves the bracket), bisection
    otherwise (an edge set by a collision or an equality residual, or a bracket that did not
    halve over two steps); a step never lands closer than ``xtol / 2`` to either end, so a
    bracket whose ok end has converged is closed by one probe just beyond it. The ok end always
    stays feasible, so every edge returned is a valid value.

    Args:
        probe: ``(owner, x, b) -> (ok, margin)`` of branch b at one parameter value.
        brackets: ``(owner, b, good, bad, margin_good, margin_bad)``.
        xtol: final bracket width.
        iters: most probes per bracket.

    Returns:
        ``(owner, b, edge, kind)`` with kind ``'start'`` (valid above the edge) or ``'end'``.
    """
    out = []
    half = 0.5 * xtol
    isfinite = math.isfinite
    for owner, b, good, bad, mg, mb in brackets:
        good, bad, mg, mb = float(good), float(bad), float(mg), float(mb)
        kind = 'end' if good < bad else 'start'
        side = 0
        prev0 = prev1 = 2.0 * abs(bad - good)
        p_last = p_cur = None  # the last two probes (x, margin) with a meaningful margin sign
        stepped = False  # the last probe was a step of xtol/2 beyond the ok end
        for _ in range(iters):
            w = abs(bad - good)
            if w <= xtol:
                break
            direction = 1.0 if bad > good else -1.0
            x = None
            smooth = isfinite(mg) and isfinite(mb) and mg >= 0.0 and mb < 0.0
            # a secant / regula falsi step while converging, or when the ok end is within xtol/2 of
            # the root by the regula falsi estimate (then the step below closes the bracket)
            if smooth and not (stepped and side == 1) and (w <= 0.5 * prev0 or mg * w < half * (mg - mb)):
                if p_last is not None and p_cur is not None and p_cur[1] != p_last[1]:
                    xs = p_cur[0] - p_cur[1] * (p_cur[0] - p_last[0]) / (p_cur[1] - p_last[1])
                    if (good < xs < bad) or (bad < xs < good):
                        x = xs
                if x is None:
                    x = good + mg * (bad - good) / (mg - mb)
                stepped = False
                if not abs(x - good) >= half:
                    x = good + half * direction
                    stepped = True
                elif abs(bad - x) < half:
                    x = bad - half * direction
            else:
                x = 0.5 * (good + bad)
                stepped = False
            prev0, prev1 = prev1, w
            o, m = probe(owner, x, b)
            m = float(m)
            if o:
                good, mg = x, max(m, 0.0)
                if side == 1:
                    mb *= 0.5
                side = 1
                p_last, p_cur = p_cur, (x, mg)
            else:
                bad = x
                mb = m if m < 0 else math.nan
                if side == -1:
                    mg *= 0.5
                side = -1
                p_last, p_cur = p_cur, ((x, m) if m < 0.0 else None)
        out.append((owner, b, good, kind))
    return out


def _assemble(first, last, ok_first, ok_last, edges, nb):
    """Per-branch valid intervals and isolated points from the scan ends and the refined edges."""
    intervals = [[] for _ in range(nb)]
    points = [[] for _ in range(nb)]
    for b in range(nb):
        events = [(float(first), 0)] if ok_first[b] else []
        events += [(float(e), 0 if kind == 'start' else 1) for _o, bb, e, kind in edges if bb == b]
        if ok_last[b]:
            events.append((float(last), 1))
        events.sort()
        depth, start = 0, 0.0
        for x, kind in events:
            if kind == 0:
                if depth == 0:
                    start = x
                depth += 1
            else:
                depth -= 1
                if depth == 0:
                    if x - start > 1e-12:
                        intervals[b].append((start, x))
                    else:
                        points[b].append(start)
                depth = max(depth, 0)
    return intervals, points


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
                              lambda lam: ctx._spread_eval(lam, np.full(np.size(lam), row)), 3,
                              point=lambda x: ctx._spread_point(row, x))
        self._families: list[_Family] | None = None
        self._states: dict[tuple, list] = {}
        self._cache: dict[tuple[int, int, float], tuple[np.ndarray, bool]] = {}
        self._sample_cache: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._image_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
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
            fam = self.families[fi]
            if fam.point is not None:
                for p in miss:
                    qp, _m, okp = fam.point(p)[:3]
                    for bb in range(len(okp)):
                        self._cache[(fi, bb, p)] = (qp[bb], bool(okp[bb]))
            else:
                ev = fam.evaluate(np.asarray(miss))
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
                # the joint is the branch parameter: the value itself, if it is a solution (it
                # is for every value of the domain; a value from elsewhere is checked the same way)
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

    def _samples(self, fi, b, lo, hi, samples: int = 65):
        """Branch b of family fi sampled over [lo, hi] (cached): parameters, joint vectors, feasible."""
        key = (fi, b, lo, hi)
        hit = self._sample_cache.get(key)
        if hit is None:
            lam = np.linspace(lo, hi, samples)
            ev = self.families[fi].evaluate(lam)
            hit = (lam, ev.q[:, b, :].copy(), ev.ok[:, b].copy())
            self._sample_cache[key] = hit
        return hit

    def _image(self, fi, b, lo, hi, j):
        """Joint j along branch b over [lo, hi]: feasible samples plus its polished interior extrema (cached).

        The image of the interval is the range of the returned values (taken piecewise where a
        wrapped angle jumps), and :meth:`_solve_on_interval` finds every value of that range on
        these samples: the extrema are samples, so a value between them changes sign somewhere.

        Returns:
            (lam (k,), values (k,)) sorted by lam.
        """
        key = (fi, b, lo, hi, j)
        hit = self._image_cache.get(key)
        if hit is not None:
            return hit
        lam, q, ok = self._samples(fi, b, lo, hi)
        lam, col = lam[ok], q[ok, j]
        if len(col) >= 3 and np.ptp(col) >= 1e-12:
            fam = self.families[fi]
            unw = np.unwrap(col) if j < 3 else col
            d = np.diff(unw)
            add_l, add_v = [], []
            for c in np.nonzero(d[:-1] * d[1:] < 0)[0] + 1:
                sign = 1.0 if d[c - 1] > 0 else -1.0  # +1: a maximum
                ref = float(col[c])

                def neg(x, sign=sign, ref=ref):
                    v = float(fam.evaluate(np.array([x])).q[0, b, j])
                    if j < 3:
                        v = ref + (v - ref + math.pi) % (2.0 * math.pi) - math.pi
                    return -sign * v

                x = _brent_min(neg, float(lam[c - 1]), float(lam[c + 1]), float(lam[c]), -sign * float(unw[c]))
                qx, okx = self._values_at(fi, b, [x])
                if okx[0] and sign * (float(np.unwrap([col[c], qx[0, j]])[1]) - float(unw[c])) > 0:
                    add_l.append(x)
                    add_v.append(float(qx[0, j]))
            if add_l:
                lam = np.concatenate([lam, add_l])
                col = np.concatenate([col, add_v])
                order = np.argsort(lam, kind='stable')
                lam, col = lam[order], col[order]
        hit = (lam, col)
        self._image_cache[key] = hit
        return hit

    def _solve_on_interval(self, fi, b, lo, hi, j, value, tol):
        """Parameters in [lo, hi] where joint j of branch b equals ``value``; (roots, constant).

        Uses the samples :meth:`domain` took the joint's image from (:meth:`_image`), so that
        every value of that image (its end points included) is found: a sign change between
        neighbouring samples is polished by regula falsi (Illinois).
        """
        fam = self.families[fi]
        lam, qcol = self._image(fi, b, lo, hi, j)
        if len(qcol) == 0:
            return [], False
        if np.ptp(qcol) < 1e-12:
            return [], bool(_angdiff(qcol[0], value, j) <= tol)
        f = qcol - value
        if j < 3:  # revolute arm joints: difference on the circle
            f = wrap_angle(f)
        roots = []
        count = len(lam)

        def change(i):  # a sign change between samples i and i + 1 (not across a wrap of the angle)
            return 0 <= i < count - 1 and f[i] * f[i + 1] < 0 and abs(f[i + 1] - f[i]) < math.pi

        for i in range(count):
            if f[i] == 0.0:
                roots.append(float(lam[i]))
            elif change(i):
                roots.append(self._polish(fam, b, j, value, lam[i], lam[i + 1], f[i], f[i + 1]))
            elif abs(f[i]) <= tol and not change(i - 1):
                roots.append(float(lam[i]))  # within the tolerance, no sign change next to it: take it
        good = []
        if roots:
            qr, okr = self._values_at(fi, b, roots)
            for rr, qq, o in zip(roots, qr, okr):
                if o and _angdiff(qq[j], value, j) <= max(tol, 1e-9):
                    good.append(rr)
        return good, False

    @staticmethod
    def _polish(fam, b, j, value, x0, x1, f0, f1, iters: int = 100):
        """Root of q_j(lambda) - value in [x0, x1] (f0, f1 of opposite signs).

        Regula falsi (Illinois), with a bisection step whenever the bracket did not halve over
        the last two steps.
        """
        xa, fa, xb, fb = float(x0), float(f0), float(x1), float(f1)
        prev = [2.0 * abs(xb - xa)] * 2
        for _ in range(iters):
            w = abs(xb - xa)
            if w <= 4e-16 * max(1.0, abs(xa), abs(xb)):
                break
            if w > 0.5 * prev[0]:
                x = 0.5 * (xa + xb)
            else:
                x = xb - fb * (xb - xa) / (fb - fa)
                if not (min(xa, xb) < x < max(xa, xb)):
                    x = 0.5 * (xa + xb)
            prev = [prev[1], w]
            fx = float(fam.evaluate(np.array([x])).q[0, b, j]) - value
            if j < 3:
                fx = (fx + math.pi) % (2.0 * math.pi) - math.pi
            if not math.isfinite(fx):
                break
            if abs(fx) <= 1e-15:
                return x
            if fx * fb < 0:
                xa, fa = xb, fb
            else:
                fa *= 0.5
            xb, fb = x, fx
        return xb if abs(fb) <= abs(fa) else xa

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
                _lam, col = self._image(fi, b, lo, hi, j)
                if len(col) == 0:
                    continue
                if np.ptp(col) < 1e-12:
                    values.append(float(col[0]))
                    continue
                # split where a wrapped angle jumps; the image of each piece is an interval
                cut = np.nonzero(np.abs(np.diff(col)) > math.pi)[0] + 1
                for piece in np.split(col, cut):
                    intervals.append((float(piece.min()), float(piece.max())))
        return merge_domain(name, values, intervals)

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


def _brent_min(f, a: float, b: float, x: float, fx: float, xtol: float = 1e-13, iters: int = 100) -> float:
    """Minimum of f in [a, b] starting from an interior x with f(x) = fx (Brent: parabolic steps, golden guard)."""
    golden = 0.3819660112501051
    w = v = x
    fw = fv = fx
    d = e = 0.0
    for _ in range(iters):
        m = 0.5 * (a + b)
        tol1 = xtol + 1e-12 * abs(x)
        if abs(x - m) <= 2.0 * tol1 - 0.5 * (b - a):
            break
        use_golden = True
        if abs(e) > tol1:
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0:
                p = -p
            q = abs(q)
            if abs(p) < abs(0.5 * q * e) and a * q < (x * q + p) and (x * q + p) < b * q:
                e, d = d, p / q
                u = x + d
                if u - a < 2 * tol1 or b - u < 2 * tol1:
                    d = tol1 if x < m else -tol1
                use_golden = False
        if use_golden:
            e = (b - x) if x < m else (a - x)
            d = golden * e
        u = x + (d if abs(d) >= tol1 else (tol1 if d > 0 else -tol1))
        fu = f(u)
        if fu <= fx:
            if u < x:
                b = x
            else:
                a = x
            v, fv, w, fw, x, fx = w, fw, x, fx, u, fu
        else:
            if u < x:
                a = u
            else:
                b = u
            if fu <= fw or w == x:
                v, fv, w, fw = w, fw, u, fu
            elif fu <= fv or v == x or v == w:
                v, fv = u, fu
    return x


def _as_assignment(assignment, n: int) -> tuple[int, ...]:
    """Validate a finger assignment: a permutation of 0..n-1 (``assignment[i]`` = contact of finger i)."""
    what = f'an assignment must be a permutation of 0..{n - 1} (assignment[i] = contact held by finger i)'
    try:
        items = list(assignment)
    except TypeError:
        raise InvalidContactsError(f'{what}, got {assignment!r}') from None
    out = []
    for v in items:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (numbers.Integral, numbers.Real)) \
                or not float(v).is_integer():
            raise InvalidContactsError(f'{what}, got {assignment!r} (entries must be integers)')
        out.append(int(v))
    if sorted(out) != list(range(n)):
        raise InvalidContactsError(f'{what}, got {tuple(out)}')
    return tuple(out)


def _angdiff(a: float, b: float, j: int) -> float:
    d = a - b
    if j < 3:
        d = (d + math.pi) % (2 * math.pi) - math.pi
    return abs(d)


__all__ = ['PlanarHandIK', 'ContactIK', 'PlanarAssignmentIK', 'collisions', 'segments_hit_polygon', 'points_in_polygon']
