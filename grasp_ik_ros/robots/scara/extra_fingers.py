"""Hands with more than three fingers: the extra fingers are equality constraints.

Three fingers fix the palm pose at each abduction; every further finger's contact must then lie
on its finger line, a residual that vanishes only at isolated abductions. So the spread family
of such a hand has no intervals, only points: the roots of the residuals where the whole
solution is feasible (:meth:`ExtraFingerScan._scan_equality`).
"""

from __future__ import annotations

import math

import numpy as np

from grasp_ik_ros.robots.scara.closed_form import EQUALITY_TOL, SPREAD_BRANCHES
from grasp_ik_ros.robots.scara.roots import brent_min, regula_falsi_batch


class ExtraFingerScan:
    """The scan of the spread family of a hand with more than three fingers (a part of ``ContactIK``).

    Uses the :class:`~grasp_ik_ros.robots.scara.partial_ik.ContactIK` evaluations
    (``_spread_eval``, ``_spread_residual``, ``_root_point``).
    """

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
        nb = SPREAD_BRANCHES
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

            x_star = brent_min(g, lo, hi, mid, sign * f_mid, xtol=1e-15)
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
            rows = np.array([aiks[i].pidx for i in ia])

            def residual(x, act):
                return self._spread_residual(x, rows[act])[np.arange(len(act)), root[act], fe[act]]

            best = regula_falsi_batch(residual, arr[:, 3].copy(), arr[:, 4].copy(), arr[:, 5].copy(),
                                      arr[:, 6].copy(), iters)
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

