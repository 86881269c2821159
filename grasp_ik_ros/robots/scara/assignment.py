"""The partial IK of one finger assignment: the domain of each joint level, restricted by the prefix.

The solution set of an assignment is a union of branches (:class:`~.branch_scan.Family`: the
spread family, and a sliding family per parallel configuration), each valid on intervals and
points of its parameter. Fixing a joint value restricts each branch to the parameters that
give it (root finding on the samples of the joint along the branch); the valid values of the
next joint are then the image of what remains: an interval per piece of a continuous parameter
set (a range), or the values at isolated parameters (a finite set or a single value). Every
value returned is attained by a full solution that respects the joint limits, finger strokes,
friction cones and, when the contour is known, no collision of the finger bodies or the palm
plate with the object.
"""

from __future__ import annotations

import math
import numbers
from itertools import permutations
from typing import TYPE_CHECKING

import numpy as np

from grasp_ik_ros.core.domain import JointDomain, merge_domain
from grasp_ik_ros.errors import InvalidContactsError, InvalidParameterError
from grasp_ik_ros.robots.scara.branch_scan import Family
from grasp_ik_ros.robots.scara.model import wrap_angle
from grasp_ik_ros.robots.scara.roots import brent_min, regula_falsi

if TYPE_CHECKING:
    from grasp_ik_ros.robots.scara.partial_ik import ContactIK


class PlanarAssignmentIK:
    """Partial IK of one contact set and one finger assignment: the joint levels of the tree.

    Attributes:
        ctx: the contact set's partial IK (which scanned the spread family).
        robot: the robot.
        contacts: the contact set.
        assignment: ``assignment[i]`` = contact held by finger i.
        pidx: the assignment's row in ``ctx``.
        calls: how many times :meth:`domain` was called.
        spread: the spread family.
        pruned: True when the friction pre-check ruled the assignment out (nothing was scanned).
    """

    def __init__(self, ctx: ContactIK, assignment: tuple[int, ...], pidx: int):
        """Created by :class:`ContactIK`; the spread family is scanned there."""
        self.ctx = ctx
        self.robot = ctx.robot
        self.contacts = ctx.contacts
        self.assignment = assignment
        self.pidx = pidx
        self.calls = 0
        row = pidx
        self.spread = Family('spread', ctx.ik.a_lo, ctx.ik.a_hi,
                             lambda lam: ctx._spread_eval(lam, np.full(np.size(lam), row)), ctx.hand.abduction,
                             point=lambda x: ctx._spread_point(row, x))
        self._wraps = ctx.hand.wraps
        self._families: list[Family] | None = None
        self._states: dict[tuple, list] = {}
        self._cache: dict[tuple[int, int, float], tuple[np.ndarray, bool]] = {}
        self._sample_cache: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._image_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self.pruned = False

    @property
    def families(self) -> list[Family]:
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
                    if o and _angdiff(qq[joint_idx], value, self._wraps[joint_idx]) <= tol:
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
            wraps = self._wraps[j]
            unw = np.unwrap(col) if wraps else col
            d = np.diff(unw)
            add_l, add_v = [], []
            for c in np.nonzero(d[:-1] * d[1:] < 0)[0] + 1:
                sign = 1.0 if d[c - 1] > 0 else -1.0  # +1: a maximum
                ref = float(col[c])

                def neg(x, sign=sign, ref=ref):
                    v = float(fam.evaluate(np.array([x])).q[0, b, j])
                    if wraps:
                        v = ref + (v - ref + math.pi) % (2.0 * math.pi) - math.pi
                    return -sign * v

                x = brent_min(neg, float(lam[c - 1]), float(lam[c + 1]), float(lam[c]), -sign * float(unw[c]))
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
        wraps = self._wraps[j]
        if np.ptp(qcol) < 1e-12:
            return [], bool(_angdiff(qcol[0], value, wraps) <= tol)
        f = qcol - value
        if wraps:  # the arm joints: difference on the circle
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
                if o and _angdiff(qq[j], value, wraps) <= max(tol, 1e-9):
                    good.append(rr)
        return good, False

    def _polish(self, fam, b, j, value, x0, x1, f0, f1) -> float:
        """Parameter in [x0, x1] where joint j of branch b equals ``value`` (f0, f1 of opposite signs)."""
        wraps = self._wraps[j]

        def f(x):
            fx = float(fam.evaluate(np.array([x])).q[0, b, j]) - value
            if wraps:
                fx = (fx + math.pi) % (2.0 * math.pi) - math.pi
            return fx

        return regula_falsi(f, x0, x1, f0, f1)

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

    def first_level_leaves(self, values, resolution: int = 20) -> list[np.ndarray] | None:
        """Every solution whose first hierarchy joint takes each of ``values``, in one batched evaluation.

        The leaves of the tree below each value of the first joint level, without descending the
        levels in between: at an abduction the spread family has at most four solutions (two
        palm angles, two elbows), and a sliding family living at that abduction contributes its
        valid slide offsets discretized at ``resolution``. Each solution is checked as the
        scan checks (limits, strokes, friction, collisions); a value outside the domain gets none.

        Returns:
            One ``(k, m)`` array of joint vectors per value (``k`` = 0 where none), or None when
            the hierarchy does not start with the abduction (the spread family's parameter).
        """
        if self.robot.index(self.robot.hierarchy[0]) != self.spread.param_joint:
            return None
        return self._per_value(*self._first_level(values, resolution))

    def _per_value(self, vals, ev, extras) -> list[np.ndarray]:
        m = len(self.robot.joints)
        out = [np.zeros((0, m))] * len(vals)  # (one empty array for every value without a leaf: nothing to write)
        if ev is not None and ev.ok.any():  # each value's feasible rows in branch order: one gather, split per value
            rows = ev.q[ev.ok]
            ends = np.cumsum(ev.ok.sum(axis=1)).tolist()
            out = [rows[lo:hi] for lo, hi in zip([0] + ends[:-1], ends)]
        for at, extra in extras:
            for k in at:
                out[k] = np.concatenate([out[k], extra])
        return out

    def first_level_rows(self, values, resolution: int = 20) -> np.ndarray | None:
        """:meth:`first_level_leaves` as one ``(k, m)`` array: each value's leaves in turn (the lists concatenated).

        The search's batches take them so (the per-value split and its concatenation are not made); None as there.
        """
        if self.robot.index(self.robot.hierarchy[0]) != self.spread.param_joint:
            return None
        vals, ev, extras = self._first_level(values, resolution)
        if ev is None:
            return np.zeros((0, len(self.robot.joints)))
        if not extras:
            return ev.q[ev.ok]  # (value-major, branch order: the per-value rows one after the other)
        return np.concatenate(self._per_value(vals, ev, extras))

    def _first_level(self, values, resolution: int):
        """``(values, spread evaluation or None, [(value indices, leaves)] of the sliding families at them)``."""
        vals = np.asarray(values, dtype=float).reshape(-1)
        if self.pruned or not len(vals):
            return vals, None, []
        ev = self.spread.evaluate(vals)
        extras = []
        for fam in self.families[1:]:
            at = np.nonzero(np.abs(vals - fam.abduction) <= 1e-12)[0] if fam.abduction is not None else []
            if not len(at):
                continue
            pts = [p for b in range(len(fam.points)) for p in fam.points[b]]
            ivs = [iv for b in range(len(fam.intervals)) for iv in fam.intervals[b]]
            if not pts and not ivs:
                continue
            lam = merge_domain('slide', pts, ivs).discretize(resolution)
            fev = fam.evaluate(lam)
            extras.append((at, fev.q[fev.ok]))
        return vals, ev, extras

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


#: Per finger count, every valid assignment (a tuple of plain ints: the validation's fast path).
_VALID: dict[int, frozenset] = {}


def as_assignment(assignment, n: int) -> tuple[int, ...]:
    """Validate a finger assignment: a permutation of 0..n-1 (``assignment[i]`` = contact of finger i)."""
    valid = _VALID.get(n)
    if valid is None:
        valid = _VALID[n] = frozenset(permutations(range(n)))
    if type(assignment) is tuple and assignment in valid and all(type(v) is int for v in assignment):
        return assignment  # already a permutation of plain ints (what the tree passes)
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


def _angdiff(a: float, b: float, wraps: bool) -> float:
    d = a - b
    if wraps:
        d = (d + math.pi) % (2 * math.pi) - math.pi
    return abs(d)
