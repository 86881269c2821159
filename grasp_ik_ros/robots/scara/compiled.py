"""The SCARA's scan compiled with numba: the batched closed form, the transitions, the friction pre-check.

:meth:`~grasp_ik_ros.robots.scara.closed_form.BatchEvaluation._spread_eval` in numpy runs the
closed form (:meth:`~.closed_form.BatchEvaluation._spread_core`), the margins and the arm
(:meth:`~.closed_form.BatchEvaluation._finish`) and the collision test
(:func:`~grasp_ik_ros.robots.scara.feasibility.collisions`) as about two hundred numpy calls on
arrays of a few hundred numbers; per-call cost, not arithmetic, is most of a scan's time. This
module runs the same formulas point by point in compiled code (:func:`spread3`; the sliding
families of :mod:`~.parallel` through the same kernel, :func:`slide3`), statement for statement
in the numpy version's order (the same operands, the same association of sums, NaN propagated
where ``np.minimum`` propagates it), so that the two give the same bits wherever the elementary
functions (``sin``, ``cos``, ``arccos``, ``arctan2``, ``hypot``) of numba and numpy agree (they do
on this project's machines; rounding-level differences otherwise). Likewise
:func:`transitions` (:func:`~.branch_scan._transitions`) and :func:`friction_possible`
(:func:`~.feasibility.friction_possible`); the edge refinement is in :mod:`~.compiled_refine`.
``test/robots/scara/test_compiled.py`` compares the paths.

The closed form takes this path for three-finger hands only (hands with more fingers keep numpy:
they also need the residuals of the extra fingers). numba is optional: :func:`enabled` is False
when it is not importable or when the environment variable ``GRASP_IK_NUMPY_SCAN`` is set
(non-empty, not ``0``), and the numpy path runs (the switch is read on every scan). This module is
imported when the SCARA's partial IK is made (:func:`warm_up`, through
:func:`~.closed_form.compiled_kernel`: the solver's construction; importing the package or
building the robot does not import numba), which also loads every compiled function;
compiled functions are cached on disk (``cache=True``: the first process compiles them, about
9 s on the project's machine; later ones load the cache, about 0.5 s with numba's import).
"""

from __future__ import annotations

import math
import os

import numpy as np

from grasp_ik_ros.robots.arrays import writable as _writable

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
    def _band(y, box):
        """The horizontal band of height y (``box``: see :func:`pack_polygon`), clipped to the bands."""
        nb = int(box[4])
        if nb == 1:
            return 0
        b = math.floor((y - box[5]) / box[6])
        return 0 if b < 0 else (nb - 1 if b > nb - 1 else int(b))

    @_jit
    def _segment_hits(ax, ay, bx, by, cols, box):
        """:func:`~grasp_ik_ros.robots.scara.feasibility.segments_hit_polygon` of one segment.

        The edges are visited band by band (:func:`pack_polygon`): every edge whose padded box
        meets the segment's is in a band the segment's height range covers, and every edge that
        spans the start point's height is in that height's band, so the tests made are those of
        the numpy version (an edge in several bands may be tested twice: the same answer).
        """
        lox = min(ax, bx)
        hix = max(ax, bx)
        loy = min(ay, by)
        hiy = max(ay, by)
        if not (lox <= box[2] and hix >= box[0] and loy <= box[3] and hiy >= box[1]):
            return False
        nb = int(box[4])
        first = 7 + nb + 1  # the band lists start here
        for band in range(_band(loy, box), _band(hiy, box) + 1):
            for j in range(int(box[7 + band]), int(box[8 + band])):
                e = int(box[first + j])
                if lox <= cols[8, e] and hix >= cols[6, e] and loy <= cols[9, e] and hiy >= cols[7, e]:
                    if _pair_hits(ax, ay, bx, by, cols[0, e], cols[1, e], cols[2, e], cols[3, e], cols[4, e],
                                  cols[5, e]):
                        return True
        if not (ax >= box[0] and ax <= box[2] and ay >= box[1] and ay <= box[3]):
            return False
        count = 0  # crossing number of the start point (points_in_polygon)
        band = _band(ay, box)
        for j in range(int(box[7 + band]), int(box[8 + band])):
            e = int(box[first + j])
            ya = cols[1, e]
            yb = cols[3, e]
            if (ya > ay) != (yb > ay):
                xint = cols[0, e] + (ay - ya) * cols[10, e]
                if ax < xint:
                    count += 1
        return (count & 1) == 1

    @_jit
    def _bands(cols, box, nb):
        """The band lists of :func:`pack_polygon`: ``(start (nb + 1,), edges)``, an edge in every band it meets."""
        k = cols.shape[1]
        counts = np.zeros(nb + 1, dtype=np.int64)
        for e in range(k):
            for b in range(_band(cols[7, e], box), _band(cols[9, e], box) + 1):
                counts[b + 1] += 1
        start = np.cumsum(counts)
        fill = start[:-1].copy()
        edges = np.empty(start[-1], dtype=np.int64)
        for e in range(k):
            for b in range(_band(cols[7, e], box), _band(cols[9, e], box) + 1):
                edges[fill[b]] = e
                fill[b] += 1
        return start, edges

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
    def _transitions_kernel(lam, ok, margin, brackets, peaks):
        """:func:`~.branch_scan._transitions` of one family sampled at lam (G,); ok, margin (G, B).

        Writes the brackets ``(b, good, bad, margin_good, margin_bad)`` (in numpy's ``nonzero``
        order: by sample, then branch) and the peaks ``(b, lo, hi)``; returns their counts.
        """
        g, nb = ok.shape
        nbr = 0
        for c in range(g - 1):
            for b in range(nb):
                if ok[c + 1, b] != ok[c, b]:
                    if ok[c, b]:
                        c_ok, c_bad = c, c + 1
                    else:
                        c_ok, c_bad = c + 1, c
                    brackets[nbr, 0] = b
                    brackets[nbr, 1] = lam[c_ok]
                    brackets[nbr, 2] = lam[c_bad]
                    brackets[nbr, 3] = margin[c_ok, b]
                    brackets[nbr, 4] = margin[c_bad, b]
                    nbr += 1
        npk = 0
        if g < 3:
            return nbr, npk
        for c in range(g - 2):
            w_l = lam[c + 1] - lam[c]
            w_r = lam[c + 2] - lam[c + 1]
            for b in range(nb):
                mid = margin[c + 1, b]
                left = margin[c, b]
                right = margin[c + 2, b]
                sl = abs(mid - left) / w_l
                sr = abs(right - mid) / w_r
                slope = _nmax(sl, sr)
                rise = (slope if np.isfinite(slope) else 0.0) * _nmax(w_l, w_r)
                if (not ok[c + 1, b]) and (not ok[c, b]) and (not ok[c + 2, b]) and mid >= left and mid >= right \
                        and mid + 2.0 * rise > 0 and np.isfinite(mid):
                    peaks[npk, 0] = b
                    peaks[npk, 1] = lam[c]
                    peaks[npk, 2] = lam[c + 2]
                    npk += 1
        return nbr, npk

    @_jit
    def _nmax(a, b):
        """``np.maximum`` of two floats: NaN when either is NaN."""
        if a != a or b != b:
            return math.nan
        return a if a >= b else b

    @_jit
    def _friction_kernel(nxs, nys, pair_i, pair_j, closing, tol, out):
        """:func:`~.feasibility.friction_possible` of assignment rows (P, n): ``out`` (P,) True where possible."""
        pi = math.pi
        two_pi = 2.0 * math.pi
        n = nxs.shape[1]
        nu = np.empty(n)
        for p in range(nxs.shape[0]):
            for i in range(n):
                nu[i] = np.arctan2(-nys[p, i], -nxs[p, i])
            found = False
            for g in range(closing.shape[1]):
                every = True
                for k in range(pair_i.shape[0]):
                    dev = abs(((nu[pair_i[k]] - nu[pair_j[k]]) - closing[k, g] + pi) % two_pi - pi)
                    if not (dev <= tol[k]):
                        every = False
                        break
                if every:
                    found = True
                    break
            out[p] = found

    @_jit
    def _pose_hits(bases, tips, dirs, palm, half_w, cols, box, eps):
        """:func:`~.feasibility.collisions` of one hand pose: bases, tips, dirs (n, 2), palm (3,)."""
        for i in range(bases.shape[0]):
            length = ((tips[i, 0] - bases[i, 0]) * dirs[i, 0] + 0.0) + (tips[i, 1] - bases[i, 1]) * dirs[i, 1]
            if length > eps and _segment_hits(bases[i, 0], bases[i, 1], tips[i, 0] - eps * dirs[i, 0],
                                              tips[i, 1] - eps * dirs[i, 1], cols, box):
                return True
        c = np.cos(palm[2])
        s = np.sin(palm[2])
        return _segment_hits(palm[0] + half_w * s, palm[1] + -half_w * c, palm[0] + -half_w * s, palm[1] + half_w * c,
                             cols, box)

    @_jit
    def _jump_cells(grid, ths, par, dtheta, jump):
        """The first part of :meth:`~.branch_scan.BranchScan._adapt`: ``jump`` (npa, G-1), the cells to refine.

        ``ths`` (npa, G, nb) palm angles on the shared grid (G,), ``par`` the parallel abductions;
        ``jump`` as :func:`~.branch_scan.palm_angle_jumps` with the degenerate cells set to 0.
        Returns the number of cells above 1 (their ``(assignment, cell)`` in row-major order are
        those of ``np.nonzero(jump > 1)``).
        """
        npa, g, nb = ths.shape
        two_pi = 2.0 * np.pi
        half_inv_pi = 0.5 / np.pi
        inv = 1.0 / dtheta
        count = 0
        for c in range(g - 1):
            bad = grid[c + 1] - grid[c] < 1e-9
            if not bad and par.shape[0]:
                for end in (c, c + 1):
                    near = np.inf
                    for v in par:
                        d = abs(grid[end] - v)
                        if d < near:
                            near = d
                    if near < 1e-12:
                        bad = True
            for i in range(npa):
                val = 0.0
                if not bad:
                    vals = np.empty(2)
                    ncol = (nb + 1) // 2
                    for k in range(ncol):
                        d = ths[i, c + 1, 2 * k] - ths[i, c, 2 * k]
                        d -= two_pi * np.rint(d * half_inv_pi)
                        vals[k] = abs(d)
                    if ncol == 1:
                        val = vals[0]
                    else:  # np.fmax: NaN only when both are
                        a, b = vals[0], vals[1]
                        val = b if a != a else (a if b != b else (a if a >= b else b))
                    val *= inv
                    if val != val:
                        val = 0.0
                jump[i, c] = val
                if val > 1.0:
                    count += 1
        return count

def pack_hand(hand, cos_mu: float, palm_half_width: float) -> np.ndarray:
    """The hand constants of a three-finger :class:`~.closed_form.HandConstants` as one float array."""
    blocks = [hand.angle0, hand.gain, hand.pivot_x, hand.pivot_y, hand.offset_x, hand.offset_y, hand.cross_angle,
              hand.cross_gain, hand.slide_lo, hand.slide_hi, hand.arm_lo, hand.arm_hi]
    scalars = [1.0 if hand.has_offset else 0.0, cos_mu, hand.l1, hand.l2, hand.palm_offset, palm_half_width]
    return np.ascontiguousarray(np.concatenate([np.asarray(b, dtype=float).reshape(3) for b in blocks] + [scalars]))


def pack_polygon(poly) -> tuple[np.ndarray, np.ndarray]:
    """The columns (11, k) and the box of a :class:`~.feasibility.PolygonEdges` (cached on it, ``poly.packed``).

    The box array holds ``x_lo, y_lo, x_hi, y_hi`` (padded, as ``poly.box``), then the horizontal
    bands the edges are listed by (for the collision test): their count ``nb``, the lowest height,
    the band height, ``nb + 1`` offsets into the list, and the list of edge indices per band.
    """
    if poly.packed is None:
        cols = poly.matrix
        x_lo, y_lo, x_hi, y_hi = poly.box
        nb = int(min(64, max(1, cols.shape[1] // 4)))
        height = (y_hi - y_lo) / nb
        if not height > 0.0:
            nb, height = 1, 1.0
        head = np.array([x_lo, y_lo, x_hi, y_hi, nb, y_lo, height], dtype=float)
        start, edges = _bands(cols, head, nb)
        poly.packed = (cols, np.concatenate([head, start.astype(float), edges.astype(float)]))
    return poly.packed


_NO_POLY = (np.zeros((11, 0)), np.array([0.0, 0.0, -1.0, -1.0, 1.0, 0.0, 1.0, 0.0, 0.0]))
_SPREAD = np.zeros(0)  # the slide argument of the spread family


def _run_poses3(lam: np.ndarray, rows: np.ndarray, slide: np.ndarray, branches: int, cxs, cys, nxs, nys,
                hp: np.ndarray, ox: float, oy: float, lower: np.ndarray, upper: np.ndarray, poly, want_q: bool):
    """``_poses3`` with its output arrays made: ``(q (K, branches, m) or None, margin, ok, theta)``."""
    kk = lam.shape[0]
    m = lower.shape[0]
    q = np.empty((kk, branches, m)) if want_q else np.empty((0, branches, m))
    margin = np.empty((kk, branches))
    ok = np.empty((kk, branches), dtype=np.bool_)
    theta = np.empty((kk, branches))
    cols, box = pack_polygon(poly) if poly is not None else _NO_POLY
    _poses3(_writable(lam), rows, slide, cxs, cys, nxs, nys, hp, float(ox), float(oy), lower, upper, cols, box,
            poly is not None, bool(want_q), q, margin, ok, theta)
    return (q if want_q else None), margin, ok, theta


def spread3(lam: np.ndarray, rows: np.ndarray, cxs, cys, nxs, nys, hp: np.ndarray, ox: float, oy: float,
            lower: np.ndarray, upper: np.ndarray, poly, want_q: bool):
    """Run the compiled evaluation; returns ``(q (K, 4, m) or None, margin (K, 4), ok (K, 4), theta (K, 4))``."""
    return _run_poses3(lam, np.require(rows, dtype=np.int64, requirements=('C', 'W')), _SPREAD, 4, cxs, cys, nxs,
                       nys, hp, ox, oy, lower, upper, poly, want_q)


def slide3(lam: np.ndarray, row: int, a_par: float, th: float, h: float, v, w, cxs, cys, nxs, nys, hp: np.ndarray,
           ox: float, oy: float, lower: np.ndarray, upper: np.ndarray, poly, want_q: bool = True):
    """Run the compiled sliding family; returns ``(q (K, 2, m) or None, margin (K, 2), ok (K, 2), theta (K, 2))``."""
    slide = np.array([a_par, th, h, v[0], v[1], w[0], w[1]], dtype=float)
    return _run_poses3(lam, np.full(lam.shape[0], row, dtype=np.int64), slide, 2, cxs, cys, nxs, nys, hp, ox, oy,
                       lower, upper, poly, want_q)


def transitions(lam: np.ndarray, ok: np.ndarray, margin: np.ndarray) -> tuple[list, list]:
    """:func:`~.branch_scan._transitions` compiled: the same brackets and peaks (as lists of plain numbers)."""
    g, nb = ok.shape
    brackets = np.empty((max(g - 1, 0) * nb, 5))
    peaks = np.empty((max(g - 2, 0) * nb, 3))
    nbr, npk = _transitions_kernel(_writable(lam), np.require(ok, dtype=np.bool_, requirements=('C', 'W')),
                                   _writable(margin), brackets, peaks)
    br = [(int(b), lo, hi, mg, mb) for b, lo, hi, mg, mb in brackets[:nbr].tolist()]
    pk = [(int(b), lo, hi) for b, lo, hi in peaks[:npk].tolist()]
    return br, pk


def friction_possible(ik, normals_x: np.ndarray, normals_y: np.ndarray) -> np.ndarray:
    """:func:`~.feasibility.friction_possible` with ``ik.friction_pairs`` (packed once per partial IK), compiled."""
    packed = getattr(ik, '_packed_pairs', None)
    if packed is None:
        pairs = ik.friction_pairs
        packed = ik._packed_pairs = (np.array([p[0] for p in pairs], dtype=np.int64),
                                     np.array([p[1] for p in pairs], dtype=np.int64),
                                     np.ascontiguousarray(np.array([p[2] for p in pairs], dtype=float)),
                                     np.array([p[3] for p in pairs], dtype=float))
    out = np.empty(normals_x.shape[0], dtype=np.bool_)
    _friction_kernel(_writable(normals_x), _writable(normals_y), *packed, out)
    return out


def jump_cells(grid: np.ndarray, ths: list, par, dtheta: float) -> np.ndarray:
    """:func:`~.branch_scan.palm_angle_jumps` of the stacked palm angles with the degenerate cells zeroed, compiled."""
    jump = np.empty((len(ths), len(grid) - 1))
    _jump_cells(_writable(grid), _writable(np.stack(ths)), _writable(np.asarray(par, dtype=float).reshape(-1)),
                float(dtheta), jump)
    return jump


def pose_collides(palm_half_width: float, bases: np.ndarray, tips: np.ndarray, dirs: np.ndarray, palm: np.ndarray,
                  poly, eps: float = 1e-6) -> bool:
    """:func:`~.feasibility.collisions` of one hand pose (``bases, tips, dirs`` (n, 2), ``palm`` (3,)), compiled."""
    cols, box = pack_polygon(poly)

    return bool(_pose_hits(_owned(bases), _owned(tips), _owned(dirs), _owned(palm), float(palm_half_width),
                           cols, box, float(eps)))


def _owned(x) -> np.ndarray:
    """:func:`~grasp_ik_ros.robots.arrays.writable`, a read-only float array (the model's kept FK) copied directly."""
    if type(x) is np.ndarray and x.dtype == np.float64 and not x.flags.writeable:
        return x.copy()  # (C order)
    return _writable(x)


def warm_up(ik) -> None:
    """Load (or compile) every compiled function a solve of ``ik``'s robot uses, with tiny inputs of the real types.

    Called when the partial IK is made (the solver's construction, a node's start), so that the
    first solve does not pay numba's import and the loading of the cached functions (or, with no
    cache yet, their compilation).
    """
    from grasp_ik_ros.robots.scara.feasibility import PolygonEdges

    n = ik.robot.n_fingers
    poly = PolygonEdges(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]))
    pts = np.full((1, n), 0.5)
    if n == 3:
        hp = ik._packed_hand
        lam = np.linspace(ik.a_lo, ik.a_hi, 5)
        rows = np.zeros(5, dtype=np.int64)
        for want_q in (False, True):
            spread3(lam, rows, pts, pts, pts, pts, hp, 0.0, 0.0, ik.hand.lower, ik.hand.upper, poly, want_q)
        slide3(lam, 0, 0.0, 0.0, 0.0, (1.0, 0.0), (0.0, 1.0), pts, pts, pts, pts, hp, 0.0, 0.0, ik.hand.lower,
               ik.hand.upper, poly)
        refine3([(0, 0, ik.a_lo, ik.a_hi, 0.1, -0.1)], np.zeros(1, dtype=np.int64), pts, pts, pts, pts, hp, 0.0, 0.0,
                poly, 1e-9, 3)
        peaks3([(0, 0, ik.a_lo, ik.a_hi)], np.zeros(1, dtype=np.int64), pts, pts, pts, pts, hp, 0.0, 0.0, ik.hand.lower,
               ik.hand.upper, poly)
    transitions(np.linspace(0.0, 1.0, 4), np.zeros((4, 4), dtype=bool), np.zeros((4, 4)))
    friction_possible(ik, pts, pts)
    jump_cells(np.linspace(0.0, 1.0, 4), [np.zeros((4, 4))], [0.5], 0.1)
    pose_collides(0.01, np.zeros((n, 2)), np.ones((n, 2)), np.ones((n, 2)), np.zeros(3), poly)


if numba is not None:  # the single-point probes and the edge refinement: a module of their own (it uses the above)
    from grasp_ik_ros.robots.scara.compiled_refine import peaks3, py_hypot, refine3  # noqa: E402, F401
