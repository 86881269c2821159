"""The three-finger closed form's batched evaluation compiled with numba: one call per batch of abductions.

:meth:`~grasp_ik_ros.robots.scara.closed_form.BatchEvaluation._spread_eval` in numpy runs the
closed form (:meth:`~.closed_form.BatchEvaluation._spread_core`), the margins and the arm
(:meth:`~.closed_form.BatchEvaluation._finish`) and the collision test
(:func:`~grasp_ik_ros.robots.scara.feasibility.collisions`) as about two hundred numpy calls on
arrays of a few hundred numbers; per-call cost, not arithmetic, is most of a scan's time. This
module runs the same formulas point by point in compiled code, statement for statement in the
numpy version's order (the same operands, the same association of sums, NaN propagated where
``np.minimum`` propagates it), so that the two give the same bits wherever the elementary functions
(``sin``, ``cos``, ``arccos``, ``arctan2``, ``hypot``) of numba and numpy agree, and rounding-level
differences otherwise (``test/robots/scara/test_compiled.py`` compares the two paths).

Only three-finger hands take this path (hands with more fingers keep numpy: they also need the
residuals of the extra fingers). numba is optional: :func:`enabled` is False when it is not
importable or when the environment variable ``GRASP_IK_NUMPY_SCAN`` is set (non-empty, not
``0``), and the numpy path runs. This module is imported only by the first batched evaluation
that can use it (nothing imports numba before); compiled functions are cached on disk
(``cache=True``: the first process compiles, about 4 s; later ones load the cache in about 0.3 s).
"""

from __future__ import annotations

import math
import os

import numpy as np

try:  # optional: the numpy path is the fallback
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None

#: Set (non-empty, not "0") to use the numpy closed-form evaluation even where numba is installed.
NUMPY_SWITCH = 'GRASP_IK_NUMPY_SCAN'

# the packed hand constants: per-finger (3,) blocks, then scalars
_ANGLE0, _GAIN, _PIVX, _PIVY, _OFFX, _OFFY, _XANG, _XGAIN, _SLO, _SHI, _ALO, _AHI = (3 * i for i in range(12))
_SCALARS = 36
_HAS_OFFSET, _COS_MU, _L1, _L2, _PALM_OFF, _HALF_W = (_SCALARS + i for i in range(6))


def enabled() -> bool:
    """True when the compiled evaluation is used (numba importable, not switched off)."""
    flag = os.environ.get(NUMPY_SWITCH, '')
    return numba is not None and flag in ('', '0')


if numba is not None:
    # error_model='numpy': a division by zero gives inf / NaN as in numpy (the numpy path relies on it)
    _jit = numba.njit(cache=True, nogil=True, fastmath=False, error_model='numpy')

    @_jit
    def _nmin(a, b):
        """``np.minimum`` of two floats: NaN when either is NaN."""
        if a != a or b != b:
            return math.nan
        return a if a <= b else b

    @_jit
    def _clip(x, lo, hi):
        """``np.clip`` of one float (NaN stays NaN)."""
        if x != x:
            return x
        y = lo if x < lo else x
        return hi if y > hi else y

    @_jit
    def _pair_hits(p0x, p0y, p1x, p1y, e0x, e0y, e1x, e1y, ex, ey):
        """:func:`~grasp_ik_ros.robots.scara.feasibility._pair_hits` of one segment / edge pair."""
        dx = p1x - p0x
        dy = p1y - p0y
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
        return (o1 * o2 <= 0) and (o3 * o4 <= 0) and ((o1 != 0) or (o2 != 0))

    @_jit
    def _segment_hits(ax, ay, bx, by, cols, box):
        """:func:`~grasp_ik_ros.robots.scara.feasibility.segments_hit_polygon` of one segment."""
        lox = min(ax, bx)
        hix = max(ax, bx)
        loy = min(ay, by)
        hiy = max(ay, by)
        if not (lox <= box[2] and hix >= box[0] and loy <= box[3] and hiy >= box[1]):
            return False
        k = cols.shape[1]
        for e in range(k):
            if lox <= cols[8, e] and hix >= cols[6, e] and loy <= cols[9, e] and hiy >= cols[7, e]:
                if _pair_hits(ax, ay, bx, by, cols[0, e], cols[1, e], cols[2, e], cols[3, e], cols[4, e], cols[5, e]):
                    return True
        if not (ax >= box[0] and ax <= box[2] and ay >= box[1] and ay <= box[3]):
            return False
        count = 0  # crossing number of the start point (points_in_polygon)
        for e in range(k):
            ya = cols[1, e]
            yb = cols[3, e]
            if (ya > ay) != (yb > ay):
                xint = cols[0, e] + (ay - ya) * cols[10, e]
                if ax < xint:
                    count += 1
        return (count & 1) == 1

    @_jit
    def _lines3(a, hp, dx, dy, bx, by, db):
        """:meth:`~.closed_form.BatchEvaluation._lines` at one abduction: directions, bases and ``d_i . b_i`` (3,)."""
        has_offset = hp[_HAS_OFFSET] != 0.0
        for i in range(3):
            ang = hp[_ANGLE0 + i] + hp[_GAIN + i] * a
            dx[i] = np.cos(ang)
            dy[i] = np.sin(ang)
            if has_offset:
                rot = hp[_GAIN + i] * a
                cr = np.cos(rot)
                sr = np.sin(rot)
                bx[i] = hp[_PIVX + i] + cr * hp[_OFFX + i] - sr * hp[_OFFY + i]
                by[i] = hp[_PIVY + i] + sr * hp[_OFFX + i] + cr * hp[_OFFY + i]
            else:
                bx[i] = hp[_PIVX + i]
                by[i] = hp[_PIVY + i]
            db[i] = dx[i] * bx[i] + dy[i] * by[i]

    @_jit
    def _poses3(lam, rows, slide, cxs, cys, nxs, nys, hp, ox, oy, lower, upper, cols, box, has_poly, want_q,
                q, margin, ok, theta):
        """The branches of a three-finger hand at parameters lam (K,) of assignment rows (K,).

        ``slide`` empty: the spread family, lam the abductions, (K, 4) branches ``2 * root + elbow``;
        else a sliding family (:mod:`~.parallel`) ``(abduction, palm angle, h, v_x, v_y, w_x, w_y)``,
        lam the slide offsets, the palm position ``h v + lam w`` (relative to the contacts'
        centroid), (K, 2) branches. Writes ``margin``, ``ok``, ``theta`` and, with ``want_q``, ``q``
        (K, B, m) as :meth:`~.closed_form.BatchEvaluation._finish` orders them, the same operations
        in the same order.
        """
        pi = math.pi
        two_pi = 2.0 * math.pi
        inf = math.inf
        nan = math.nan
        cos_mu = hp[_COS_MU]
        l1 = hp[_L1]
        l2 = hp[_L2]
        lp = hp[_PALM_OFF]
        half_w = hp[_HALF_W]
        m = lower.shape[0]
        dx = np.empty(3)
        dy = np.empty(3)
        bx = np.empty(3)
        by = np.empty(3)
        kv = np.empty(3)
        db = np.empty(3)
        cc = np.empty(3)
        ux = np.empty(3)
        uy = np.empty(3)
        rhs = np.empty(3)
        dwx = np.empty(3)
        dwy = np.empty(3)
        sl = np.empty(3)
        cx = np.empty(3)
        cy = np.empty(3)
        nx = np.empty(3)
        ny = np.empty(3)
        sliding = slide.shape[0] > 0
        nroots = 1 if sliding else 2
        # a sliding family: one abduction, one palm angle for every point
        s_th = s_ct = s_st = s_h = s_v0 = s_v1 = s_w0 = s_w1 = 0.0
        if sliding:
            _lines3(slide[0], hp, dx, dy, bx, by, db)
            s_th = slide[1]
            s_ct = np.cos(s_th)
            s_st = np.sin(s_th)
            s_h, s_v0, s_v1, s_w0, s_w1 = slide[2], slide[3], slide[4], slide[5], slide[6]
            for i in range(3):
                dwx[i] = s_ct * dx[i] - s_st * dy[i]
                dwy[i] = s_st * dx[i] + s_ct * dy[i]
        phi0 = dth = det = scale = exist = 0.0
        jj = kk = 0
        for p in range(lam.shape[0]):
            row = rows[p]
            for i in range(3):
                cx[i] = cxs[row, i]
                cy[i] = cys[row, i]
                nx[i] = nxs[row, i]
                ny[i] = nys[row, i]
            if sliding:
                a = slide[0]
            else:
                a = lam[p]
                _lines3(a, hp, dx, dy, bx, by, db)
                # _spread_core: the palm-angle roots of A cos + B sin + C = 0
                big_a = 0.0
                big_b = 0.0
                big_c = 0.0
                for i in range(3):
                    mx = -dy[i]
                    kv[i] = mx * bx[i] + dx[i] * by[i]
                    cc[i] = np.sin(hp[_XANG + i] + hp[_XGAIN + i] * a)
                    al = mx * cx[i] + dx[i] * cy[i]
                    be = mx * cy[i] - dx[i] * cx[i]
                    if i == 0:  # sum_last: the first term plus 0.0, then the others in order
                        big_a = cc[0] * al + 0.0
                        big_b = cc[0] * be + 0.0
                        big_c = cc[0] * kv[0] + 0.0
                    else:
                        big_a += cc[i] * al
                        big_b += cc[i] * be
                        big_c += cc[i] * kv[i]
                big_c = -big_c
                rho = np.hypot(big_a, big_b)
                piv = 0
                scale = abs(cc[0])
                for i in range(1, 3):
                    if abs(cc[i]) > scale:
                        piv = i
                        scale = abs(cc[i])
                det = cc[piv]
                ratio = -big_c / rho
                exist = (rho - abs(big_c)) / rho
                if not (scale > 1e-9):
                    exist = -inf
                phi0 = np.arctan2(big_b, big_a)
                ratio = _clip(ratio, -1.0, 1.0)
                dth = np.arccos(ratio)
                if ratio >= 1.0 - 1e-13:  # TANGENT_TOL
                    dth = 0.0
                if ratio <= 1e-13 - 1.0:
                    dth = pi
                jj = (piv + 1) % 3
                kk = (piv + 2) % 3
            for r in range(nroots):
                c0 = 2 * r
                if sliding:
                    th = s_th
                    ct = s_ct
                    st = s_st
                    tx = s_h * s_v0 + lam[p] * s_w0
                    ty = s_h * s_v1 + lam[p] * s_w1
                    exist_m = inf
                    extra_ok = True
                else:
                    th = phi0 + dth if r == 0 else phi0 - dth
                    ct = np.cos(th)
                    st = np.sin(th)
                    for i in range(3):
                        ux[i] = -(ct * dy[i] + st * dx[i])
                        uy[i] = ct * dx[i] - st * dy[i]
                        rhs[i] = ux[i] * cx[i] + uy[i] * cy[i] - kv[i]
                    tx = (rhs[jj] * uy[kk] - rhs[kk] * uy[jj]) / det
                    ty = (ux[jj] * rhs[kk] - ux[kk] * rhs[jj]) / det
                    good = np.isfinite(tx) and np.isfinite(ty) and scale > 1e-9
                    extra_ok = True
                    if good:
                        exist_m = exist
                        for i in range(3):
                            res = ux[i] * tx + uy[i] * ty - rhs[i]
                            if not np.isfinite(res) or not (abs(res) <= 1e-10):  # RESIDUAL_TOL
                                extra_ok = False
                    else:
                        exist_m = -inf
                        tx = 0.0
                        ty = 0.0
                        extra_ok = False
                    for i in range(3):  # world closing directions (uy, -ux)
                        dwx[i] = uy[i]
                        dwy[i] = -ux[i]
                # _finish of this palm pose: branches c0 (elbow up) and c0 + 1
                # slides, stroke and friction margins
                m_sl = inf
                m_fr = inf
                for i in range(3):
                    s = dwx[i] * (cx[i] - tx) + dwy[i] * (cy[i] - ty) - db[i]
                    sl[i] = s
                    v = _nmin(s - hp[_SLO + i], hp[_SHI + i] - s)
                    f = -(dwx[i] * nx[i] + dwy[i] * ny[i])
                    if i == 0:
                        m_sl = v
                        m_fr = f
                    else:
                        m_sl = _nmin(m_sl, v)
                        m_fr = _nmin(m_fr, f)
                m_fr = m_fr - cos_mu
                m_hand = _nmin(_nmin(m_sl, m_fr), exist_m)
                if not np.isfinite(m_hand):
                    m_hand = -inf
                if want_q:
                    for b in range(2):
                        for t in range(3):
                            q[p, c0 + b, t] = nan
                if m_hand > -0.05:  # the arm: the wrist point, two postures (elbow up: elbow < 0)
                    wx = tx + (ox - lp * ct)
                    wy = ty + (oy - lp * st)
                    ce = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
                    m_reach = 1.0 - abs(ce)
                    e = np.arccos(_clip(ce, -1.0, 1.0))
                    base_ang = np.arctan2(wy, wx)
                    off = np.arctan2(l2 * np.sin(e), l1 + l2 * np.cos(e))
                    hr = _nmin(m_hand, m_reach)
                    for b in range(2):
                        if b == 0:
                            s_ = base_ang + off
                            e_ = -e
                        else:
                            s_ = base_ang - off
                            e_ = e
                        s_ = (s_ + pi) % two_pi - pi
                        w_ = (th - s_ - e_ + pi) % two_pi - pi
                        m_arm = _nmin(_nmin(_nmin(s_ - hp[_ALO], hp[_AHI] - s_),
                                            _nmin(e_ - hp[_ALO + 1], hp[_AHI + 1] - e_)),
                                      _nmin(w_ - hp[_ALO + 2], hp[_AHI + 2] - w_))
                        margin[p, c0 + b] = _nmin(hr, m_arm)
                        if want_q:
                            q[p, c0 + b, 0] = s_
                            q[p, c0 + b, 1] = e_
                            q[p, c0 + b, 2] = w_
                else:
                    margin[p, c0] = m_hand
                    margin[p, c0 + 1] = m_hand
                for b in range(2):
                    ok[p, c0 + b] = margin[p, c0 + b] >= -1e-12 and extra_ok
                    theta[p, c0 + b] = th
                if has_poly and (ok[p, c0] or ok[p, c0 + 1]):
                    # collisions: the finger bodies (base to 1e-6 before the tip) and the palm plate
                    t_x = tx + ox
                    t_y = ty + oy
                    hit = False
                    for i in range(3):
                        bwx = ct * bx[i] - st * by[i] + t_x
                        bwy = st * bx[i] + ct * by[i] + t_y
                        tip_x = bwx + sl[i] * dwx[i]
                        tip_y = bwy + sl[i] * dwy[i]
                        length = ((tip_x - bwx) * dwx[i] + 0.0) + (tip_y - bwy) * dwy[i]
                        if length > 1e-6 and _segment_hits(bwx, bwy, tip_x - 1e-6 * dwx[i], tip_y - 1e-6 * dwy[i],
                                                           cols, box):
                            hit = True
                            break
                    if not hit:
                        c = np.cos(th)
                        s = np.sin(th)
                        hit = _segment_hits(t_x + half_w * s, t_y + -half_w * c, t_x + -half_w * s, t_y + half_w * c,
                                            cols, box)
                    if hit:
                        ok[p, c0] = False
                        ok[p, c0 + 1] = False
                if want_q:
                    for b in range(2):
                        q[p, c0 + b, 3] = a
                        for i in range(3):
                            q[p, c0 + b, 4 + i] = sl[i]
                        if ok[p, c0 + b]:
                            for t in range(m):
                                q[p, c0 + b, t] = _clip(q[p, c0 + b, t], lower[t], upper[t])












    @_jit
    def _two_prod(a, b):
        """``(a * b, its rounding error)`` exactly (Dekker's product; no fused multiply-add needed)."""
        prod = a * b
        c = 134217729.0 * a
        ah = c - (c - a)
        al = a - ah
        c = 134217729.0 * b
        bh = c - (c - b)
        bl = b - bh
        return prod, ((ah * bh - prod) + ah * bl + al * bh) + al * bl

    @_jit
    def py_hypot(x, y):
        """CPython's ``math.hypot`` of two floats (``vector_norm`` of mathmodule.c), bit for bit for normal numbers.

        The plain-float path (:mod:`~.single_point`) uses ``math.hypot``, which differs from the C
        library's ``hypot`` (numpy's) in the last bit now and then; the compiled refinement repeats it.
        """
        x = abs(x)
        y = abs(y)
        found_nan = x != x or y != y
        mx = 0.0
        if x > mx:
            mx = x
        if y > mx:
            mx = y
        if math.isinf(mx):
            return mx
        if found_nan:
            return math.nan
        if mx == 0.0:
            return mx
        post = 1.0
        if math.frexp(mx)[1] < -1023:  # subnormal: convert to normals first
            dbl_min = 2.2250738585072014e-308
            x /= dbl_min
            y /= dbl_min
            mx /= dbl_min
            post = dbl_min
        scale = math.ldexp(1.0, -math.frexp(mx)[1])
        csum = 1.0
        frac1 = 0.0
        frac2 = 0.0
        for v in (x, y):
            v *= scale
            hi, lo = _two_prod(v, v)
            total = csum + hi
            frac2 += (csum - total) + hi
            csum = total
            frac1 += lo
        h = math.sqrt(csum - 1.0 + (frac1 + frac2))
        hi, lo = _two_prod(-h, h)
        total = csum + hi
        frac2 += (csum - total) + hi
        csum = total
        frac1 += lo
        v = csum - 1.0 + (frac1 + frac2)
        h += v / (2.0 * h)
        return post * (h / scale)

    @_jit
    def _pmin(a, b):
        """Python's ``min(a, b)``: ``b`` only when ``b < a``."""
        return b if b < a else a

    @_jit
    def _point_probe(row, x, root, elbow, cxs, cys, nxs, nys, hp, ox, oy, cols, box, has_poly):
        """``(ok, margin)`` of spread branch ``2 * root + elbow`` at abduction x, as ``_point3`` gives it.

        The same operations in the same order as the plain-float path (``math.hypot`` included:
        :func:`py_hypot`), the collision test exact.
        """
        pi = math.pi
        two_pi = 2.0 * math.pi
        inf = math.inf
        cx0, cx1, cx2 = cxs[row, 0], cxs[row, 1], cxs[row, 2]
        cy0, cy1, cy2 = cys[row, 0], cys[row, 1], cys[row, 2]
        nx0, nx1, nx2 = nxs[row, 0], nxs[row, 1], nxs[row, 2]
        ny0, ny1, ny2 = nys[row, 0], nys[row, 1], nys[row, 2]
        dx0 = math.cos(hp[_ANGLE0] + hp[_GAIN] * x)
        dy0 = math.sin(hp[_ANGLE0] + hp[_GAIN] * x)
        dx1 = math.cos(hp[_ANGLE0 + 1] + hp[_GAIN + 1] * x)
        dy1 = math.sin(hp[_ANGLE0 + 1] + hp[_GAIN + 1] * x)
        dx2 = math.cos(hp[_ANGLE0 + 2] + hp[_GAIN + 2] * x)
        dy2 = math.sin(hp[_ANGLE0 + 2] + hp[_GAIN + 2] * x)
        if hp[_HAS_OFFSET] != 0.0:
            c_ = math.cos(hp[_GAIN] * x)
            s_ = math.sin(hp[_GAIN] * x)
            bx0, by0 = hp[_PIVX] + c_ * hp[_OFFX] - s_ * hp[_OFFY], hp[_PIVY] + s_ * hp[_OFFX] + c_ * hp[_OFFY]
            c_ = math.cos(hp[_GAIN + 1] * x)
            s_ = math.sin(hp[_GAIN + 1] * x)
            bx1 = hp[_PIVX + 1] + c_ * hp[_OFFX + 1] - s_ * hp[_OFFY + 1]
            by1 = hp[_PIVY + 1] + s_ * hp[_OFFX + 1] + c_ * hp[_OFFY + 1]
            c_ = math.cos(hp[_GAIN + 2] * x)
            s_ = math.sin(hp[_GAIN + 2] * x)
            bx2 = hp[_PIVX + 2] + c_ * hp[_OFFX + 2] - s_ * hp[_OFFY + 2]
            by2 = hp[_PIVY + 2] + s_ * hp[_OFFX + 2] + c_ * hp[_OFFY + 2]
        else:
            bx0, by0, bx1, by1, bx2, by2 = hp[_PIVX], hp[_PIVY], hp[_PIVX + 1], hp[_PIVY + 1], hp[_PIVX + 2], \
                hp[_PIVY + 2]
        kv0, kv1, kv2 = -dy0 * bx0 + dx0 * by0, -dy1 * bx1 + dx1 * by1, -dy2 * bx2 + dx2 * by2
        db0, db1, db2 = dx0 * bx0 + dy0 * by0, dx1 * bx1 + dy1 * by1, dx2 * bx2 + dy2 * by2
        c0 = math.sin(hp[_XANG] + hp[_XGAIN] * x)
        c1 = math.sin(hp[_XANG + 1] + hp[_XGAIN + 1] * x)
        c2 = math.sin(hp[_XANG + 2] + hp[_XGAIN + 2] * x)
        big_a = c0 * (-dy0 * cx0 + dx0 * cy0) + c1 * (-dy1 * cx1 + dx1 * cy1) + c2 * (-dy2 * cx2 + dx2 * cy2)
        big_b = c0 * (-dy0 * cy0 - dx0 * cx0) + c1 * (-dy1 * cy1 - dx1 * cx1) + c2 * (-dy2 * cy2 - dx2 * cx2)
        big_c = -(c0 * kv0 + c1 * kv1 + c2 * kv2)
        rho = py_hypot(big_a, big_b)
        e0, e1, e2 = abs(c0), abs(c1), abs(c2)
        if e0 >= e1 and e0 >= e2:
            piv, scale, det = 0, e0, c0
        elif e1 >= e2:
            piv, scale, det = 1, e1, c1
        else:
            piv, scale, det = 2, e2, c2
        # _palm_roots
        if rho != 0.0:
            ratio = -big_c / rho
            exist = (rho - abs(big_c)) / rho
        elif big_c == 0.0:
            ratio = math.nan
            exist = math.nan
        else:
            ratio = -inf if big_c > 0 else inf
            exist = -inf
        if not scale > 1e-9:
            exist = -inf
        phi0 = math.atan2(big_b, big_a)
        if ratio == ratio:
            ratio = 1.0 if ratio > 1.0 else (-1.0 if ratio < -1.0 else ratio)
        if ratio >= 1.0 - 1e-13:
            dth = 0.0
        elif ratio <= 1e-13 - 1.0:
            dth = pi
        else:
            dth = math.acos(ratio) if ratio == ratio else math.nan
        th = phi0 + dth if root == 0 else phi0 - dth
        ct = math.cos(th)
        st = math.sin(th)
        ux0, ux1, ux2 = -(ct * dy0 + st * dx0), -(ct * dy1 + st * dx1), -(ct * dy2 + st * dx2)
        uy0, uy1, uy2 = ct * dx0 - st * dy0, ct * dx1 - st * dy1, ct * dx2 - st * dy2
        rh0, rh1, rh2 = ux0 * cx0 + uy0 * cy0 - kv0, ux1 * cx1 + uy1 * cy1 - kv1, ux2 * cx2 + uy2 * cy2 - kv2
        tx = math.nan
        ty = math.nan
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
        if math.isfinite(tx) and math.isfinite(ty) and scale > 1e-9:
            q0_, q1_, q2_ = ux0 * tx + uy0 * ty - rh0, ux1 * tx + uy1 * ty - rh1, ux2 * tx + uy2 * ty - rh2
            extra_ok = abs(q0_) <= 1e-10 and abs(q1_) <= 1e-10 and abs(q2_) <= 1e-10
            exist_m = exist
        else:
            tx = 0.0
            ty = 0.0
            extra_ok = False
            exist_m = -inf
        s0 = uy0 * (cx0 - tx) + (-ux0) * (cy0 - ty) - db0
        s1 = uy1 * (cx1 - tx) + (-ux1) * (cy1 - ty) - db1
        s2 = uy2 * (cx2 - tx) + (-ux2) * (cy2 - ty) - db2
        m_sl = _pmin(_pmin(_pmin(_pmin(_pmin(s0 - hp[_SLO], hp[_SHI] - s0), s1 - hp[_SLO + 1]), hp[_SHI + 1] - s1),
                           s2 - hp[_SLO + 2]), hp[_SHI + 2] - s2)
        m_fr = _pmin(_pmin(-(uy0 * nx0 + (-ux0) * ny0), -(uy1 * nx1 + (-ux1) * ny1)),
                     -(uy2 * nx2 + (-ux2) * ny2)) - hp[_COS_MU]
        m_hand = m_sl if m_sl < m_fr else m_fr
        m_hand = m_hand if m_hand < exist_m else exist_m
        if not (math.isfinite(m_hand) and s0 == s0 and s1 == s1 and s2 == s2 and m_fr == m_fr and exist_m == exist_m):
            m_hand = -inf
        if not m_hand > -0.05:
            return False, m_hand
        l1 = hp[_L1]
        l2 = hp[_L2]
        lp = hp[_PALM_OFF]
        wx = tx + (ox - lp * ct)
        wy = ty + (oy - lp * st)
        ce = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        e = math.acos(1.0 if ce > 1.0 else (-1.0 if ce < -1.0 else ce))
        m_reach = 1.0 - abs(ce)
        base = math.atan2(wy, wx)
        off = math.atan2(l2 * math.sin(e), l1 + l2 * math.cos(e))
        hr = m_hand if m_hand < m_reach else m_reach
        ok_b = False
        mg_b = 0.0
        any_ok = False
        for b in range(2):
            if b == 0:
                sh = base + off
                el = -e
            else:
                sh = base - off
                el = e
            sh = (sh + pi) % two_pi - pi
            wr = (th - sh - el + pi) % two_pi - pi
            m_arm = _pmin(_pmin(sh - hp[_ALO], hp[_AHI] - sh), _pmin(el - hp[_ALO + 1], hp[_AHI + 1] - el))
            m_arm = _pmin(m_arm, _pmin(wr - hp[_ALO + 2], hp[_AHI + 2] - wr))
            mg = hr if hr < m_arm else m_arm
            okk = mg >= -1e-12 and extra_ok
            any_ok = any_ok or okk
            if b == elbow:
                ok_b = okk
                mg_b = mg
        if has_poly and any_ok:  # pose_collides
            t_x = tx + ox
            t_y = ty + oy
            w = hp[_HALF_W]
            c = np.cos(th)
            s = np.sin(th)
            hit = _segment_hits(t_x + w * s, t_y - w * c, t_x - w * s, t_y + w * c, cols, box)
            if not hit:
                for i in range(3):
                    if i == 0:
                        bx, by, dx, dy, sl = bx0, by0, dx0, dy0, s0
                    elif i == 1:
                        bx, by, dx, dy, sl = bx1, by1, dx1, dy1, s1
                    else:
                        bx, by, dx, dy, sl = bx2, by2, dx2, dy2, s2
                    bwx = ct * bx - st * by + t_x
                    bwy = st * bx + ct * by + t_y
                    dwx = ct * dx - st * dy
                    dwy = st * dx + ct * dy
                    tip_x = bwx + sl * dwx
                    tip_y = bwy + sl * dwy
                    if (tip_x - bwx) * dwx + (tip_y - bwy) * dwy > 1e-6 and _segment_hits(
                            bwx, bwy, tip_x - 1e-6 * dwx, tip_y - 1e-6 * dwy, cols, box):
                        hit = True
                        break
            if hit:
                ok_b = False
        return ok_b, mg_b

    @_jit
    def _refine3(brackets, cxs, cys, nxs, nys, hp, ox, oy, cols, box, has_poly, xtol, iters, edges):
        """:func:`~.branch_scan._refine` of spread brackets ``(row, branch, good, bad, margin_good, margin_bad)``.

        Each probe is :func:`_point_probe` (the exact one, collisions included). Writes the edges
        (the ok ends); returns the number of probes.
        """
        half = 0.5 * xtol
        probes = 0
        for k in range(brackets.shape[0]):
            row = int(brackets[k, 0])
            b = int(brackets[k, 1])
            good, bad, mg, mb = brackets[k, 2], brackets[k, 3], brackets[k, 4], brackets[k, 5]
            side = 0
            prev0 = prev1 = 2.0 * abs(bad - good)
            have_last = have_cur = False
            last_x = last_m = cur_x = cur_m = 0.0
            stepped = False
            for _ in range(iters):
                w = abs(bad - good)
                if w <= xtol:
                    break
                direction = 1.0 if bad > good else -1.0
                found = False
                x = 0.0
                smooth = math.isfinite(mg) and math.isfinite(mb) and mg >= 0.0 and mb < 0.0
                if smooth and not (stepped and side == 1) and (w <= 0.5 * prev0 or mg * w < half * (mg - mb)):
                    if have_last and have_cur and cur_m != last_m:
                        xs = cur_x - cur_m * (cur_x - last_x) / (cur_m - last_m)
                        if (good < xs and xs < bad) or (bad < xs and xs < good):
                            x = xs
                            found = True
                    if not found:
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
                o, m = _point_probe(row, x, b >> 1, b & 1, cxs, cys, nxs, nys, hp, ox, oy, cols, box, has_poly)
                probes += 1
                if o:
                    good = x
                    mg = 0.0 if 0.0 > m else m  # max(m, 0.0)
                    if side == 1:
                        mb *= 0.5
                    side = 1
                    have_last, last_x, last_m = have_cur, cur_x, cur_m
                    have_cur, cur_x, cur_m = True, x, mg
                else:
                    bad = x
                    mb = m if m < 0 else math.nan
                    if side == -1:
                        mg *= 0.5
                    side = -1
                    have_last, last_x, last_m = have_cur, cur_x, cur_m
                    have_cur, cur_x, cur_m = m < 0.0, x, m
            edges[k] = good
        return probes

def pack_hand(hand, cos_mu: float, palm_half_width: float) -> np.ndarray:
    """The hand constants of a three-finger :class:`~.closed_form.HandConstants` as one float array."""
    blocks = [hand.angle0, hand.gain, hand.pivot_x, hand.pivot_y, hand.offset_x, hand.offset_y, hand.cross_angle,
              hand.cross_gain, hand.slide_lo, hand.slide_hi, hand.arm_lo, hand.arm_hi]
    scalars = [1.0 if hand.has_offset else 0.0, cos_mu, hand.l1, hand.l2, hand.palm_offset, palm_half_width]
    return np.ascontiguousarray(np.concatenate([np.asarray(b, dtype=float).reshape(3) for b in blocks] + [scalars]))


def pack_polygon(poly) -> tuple[np.ndarray, np.ndarray]:
    """The columns (11, k) and the padded box (4,) of a :class:`~.feasibility.PolygonEdges` (cached on it)."""
    if poly.packed is None:
        poly.packed = (np.ascontiguousarray(np.stack(poly.cols)), np.array(poly.box, dtype=float))
    return poly.packed


_NO_POLY = (np.zeros((11, 0)), np.zeros(4))
_SPREAD = np.zeros(0)  # the slide argument of the spread family


def spread3(lam: np.ndarray, rows: np.ndarray, cxs, cys, nxs, nys, hp: np.ndarray, ox: float, oy: float,
            lower: np.ndarray, upper: np.ndarray, poly, want_q: bool):
    """Run the compiled evaluation; returns ``(q (K, 4, m) or None, margin (K, 4), ok (K, 4), theta (K, 4))``."""
    kk = lam.shape[0]
    m = lower.shape[0]
    q = np.empty((kk, 4, m)) if want_q else np.empty((0, 4, m))
    margin = np.empty((kk, 4))
    ok = np.empty((kk, 4), dtype=np.bool_)
    theta = np.empty((kk, 4))
    cols, box = pack_polygon(poly) if poly is not None else _NO_POLY
    _poses3(np.ascontiguousarray(lam, dtype=float), np.ascontiguousarray(rows, dtype=np.int64), _SPREAD, cxs, cys, nxs,
            nys, hp, float(ox), float(oy), lower, upper, cols, box, poly is not None, bool(want_q), q, margin, ok,
            theta)
    return (q if want_q else None), margin, ok, theta


def slide3(lam: np.ndarray, row: int, a_par: float, th: float, h: float, v, w, cxs, cys, nxs, nys, hp: np.ndarray,
           ox: float, oy: float, lower: np.ndarray, upper: np.ndarray, poly, want_q: bool = True):
    """Run the compiled sliding family; returns ``(q (K, 2, m) or None, margin (K, 2), ok (K, 2), theta (K, 2))``."""
    kk = lam.shape[0]
    m = lower.shape[0]
    q = np.empty((kk, 2, m)) if want_q else np.empty((0, 2, m))
    margin = np.empty((kk, 2))
    ok = np.empty((kk, 2), dtype=np.bool_)
    theta = np.empty((kk, 2))
    cols, box = pack_polygon(poly) if poly is not None else _NO_POLY
    slide = np.array([a_par, th, h, v[0], v[1], w[0], w[1]], dtype=float)
    _poses3(np.ascontiguousarray(lam, dtype=float), np.full(kk, row, dtype=np.int64), slide, cxs, cys, nxs, nys, hp,
            float(ox), float(oy), lower, upper, cols, box, poly is not None, bool(want_q), q, margin, ok, theta)
    return (q if want_q else None), margin, ok, theta


def refine3(brackets: list, rows: np.ndarray, cxs, cys, nxs, nys, hp: np.ndarray, ox: float, oy: float, poly,
            xtol: float, iters: int = 200) -> tuple[list, int]:
    """:func:`~.branch_scan._refine` of spread brackets ``(owner, b, good, bad, mg, mb)`` in one compiled call.

    ``rows[owner]`` is the owner's assignment row. Returns ``((owner, b, edge, kind) per bracket, probes)``.
    """
    if not brackets:
        return [], 0
    arr = np.array([(rows[o], b, g, bd, mg, mb) for o, b, g, bd, mg, mb in brackets], dtype=float)
    edges = np.empty(len(brackets))
    cols, box = pack_polygon(poly) if poly is not None else _NO_POLY
    probes = _refine3(arr, cxs, cys, nxs, nys, hp, float(ox), float(oy), cols, box, poly is not None, float(xtol),
                      int(iters), edges)
    out = [(o, b, e, 'end' if float(g) < float(bd) else 'start')
           for (o, b, g, bd, _mg, _mb), e in zip(brackets, edges.tolist())]
    return out, int(probes)
