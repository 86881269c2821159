"""The closed form at one abduction in plain floats: the refinement's and the tree's single points.

:class:`PointEvaluation` (a part of :class:`~grasp_ik_ros.robots.scara.partial_ik.ContactIK`)
computes what :class:`~grasp_ik_ros.robots.scara.closed_form.BatchEvaluation` computes, the
same formulas in the same order, without numpy: for one point numpy's per-call overhead
dominates. ``_point3`` is the three-finger hand unrolled, ``_point_general`` any hand;
``test_kinematics`` checks that the paths agree with the batch. Results are cached per
(assignment row, abduction, palm-angle root).
"""

from __future__ import annotations

import math

import numpy as np

from grasp_ik_ros.robots.scara.closed_form import EQUALITY_TOL, RESIDUAL_TOL, SPREAD_BRANCHES, TANGENT_TOL, Evaluation
from grasp_ik_ros.robots.scara.feasibility import pose_collides, poses_collide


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


class PointEvaluation:
    """The spread branches at single abductions in plain floats (a part of ``ContactIK``).

    Reads the :class:`~grasp_ik_ros.robots.scara.partial_ik.ContactIK` state: ``hand``,
    ``robot``, ``ik``, the contacts per assignment row ``_rowc`` (relative to their centroid
    ``_ox, _oy``), ``contour`` and ``_poly``; caches in ``_points``; counts ``evaluations``.
    """

    def _points_eval(self, lam, rows):
        """:meth:`_spread_eval` of a few points through the (cached) single-point evaluation."""
        pts = [self._spread_point(int(r), float(x)) for x, r in zip(lam, np.broadcast_to(rows, lam.shape))]
        k, nb = len(pts), SPREAD_BRANCHES
        ev = Evaluation(np.array([p[0] for p in pts], dtype=float).reshape(k, nb, -1),
                        np.array([p[1] for p in pts], dtype=float).reshape(k, nb),
                        np.array([p[2] for p in pts], dtype=bool).reshape(k, nb),
                        np.array([p[3] for p in pts], dtype=float).reshape(k, nb))
        if self.hand.n_fingers > 3:
            ev.extra = np.array([p[4] for p in pts], dtype=float).reshape(k, nb, self.hand.n_fingers - 3)
        return ev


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
        ex = (r0[4] + r1[4]) if self.hand.n_fingers > 3 else None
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

    def _root_point_deferred(self, row: int, x: float, root: int, pending: dict):
        """:meth:`_root_point` with the collision test left to :meth:`_settle` (three-finger hands).

        A result that needs no collision test is exact and cached as usual; one that does is
        returned as if the pose were collision-free and kept in ``pending`` until it is settled.
        """
        x = float(x)
        key = (row, x, root)
        hit = self._points.get(key)
        if hit is None:
            wait = pending.get(key)
            if wait is not None:
                return wait[0]
            if self.hand.n_fingers != 3:
                return self._root_point(row, x, root)
            hit = self._point3(row, x, (root,), defer=pending)[0]
            if key not in pending:
                self._points[key] = hit
        return hit

    def _settle(self, pending: dict) -> set:
        """Test the pending poses of :meth:`_root_point_deferred` at once; cache the exact results.

        Returns:
            The keys ``(row, x, root)`` whose pose collides (their provisional result was wrong).
        """
        if not pending:
            return set()
        keys = list(pending)
        hits = poses_collide(self.robot.palm_half_width, self._poly, [pending[k][1] for k in keys])
        wrong = set()
        for key, hit in zip(keys, hits):
            free, _pose, colliding = pending[key]
            self._points[key] = colliding if hit else free
            if hit:
                wrong.add(key)
        pending.clear()
        return wrong

    def _point_scalar(self, row: int, x: float, roots=(0, 1)):
        """The spread evaluation of :meth:`_spread_core` and :meth:`_finish` for one point, in plain floats.

        The same formulas in the same order (numpy's per-call overhead dominates single points);
        ``test_kinematics`` checks that both agree.

        Returns:
            Per requested palm-angle root: (q: 2 rows, margin (2,), ok (2,), theta (2,), extra or None),
            the two elbow postures (up, down).
        """
        if self.hand.n_fingers == 3:
            return self._point3(row, x, roots)
        return self._point_general(row, x, roots)

    def _point_general(self, row: int, x: float, roots=(0, 1)):
        """:meth:`_point_scalar` for any number of fingers."""
        self.evaluations += 1
        hand = self.hand
        cos, sin = math.cos, math.sin
        nan, inf = math.nan, math.inf
        cx, cy, nx, ny = self._rowc[row]
        n = hand.n_fingers
        dxs, dys, bxs, bys, kvs, dbs, als, bes = [], [], [], [], [], [], [], []
        for i, (ang0, gain, px, py, ofx, ofy) in enumerate(hand.fingers_f):
            ang = ang0 + gain * x
            dx, dy = cos(ang), sin(ang)
            if hand.has_offset:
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
        dang, dgain = hand.cross_angle_f, hand.cross_gain_f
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
        lo_s, hi_s = hand.slide_lo_f, hand.slide_hi_f
        cos_mu = self.ik.cos_mu
        l1, l2, lp = hand.l1, hand.l2, hand.palm_offset
        alo, ahi = hand.arm_lo_f, hand.arm_hi_f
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
            m_hand = m_sl if m_sl < m_fr else m_fr
            m_hand = m_hand if m_hand < exist_m else exist_m
            if not (math.isfinite(m_hand) and m_sl == m_sl and m_fr == m_fr and exist_m == exist_m):
                m_hand = -inf
            if m_hand > -0.05:
                m_reach, e, base, off = _arm_point(tx + (self._ox - lp * ct), ty + (self._oy - lp * st), l1, l2)
                hr = m_hand if m_hand < m_reach else m_reach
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
                    margins.append(m_hand)
                    oks.append(False)
            thetas += [th, th]
            if n > 3:
                ex = resid[3:] if (exist_m == exist_m and exist_m != -inf and exist_m >= -1e-12) else [nan] * (n - 3)
                extras += [ex, ex]
            if self.contour is not None and any(oks) and pose_collides(
                    self.robot.palm_half_width, self._poly, th, tx + self._ox, ty + self._oy, slides,
                    dxs, dys, bxs, bys):
                oks = [False, False]
            lo_q, hi_q = hand.lower_f, hand.upper_f
            for b in range(2):
                if oks[b]:
                    qs[b] = [lo_q[t] if v < lo_q[t] else (hi_q[t] if v > hi_q[t] else v) for t, v in enumerate(qs[b])]
            out.append((qs, margins, oks, thetas, (extras if n > 3 else None)))
        return out

    def _point3(self, row: int, x: float, roots, defer: dict | None = None):
        """:meth:`_point_scalar` unrolled for three fingers (the same operations in the same order).

        With ``defer`` (a dict), a pose that needs the collision test is not tested: its result is
        returned as if it were collision-free and put in ``defer`` under ``(row, x, root)`` with the
        pose and the result if it collides (:meth:`_settle` decides them all in one test).
        """
        self.evaluations += 1
        hand = self.hand
        cos, sin, isfinite = math.cos, math.sin, math.isfinite
        inf = math.inf
        (cx0, cx1, cx2), (cy0, cy1, cy2), (nx0, nx1, nx2), (ny0, ny1, ny2) = self._rowc[row]
        (a00, g0, px0, py0, ox0, oy0), (a01, g1, px1, py1, ox1, oy1), (a02, g2, px2, py2, ox2, oy2) = hand.fingers_f
        an0, an1, an2 = a00 + g0 * x, a01 + g1 * x, a02 + g2 * x
        dx0, dy0, dx1, dy1, dx2, dy2 = cos(an0), sin(an0), cos(an1), sin(an1), cos(an2), sin(an2)
        if hand.has_offset:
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
        dang, dgain = hand.cross_angle_f, hand.cross_gain_f
        c0, c1, c2 = sin(dang[0] + dgain[0] * x), sin(dang[1] + dgain[1] * x), sin(dang[2] + dgain[2] * x)
        big_a = c0 * (-dy0 * cx0 + dx0 * cy0) + c1 * (-dy1 * cx1 + dx1 * cy1) + c2 * (-dy2 * cx2 + dx2 * cy2)
        big_b = c0 * (-dy0 * cy0 - dx0 * cx0) + c1 * (-dy1 * cy1 - dx1 * cx1) + c2 * (-dy2 * cy2 - dx2 * cx2)
        big_c = -(c0 * kv0 + c1 * kv1 + c2 * kv2)
        rho = math.hypot(big_a, big_b)
        e0, e1, e2 = abs(c0), abs(c1), abs(c2)
        piv = 0 if (e0 >= e1 and e0 >= e2) else (1 if e1 >= e2 else 2)
        scale, det = ((e0, c0), (e1, c1), (e2, c2))[piv]
        phi0, dth, exist = _palm_roots(big_a, big_b, big_c, rho, scale)
        lo0, lo1, lo2 = hand.slide_lo_f
        hi0, hi1, hi2 = hand.slide_hi_f
        cos_mu = self.ik.cos_mu
        l1, l2, lp = hand.l1, hand.l2, hand.palm_offset
        (alo0, alo1, alo2), (ahi0, ahi1, ahi2) = hand.arm_lo_f, hand.arm_hi_f
        pi, two_pi = math.pi, 2.0 * math.pi
        lo_q, hi_q = hand.lower_f, hand.upper_f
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
            m_hand = m_sl if m_sl < m_fr else m_fr
            m_hand = m_hand if m_hand < exist_m else exist_m
            if not (isfinite(m_hand) and s0 == s0 and s1 == s1 and s2 == s2 and m_fr == m_fr and exist_m == exist_m):
                m_hand = -inf
            if m_hand > -0.05:
                m_reach, e, base, off = _arm_point(tx + (self._ox - lp * ct), ty + (self._oy - lp * st), l1, l2)
                hr = m_hand if m_hand < m_reach else m_reach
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
                pose = None
                if self.contour is not None and (oks[0] or oks[1]):
                    pose = (th, tx + self._ox, ty + self._oy, [s0, s1, s2], [dx0, dx1, dx2], [dy0, dy1, dy2],
                            [bx0, bx1, bx2], [by0, by1, by2])
                    if defer is None and pose_collides(self.robot.palm_half_width, self._poly, *pose):
                        oks = [False, False]
                        pose = None
                if pose is not None and defer is not None:  # the answer if the pose collides, for later
                    colliding = ([list(qs[0]), list(qs[1])], list(margins), [False, False], [th, th], None)
                for b in (0, 1):
                    if oks[b]:
                        qs[b] = [lo_q[t] if v < lo_q[t] else (hi_q[t] if v > hi_q[t] else v)
                                 for t, v in enumerate(qs[b])]
                if pose is not None and defer is not None:
                    defer[(row, x, root)] = ((qs, margins, oks, [th, th], None), pose, colliding)
            else:
                nan = math.nan
                qs = [[nan, nan, nan, x, s0, s1, s2], [nan, nan, nan, x, s0, s1, s2]]
                margins = [m_hand, m_hand]
                oks = [False, False]
            out.append((qs, margins, oks, [th, th], None))
        return out

