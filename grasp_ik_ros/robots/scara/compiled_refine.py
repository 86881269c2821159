"""The compiled edge refinement of the spread brackets: :func:`~.branch_scan._refine` with exact single-point probes.

A part of :mod:`~grasp_ik_ros.robots.scara.compiled` (its switch, its packed hand and polygon,
its collision test). :func:`refine3` runs the refinement's steps (secant, regula falsi,
bisection; the same comparisons in the same order) for every bracket in one compiled call; each
probe is the plain-float path's evaluation of one palm-angle root
(:meth:`~.single_point.PointEvaluation._point3`: the same operations in the same order, CPython's
``math.hypot`` included, :func:`py_hypot`) with the collision test made at once, which is what
the numpy path's deferred probes come to (:meth:`~.branch_scan.BranchScan._refine_edges`).

:func:`peaks3` is :func:`~.branch_scan._find_peaks` of the spread family in one compiled call: its two
passes of sub-grids evaluated by the batch evaluation (``_poses3``, as the numpy path's batched probes are)
and the windows' brackets read off as there.
"""

from __future__ import annotations

import math

import numpy as np

from grasp_ik_ros.robots.scara.compiled import (
    _AHI,
    _ALO,
    _ANGLE0,
    _COS_MU,
    _GAIN,
    _HALF_W,
    _HAS_OFFSET,
    _L1,
    _L2,
    _NO_POLY,
    _OFFX,
    _OFFY,
    _PALM_OFF,
    _PIVX,
    _PIVY,
    _SHI,
    _SLO,
    _XANG,
    _XGAIN,
    numba,
    pack_polygon,
)

if numba is not None:
    from grasp_ik_ros.robots.scara.compiled import _SPREAD, _jit, _poses3, _segment_hits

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

    @_jit
    def _peaks3(todo, sub, cxs, cys, nxs, nys, hp, ox, oy, lower, upper, cols, box, has_poly, out):
        """:func:`~.branch_scan._find_peaks` of spread windows ``todo`` (K, 5): ``(owner, row, branch, lo, hi)``.

        Writes the brackets ``(owner, branch, good, bad, margin_good, margin_bad)`` into ``out`` in the
        order of the numpy path; returns ``(brackets, evaluations)`` (one evaluation per pass made).
        """
        nout = 0
        passes = 0
        m = lower.shape[0]
        for _level in range(2):
            k_n = todo.shape[0]
            if k_n == 0:
                break
            passes += 1
            lam = np.empty(k_n * sub)
            rows = np.empty(k_n * sub, dtype=np.int64)
            for k in range(k_n):
                lo = todo[k, 3]
                step = (todo[k, 4] - lo) / (sub + 1)  # np.linspace(lo, hi, sub + 2)[1:-1]
                for j in range(sub):
                    lam[k * sub + j] = (j + 1) * step + lo
                    rows[k * sub + j] = int(todo[k, 1])
            q = np.empty((0, 4, m))
            margin = np.empty((k_n * sub, 4))
            ok = np.empty((k_n * sub, 4), dtype=np.bool_)
            theta = np.empty((k_n * sub, 4))
            _poses3(lam, rows, _SPREAD, cxs, cys, nxs, nys, hp, ox, oy, lower, upper, cols, box, has_poly, False,
                    q, margin, ok, theta)
            again = np.empty((k_n, 5))
            n_again = 0
            for k in range(k_n):
                b = int(todo[k, 2])
                lo = todo[k, 3]
                hi = todo[k, 4]
                base = k * sub
                any_ok = False
                for j in range(sub):
                    if ok[base + j, b]:
                        any_ok = True
                        break
                if not any_ok:
                    best = -math.inf
                    c = -1
                    for j in range(sub):
                        v = margin[base + j, b]
                        if math.isfinite(v) and (c < 0 or v > best):
                            best = v
                            c = j
                    if c >= 0:
                        step = lam[base + 1] - lam[base]
                        again[n_again, 0] = todo[k, 0]
                        again[n_again, 1] = todo[k, 1]
                        again[n_again, 2] = b
                        again[n_again, 3] = lam[base + c] - step
                        again[n_again, 4] = lam[base + c] + step
                        n_again += 1
                    continue
                # the window's samples with its (infeasible) ends: every change of feasibility is a bracket
                for c in range(sub + 1):
                    ok_c = False if c == 0 else ok[base + c - 1, b]
                    ok_n = False if c == sub else ok[base + c, b]
                    if ok_c == ok_n:
                        continue
                    g_ = c if ok_c else c + 1
                    b_ = c + 1 if ok_c else c
                    out[nout, 0] = todo[k, 0]
                    out[nout, 1] = b
                    out[nout, 2] = lo if g_ == 0 else (hi if g_ == sub + 1 else lam[base + g_ - 1])
                    out[nout, 3] = lo if b_ == 0 else (hi if b_ == sub + 1 else lam[base + b_ - 1])
                    out[nout, 4] = -math.inf if (g_ == 0 or g_ == sub + 1) else margin[base + g_ - 1, b]
                    out[nout, 5] = -math.inf if (b_ == 0 or b_ == sub + 1) else margin[base + b_ - 1, b]
                    nout += 1
            todo = again[:n_again].copy()
        return nout, passes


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


def peaks3(peaks: list, rows: np.ndarray, cxs, cys, nxs, nys, hp: np.ndarray, ox: float, oy: float,
           lower: np.ndarray, upper: np.ndarray, poly, sub: int = 24) -> tuple[list, int]:
    """:func:`~.branch_scan._find_peaks` of spread windows ``(owner, b, lo, hi)`` in one compiled call.

    ``rows[owner]`` is the owner's assignment row. Returns ``(brackets (owner, b, good, bad, mg, mb), evaluations)``.
    """
    if not peaks:
        return [], 0
    todo = np.array([(o, rows[o], b, lo, hi) for o, b, lo, hi in peaks], dtype=float)
    out = np.empty((2 * len(peaks) * (sub + 1), 6))
    cols, box = pack_polygon(poly) if poly is not None else _NO_POLY
    n, passes = _peaks3(todo, int(sub), cxs, cys, nxs, nys, hp, float(ox), float(oy), lower, upper, cols, box,
                        poly is not None, out)
    return [(int(o), int(b), g, bd, mg, mb) for o, b, g, bd, mg, mb in out[:n].tolist()], int(passes)
