"""Scanning a branch family for its valid parameter set: scans, adaptive refinement, edges, narrow windows.

The solution set of an assignment is a finite union of *branches*, each a curve ``q(lambda)``
over a parameter (the abduction on the spread branches, the slide offset on a parallel family;
see :class:`Family`). A branch's valid parameter set is found by a scan at a fine internal
resolution (:data:`SCAN_POINTS`, independent of the tree's resolution), refined where the palm
angle sweeps fast (:meth:`BranchScan._adapt`), with every change of feasibility refined to
:data:`EDGE_TOL` (:func:`_refine`: secant and regula falsi steps on the continuous constraint
margin, bisection where the margin says nothing), plus a local search for narrow feasible
windows between scan points where the margin peaks near zero (:func:`_find_peaks`). The
result, per branch, is a list of intervals and a list of isolated points (:func:`_assemble`).
(Within about 2e-3 rad of a parallel configuration, where a branch varies like 1 / abduction, a
valid window narrower than about 1e-5 rad can be missed; 2 of 20000 random configurations in
the round-trip measurements.)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from grasp_ik_ros.robots.scara.closed_form import compiled_kernel

#: Width (rad or m of the branch parameter) to which feasibility edges are refined.
EDGE_TOL = 1e-9
#: Uniform scan points over a branch parameter's range (independent of the tree's resolution R).
SCAN_POINTS = 97


@dataclass
class Family:
    """A set of branches sharing one parameter: spread (lambda = abduction) or parallel (slide).

    Attributes:
        name: label (``'spread'``, ``'parallel@<abduction>'``).
        lo: lowest parameter.
        hi: highest parameter.
        evaluate: ``lam (K,) -> Evaluation`` of every branch.
        param_joint: position in ``q`` of the joint equal to lambda, or None.
        intervals: per branch, the valid ``(lo, hi)`` ranges (set by the scan).
        points: per branch, the isolated valid parameters (set by the scan).
        point: ``lam (float) -> (q (B, m), margin (B,), ok (B,), ...)``, cached; None: use ``evaluate``.
        abduction: the abduction of a sliding family (it lives at one abduction); None for the spread family.
    """

    name: str
    lo: float
    hi: float
    evaluate: Callable
    param_joint: int | None
    intervals: list = field(default_factory=list)
    points: list = field(default_factory=list)
    point: Callable | None = None
    abduction: float | None = None


def abduction_grid(a_lo: float, a_hi: float, parallel_abductions) -> np.ndarray:
    """Scan grid of the abduction: uniform, graded towards the parallel configurations."""
    g = [np.linspace(a_lo, a_hi, SCAN_POINTS)]
    for a0 in parallel_abductions:
        steps = np.geomspace(1e-6, 0.03, 16)
        g.append(a0 + steps)
        g.append(a0 - steps)
    grid = np.unique(np.concatenate(g))
    return grid[(grid >= a_lo) & (grid <= a_hi)]


class BranchScan:
    """The scan of the spread family of several assignments at once (a part of ``ContactIK``).

    Uses the :class:`~grasp_ik_ros.robots.scara.partial_ik.ContactIK` evaluations
    (``_spread_eval``, ``_root_point``), ``ik.scan_grid`` and ``ik.parallel_abductions``; hands
    with more than three fingers continue in ``_scan_equality``
    (:mod:`~grasp_ik_ros.robots.scara.extra_fingers`).
    """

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

        if peaks:
            fast = compiled_kernel(self.ik, 'peaks3')
            if fast is not None:  # the same windows, sub-grids and brackets in one compiled call
                found, passes = fast(peaks, rows, self._CX, self._CY, self._NX, self._NY, self.ik._packed_hand,
                                     self._ox, self._oy, self.hand.lower, self.hand.upper, self._poly)
                self.evaluations += passes
                brackets.extend(found)
            else:
                brackets.extend(_find_peaks(probe_batch, peaks))
        edges = self._refine_edges(rows, brackets)
        for i, aik in enumerate(aiks):
            aik.spread.intervals, aik.spread.points = _assemble(
                lams[i][0], lams[i][-1], oks[i][0], oks[i][-1], [e for e in edges if e[0] == i], nb)

    def _refine_edges(self, rows, brackets):
        """:func:`_refine` of the spread brackets, the probes' collision tests made together.

        Each bracket is refined with the probes' collision tests left pending
        (``_root_point_deferred``); the pending poses are then tested at once (``_settle``), and
        a bracket that probed a pose found colliding is refined again with exact probes. Every
        probe's answer is thus the one :func:`_refine` would have had: the same edges, with one
        collision test instead of one per probe.
        """
        if self.hand.n_fingers == 3:
            refine = compiled_kernel(self.ik, 'refine3')
            if refine is not None:  # the same probes, each exact, in one compiled call
                edges, probes = refine(brackets, rows, self._CX, self._CY, self._NX, self._NY, self.ik._packed_hand,
                                       self._ox, self._oy, self._poly, EDGE_TOL)
                self.evaluations += probes
                return edges
        pending: dict = {}
        used: list = []

        def deferred(owner, x, b):
            row = int(rows[owner])
            used.append((row, float(x), b >> 1))
            p = self._root_point_deferred(row, x, b >> 1, pending)
            return p[2][b & 1], p[1][b & 1]

        edges, probed = [], []
        for bracket in brackets:
            edges.extend(_refine(deferred, [bracket]))
            probed.append(set(used))
            used.clear()
        wrong = self._settle(pending)
        if wrong:
            def exact(owner, x, b):
                p = self._root_point(int(rows[owner]), x, b >> 1)
                return p[2][b & 1], p[1][b & 1]

            for i, bracket in enumerate(brackets):
                if probed[i] & wrong:
                    edges[i] = _refine(exact, [bracket])[0]
        return edges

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
        fast = compiled_kernel(None, 'jump_cells')
        if fast is not None:  # the same numbers from one compiled loop
            jump = fast(grid, ths, self.ik.parallel_abductions, dtheta)
        else:
            jump = palm_angle_jumps(np.stack(ths), dtheta)  # (npa, G-1)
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
            sub = palm_angle_jumps(th, dtheta)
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


def palm_angle_jumps(th, dtheta: float):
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


def scan_family(fam: Family):
    """Scan one sliding family alone: transitions, narrow windows, refined edges."""
    if fam.hi - fam.lo < 1e-12:
        ev = fam.evaluate(np.array([fam.lo]))
        nb = ev.ok.shape[1]
        fam.intervals = [[] for _ in range(nb)]
        fam.points = [[float(fam.lo)] if ev.ok[0, b] else [] for b in range(nb)]
        return
    lam = np.linspace(fam.lo, fam.hi, SCAN_POINTS)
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
    fast = compiled_kernel(None, 'transitions')
    if fast is not None:  # the same lists, from one compiled loop
        return fast(lam, ok, margin)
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
