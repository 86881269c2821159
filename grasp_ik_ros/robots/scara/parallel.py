"""Parallel finger lines: at some abductions every finger closes along one direction.

There the determinant of the closed form vanishes identically (``A = B = C = 0``): the contacts
fix the palm angle and the hand can slide along the fingers, a one-parameter family of
solutions over the slide offset (:meth:`ParallelFamilies._parallel_family`), scanned like the
spread branches. For the reference hand this is abduction 0, a box-like (parallel) grasp.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from grasp_ik_ros.robots.scara.branch_scan import Family, scan_family
from grasp_ik_ros.robots.scara.closed_form import Evaluation, compiled_kernel

#: How far (m) contacts may be from exactly fitting a parallel-finger family.
PARALLEL_TOL = 1e-7


class ParallelLines(NamedTuple):
    """The finger lines at one parallel abduction (palm frame).

    Attributes:
        abduction: the abduction.
        bases: (n, 2) finger bases.
        directions: (n, 2) closing directions.
        normals: (n, 2) line normals ``m_i``.
        signs: (n,) sign of each normal against the first finger's.
        offsets: (n,) ``m_i . b_i``.
        gaps: per finger, ``signs_i * offsets_i - offsets_0`` in plain floats: its line's distance
            from the first finger's along the common normal.
    """

    abduction: float
    bases: np.ndarray
    directions: np.ndarray
    normals: np.ndarray
    signs: np.ndarray
    offsets: np.ndarray
    gaps: list[float]


def parallel_abductions(fingers, a_lo: float, a_hi: float) -> list[float]:
    """The abductions in [a_lo, a_hi] where every finger line is parallel to the first finger's."""
    ref = fingers[0]
    cands: set[float] | None = None
    for f in fingers[1:]:
        dg = f.abduction_gain - ref.abduction_gain
        if abs(dg) < 1e-12:
            if abs(math.sin(f.angle0 - ref.angle0)) > 1e-12:
                return []
            continue
        vals = set()
        for kk in range(-4, 5):
            a = (ref.angle0 - f.angle0 + kk * math.pi) / dg
            if a_lo - 1e-12 <= a <= a_hi + 1e-12:
                vals.add(round(min(max(a, a_lo), a_hi), 12))
        cands = vals if cands is None else {c for c in cands if any(abs(c - v) < 1e-9 for v in vals)}
    return sorted(cands or [])


def parallel_lines(robot, abductions) -> list[ParallelLines]:
    """The finger lines of a :class:`~grasp_ik_ros.robots.scara.model.RobotModel` at each parallel abduction."""
    out = []
    for a_par in abductions:
        bases, dirs = robot.finger_lines(np.array(a_par))
        m = np.stack([-dirs[:, 1], dirs[:, 0]], axis=-1)
        eps = np.sign(m @ m[0])
        kv = np.sum(m * bases, axis=-1)
        out.append(ParallelLines(a_par, bases, dirs, m, eps, kv, (eps * kv - kv[0]).tolist()))
    return out


class ParallelFamilies:
    """The sliding families of an assignment (a part of ``ContactIK``).

    Reads the :class:`~grasp_ik_ros.robots.scara.partial_ik.ContactIK` state (``hand``, ``ik``,
    ``_rowc``, ``_CX``, ``_CY``) and evaluates through ``_finish`` and ``_lines``.
    """

    def _parallel_families(self, aik) -> list[Family]:
        """The sliding families at abductions where all finger lines are parallel."""
        fams = []
        for lines in self.ik.parallel_lines:
            fams.extend(self._parallel_family(aik, lines))
        return fams

    def _parallel_family(self, aik, lines: ParallelLines) -> list[Family]:
        """Contacts on parallel finger lines: v . (c_i - c_0) = e_i for the common line normal v.

        A quick test in plain floats rejects almost every contact set (most do not fit a
        parallel grasp); the families are built only for those that do.
        """
        a_par, bases, dirs, m, eps, kv, e_l = lines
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
            if max(abs(x * vx + y * vy - e) for x, y, e in zip(dxs, dys, e_l)) <= PARALLEL_TOL:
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
            for s0i, ki, slo, shi in zip(s0, kap, self.hand.slide_lo, self.hand.slide_hi):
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
                kernel = compiled_kernel(self.ik, 'slide3') if self.hand.n_fingers == 3 else None
                if kernel is not None:
                    self.evaluations += 1
                    q, margin, ok, th2 = kernel(lam, row, a_par, theta, h, v, w, self._CX, self._CY, self._NX, self._NY,
                                                self.ik._packed_hand, self._ox, self._oy, self.hand.lower,
                                                self.hand.upper, self._poly)
                    return Evaluation(q, margin, ok, th2)
                a = np.full(kk, a_par)
                tx = (h * v[0] + lam * w[0])[:, None]
                ty = (h * v[1] + lam * w[1])[:, None]
                th = np.full((kk, 1), theta)
                return self._finish(np.full(kk, row), a, self._lines(a), th, tx, ty, np.full((kk, 1), np.inf),
                                    np.ones((kk, 1), bool))

            fam = Family(f'parallel@{a_par:g}', lo, hi, evaluate, None, abduction=float(a_par))
            scan_family(fam)
            fams.append(fam)
        return fams
