"""The scan of a level whose joint varies: valid ranges of the joint, each value with a completion.

Used by :class:`~grasp_ik_ros.robots.urdf.partial_ik.NumericAssignmentIK` (see its module docstring
for where a scan fits). The joint's range is sampled at ``scan_samples`` values plus the values of
the known completions; each sample is completed from the nearest known completion (batched); the
ends of the runs of valid samples are walked outwards on a finer grid (continuation past samples
the first pass missed, and the refinement of the ends); neighbouring valid values join a run only
when a walk went through or their completions are one branch. The completions found are kept in a
:class:`ScanRecord`; the domain is a :class:`VerifiedDomain`, whose discretization completes the
tree's values inside the ranges from the record before the tree sees them.
"""

from __future__ import annotations

from bisect import bisect_left
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from grasp_ik_ros.core.domain import JointDomain, merge_domain
from grasp_ik_ros.robots.urdf.steps import Steps, together

if TYPE_CHECKING:
    from grasp_ik_ros.robots.urdf.partial_ik import NumericAssignmentIK


def scan_level(aik: NumericAssignmentIK, prefix: tuple[float, ...], known: np.ndarray, isolated: np.ndarray,
               branches: bool = True) -> Steps:
    """The domain of a varying joint: the valid runs of a scan of its range (see the module docstring).

    Args:
        aik: the assignment's partial IK (its completions, settings and record of scans).
        prefix: the values of the joints above.
        known: (c, m) completions of the prefix.
        isolated: the known completions at which the joint is determined: isolated values.
        branches: the joints below are determined once this one is fixed (a one-dimensional
            solution set), so the completions of a value are isolated branches; the first pass
            then also starts from the elbow flips of the nearest completions.

    Returns:
        A computation (it yields the completions it needs, :meth:`NumericContactIK.run` drives it)
        whose result is the joint's domain; the completions found are filed in ``aik.scans[prefix]``.
    """
    ctx, s = aik.ctx, aik.ctx.settings
    k = len(prefix)
    j = aik.order[k]
    joint = aik.robot.joints[j]
    grid = np.linspace(joint.lower, joint.upper, s.scan_samples)
    # the known completions' own values are valid samples: a range that shrank to them is not lost
    samples = np.unique(np.concatenate([grid, known[:, j]]))
    found: list[np.ndarray | None] = [None] * len(samples)
    rows_at: dict[float, list[int]] = {}  # each known value's rows, in order (the rows of known[:, j] == v)
    for r, v in enumerate(known[:, j].tolist()):
        rows_at.setdefault(v, []).append(r)
    for i, v in enumerate(samples.tolist()):
        mine = rows_at.get(v)
        if mine:
            found[i] = known[mine]
    todo = np.array([i for i, f in enumerate(found) if f is None], dtype=int)
    pool = np.vstack([known, aik.with_prefix(ctx.seeds, prefix)])
    # round 1: each sample from its nearest known completions
    near = np.argsort(np.abs(pool[None, :, j] - samples[todo, None]), axis=1)[:, :s.nearest_starts]
    starts = pool[near].reshape(-1, pool.shape[1]).copy()
    owner = np.repeat(todo, near.shape[1])
    free = aik.free_joints(k + 1)
    flips = aik.robot.flip_postures(starts, [n for n in aik.robot.flippable_joints
                                             if branches and free[aik.robot.index(n)]])
    starts = np.vstack([starts] + flips)
    owner = np.tile(owner, 1 + len(flips))
    starts[:, j] = samples[owner]
    yield from _collect(aik, starts, owner, k + 1, found)
    scan = ScanRecord(j, ctx.settings.value_tolerance)
    for v, f in zip(samples, found):
        if f is not None:
            scan.add(float(v), f)
    runs = yield from _walk_edges(aik, prefix, samples, found, scan)
    # a window narrower than a scan step is only known at its verified values (near a singular
    # configuration a branch can vary too fast for the values between them to be completed)
    step = (joint.upper - joint.lower) / max(s.scan_samples - 1, 1)
    intervals = [(lo, hi) for lo, hi in runs if hi - lo >= step]
    thin = [v for lo, hi in runs if hi - lo < step for v in scan.values if lo <= v <= hi]
    aik.scans[prefix] = scan
    values = [float(v) for v in isolated[:, j]] if len(isolated) else []
    for v in values:
        scan.add(v, isolated[np.abs(isolated[:, j] - v) <= s.value_tolerance])
    dom = merge_domain(aik.robot.hierarchy[k], values + thin, intervals)
    return VerifiedDomain(dom.joint, dom.values, dom.intervals,
                          lambda vs: aik.ctx.run(verify_values(aik, prefix, dom, vs)))


@dataclass(frozen=True)
class VerifiedDomain(JointDomain):
    """A scanned joint's domain whose discretization returns only values with a verified completion.

    :meth:`discretize` completes the tree's values inside the ranges before handing them over
    (:func:`verify_values`): one that cannot be completed (a hole between scanned values, or a
    branch too fast to follow) is replaced by the nearest scanned value of its range, which has a
    completion. So the tree never gets a value without one.
    """

    verify: Callable[[np.ndarray], np.ndarray] | None = field(default=None, compare=False, repr=False)

    def discretize(self, resolution: int) -> np.ndarray:
        """The base class's values (isolated values, ranges discretized at R), each verified."""
        values = super().discretize(resolution)
        if self.verify is None or not len(self.intervals):
            return values
        return self.verify(values)


def verify_values(aik: NumericAssignmentIK, prefix: tuple[float, ...], dom: JointDomain,
                  values: np.ndarray) -> Steps:
    """The values of a scanned level, each with a completion filed (replaced by a scanned value when none is found).

    The values without a completion yet are completed in one batch, each from one start (the
    interpolation of its scanned neighbours' completions; a neighbour's own beyond the last), then
    by continuation (:meth:`NumericAssignmentIK.follow`, all such values in lockstep, at most
    :data:`VERIFY_FOLLOW_STEPS` steps). A computation: its result is the values.
    """
    scan = aik.scans[prefix]
    k = len(prefix)
    floats = np.asarray(values, dtype=float).tolist()  # (plain floats: the keys and comparisons below)
    todo = [v for v in floats if scan.completions_at(v) is None and prefix + (v,) not in aik.known
            and prefix + (v,) not in aik.unverified]
    if todo:
        starts = [aik.with_prefix(scan.neighbours(v, per_side=1)[:1], prefix) for v in todo]
        owner = np.concatenate([np.full(len(x), i) for i, x in enumerate(starts)])
        rows = np.vstack(starts)
        q, ok = yield aik.ctx.need(rows, aik.free_joints(k + 1), aik.ctx.targets(aik.assignment, len(rows)),
                                   aik.ctx.scan_settings)
        missed = []
        for i, v in enumerate(todo):
            got = q[(owner == i) & ok]
            if len(got):
                aik.known[prefix + (v,)] = distinct(got)
            else:
                missed.append(v)
        if missed:
            followed = yield from together([aik.follow(prefix + (v,), scan.nearest(v), steps=VERIFY_FOLLOW_STEPS)
                                            for v in missed])
            for v, got in zip(missed, followed):
                if len(got):
                    aik.known[prefix + (v,)] = distinct(got)
                else:
                    aik.unverified.add(prefix + (v,))
    out = []
    for v in floats:
        if scan.completions_at(v) is not None or len(aik.known.get(prefix + (v,), ())):
            out.append(v)
            continue
        ranges = [(lo, hi) for lo, hi in dom.intervals if lo <= v <= hi]
        inside = [x for x in scan.values if ranges and ranges[0][0] <= x <= ranges[0][1]]
        if inside:
            out.append(min(inside, key=lambda x: abs(x - v)))
    return np.unique(np.array(out, dtype=float))


def _collect(aik: NumericAssignmentIK, starts: np.ndarray, owner: np.ndarray, k: int, found: list) -> Steps:
    """Complete the starts (joints hierarchy[:k] fixed) and file the converged ones under their sample."""
    if not len(starts):
        return
    q, ok = yield aik.ctx.need(starts, aik.free_joints(k), aik.ctx.targets(aik.assignment, len(starts)),
                               aik.ctx.scan_settings)
    for i in np.unique(owner[ok]):
        got = q[ok & (owner == i)]
        found[i] = distinct(got if found[i] is None else np.vstack([found[i], got]))


def _walk_edges(aik: NumericAssignmentIK, prefix, samples, found, scan: ScanRecord) -> Steps:
    """The runs of valid samples as intervals, their ends walked outwards.

    Each round completes, for every end of a run (a valid value next to an invalid one),
    ``2 ** edge_steps`` evenly spaced values up to the invalid one from each of the valid
    value's completions (its branches), all ends in one batch. All converged: the invalid
    sample was a miss of the first pass and joins the run. Some converged: the farthest value
    reached through valid ones becomes the run's end, walked again next round on a finer grid.
    None: the end is final. At most ``continuation_rounds + 1`` rounds.

    Two neighbouring valid values belong to one run when a walk went from one to the other, or
    when their completions are close (:func:`_continuous`): a valid value reached from each side
    on another branch, with a hole between the branches, splits the run.
    """
    ctx = aik.ctx
    k = len(prefix)
    j = aik.order[k]
    parts = 2 ** ctx.settings.edge_steps
    t = np.arange(1, parts + 1) / parts
    values_at = [float(v) for v in samples]
    completions = list(found)
    final: set[tuple[float, int]] = set()
    links: set[tuple[float, float]] = set()
    tried: set[tuple[float, float]] = set()
    for rnd in range(ctx.settings.continuation_rounds + 1):
        edges = [(g, d) for g, f in enumerate(completions) for d in (-1, 1)
                 if f is not None and 0 <= g + d < len(completions) and completions[g + d] is None
                 and (values_at[g], d) not in final]
        if not edges:
            break
        grid = np.array([values_at[g] + t * (values_at[g + d] - values_at[g]) for g, d in edges])  # (E, parts)
        branches = [completions[g][:ctx.settings.nearest_starts + 2] for g, _d in edges]
        starts = np.concatenate([np.repeat(b, parts, axis=0) for b in branches])
        starts[:, j] = np.concatenate([np.tile(grid[e], len(b)) for e, b in enumerate(branches)])
        # the first round also tries the midpoints of the first pass's neighbours that jump (see
        # _check_jumps): one batch fewer
        pairs = _unlinked(values_at, completions, links) if rnd == 0 else []
        mids, mid_starts = _midpoints(pairs, values_at, completions, j)
        q, ok = yield ctx.need(np.vstack([starts, mid_starts]), aik.free_joints(k + 1),
                               ctx.targets(aik.assignment, len(starts) + len(mid_starts)), ctx.scan_settings)
        if pairs:
            left = _midpoint_links(pairs, values_at, mids, q[len(starts):], ok[len(starts):], links, scan)
            tried.update((values_at[a], values_at[b]) for a, b in left)
            q, ok = q[:len(starts)], ok[:len(starts)]
        row, added = 0, []
        flags, values = ok.tolist(), grid.tolist()  # plain bools and floats: a few per edge
        for e, (g, d) in enumerate(edges):
            reached, best = 0, None
            for _b in range(len(branches[e])):
                good = flags[row:row + parts]
                got = parts if all(good) else good.index(False)  # (np.argmin's first False)
                for i in range(got):
                    scan.add(values[e][i], q[row + i:row + i + 1])
                if got > reached:
                    reached, best = got, q[row:row + parts]
                row += parts
            if reached == parts:
                completions[g + d] = best[-1][None]
                links.add(tuple(sorted((values_at[g], values_at[g + d]))))
            elif reached:
                added.append((float(grid[e, reached - 1]), best[reached - 1][None]))
                links.add(tuple(sorted((values_at[g], float(grid[e, reached - 1])))))
            else:
                final.add((values_at[g], d))
        for value, completion in added:
            i = bisect_left(values_at, value)
            values_at.insert(i, value)
            completions.insert(i, completion)
    yield from _check_jumps(aik, k, values_at, completions, links, scan, tried)
    runs: list[list[int]] = []
    for i, f in enumerate(completions):
        if runs and runs[-1][1] == i - 1 and f is not None and (values_at[i - 1], values_at[i]) in links:
            runs[-1][1] = i
        elif f is not None:
            runs.append([i, i])
    return [(values_at[a], values_at[b]) for a, b in runs]


def _unlinked(values_at: list[float], completions: list, links: set) -> list[tuple[int, int]]:
    """Neighbouring valid values not linked yet whose completions jump; the close ones are linked (in place)."""
    valid = [i for i, f in enumerate(completions) if f is not None]
    pairs = []
    for a, b in zip(valid, valid[1:]):
        key = (values_at[a], values_at[b])
        if b != a + 1 or key in links:
            continue
        if _continuous(completions[a], completions[b], values_at[b] - values_at[a]):
            links.add(key)
        else:
            pairs.append((a, b))
    return pairs


def _midpoints(pairs: list[tuple[int, int]], values_at: list[float], completions: list,
               j: int) -> tuple[np.ndarray, np.ndarray]:
    """The midpoint of each pair, twice, and starts there from each side's first completion (no rows for none)."""
    m = len(next(f for f in completions if f is not None)[0])
    if not pairs:
        return np.zeros(0), np.zeros((0, m))
    mids = np.array([0.5 * (values_at[a] + values_at[b]) for a, b in pairs] * 2)
    starts = np.array([completions[a][0] for a, _b in pairs] + [completions[b][0] for _a, b in pairs])
    starts[:, j] = mids
    return mids, starts


def _midpoint_links(pairs, values_at, mids, q, ok, links: set, scan: ScanRecord) -> list[tuple[int, int]]:
    """Link the pairs whose midpoint was completed from either side (filed in the record); the others."""
    left = []
    for p, (a, b) in enumerate(pairs):
        hit = [r for r in (p, p + len(pairs)) if ok[r]]
        if hit:
            scan.add(float(mids[p]), q[hit])
            links.add((values_at[a], values_at[b]))
        else:
            left.append((a, b))
    return left


def _check_jumps(aik: NumericAssignmentIK, k: int, values_at: list[float], completions: list, links: set,
                 scan: ScanRecord, tried: set = frozenset()) -> Steps:
    """Link neighbouring valid values, walking between those whose completions jump (in place).

    Neighbours whose completions are close (:func:`_continuous`) are linked, and so are those
    whose midpoint is completed from either side (unless ``tried`` already: the first walk
    round tries the first pass's pairs). The others are
    walked between, from each side (all pairs in one batch): a walk that gets through, or two
    walks that overlap (two branches whose valid ranges overlap), link them; otherwise the
    farthest values reached from each side join as valid values and the hole between them
    separates two runs.
    """
    ctx = aik.ctx
    j = aik.order[k]
    pairs = _unlinked(values_at, completions, links)
    known = [(a, b) for a, b in pairs if (values_at[a], values_at[b]) in tried]
    pairs = [(a, b) for a, b in pairs if (values_at[a], values_at[b]) not in tried]
    if pairs:  # first the midpoint from each side: one completion there links the pair
        mids, starts = _midpoints(pairs, values_at, completions, j)
        q, ok = yield ctx.need(starts, aik.free_joints(k + 1), ctx.targets(aik.assignment, len(starts)),
                               ctx.scan_settings)
        pairs = _midpoint_links(pairs, values_at, mids, q, ok, links, scan)
    pairs = sorted(pairs + known)
    if not pairs:
        return
    parts = 2 ** ctx.settings.edge_steps
    t = np.arange(1, parts + 1) / parts
    walks = [(a, b) for a, b in pairs] + [(b, a) for a, b in pairs]
    grid = np.array([values_at[g] + t * (values_at[h] - values_at[g]) for g, h in walks])
    starts = np.repeat(np.array([completions[g][0] for g, _h in walks]), parts, axis=0)
    starts[:, j] = grid.reshape(-1)
    q, ok = yield ctx.need(starts, aik.free_joints(k + 1), ctx.targets(aik.assignment, len(starts)),
                           ctx.scan_settings)
    q, ok = q.reshape(len(walks), parts, -1), ok.reshape(len(walks), parts)
    flags, values = ok.tolist(), grid.tolist()
    reached = [parts if all(f) else f.index(False) for f in flags]  # (np.argmin's first False)
    for w in range(len(walks)):
        for i in range(reached[w]):
            scan.add(values[w][i], q[w, i:i + 1])
    added = []
    for p, (a, b) in enumerate(pairs):
        up, down = reached[p], reached[p + len(pairs)]
        from_a = float(grid[p, up - 1]) if up else values_at[a]
        from_b = float(grid[p + len(pairs), down - 1]) if down else values_at[b]
        if parts in (up, down) or from_a >= from_b:  # through, or the two branches overlap
            links.add((values_at[a], values_at[b]))
            continue
        for w, origin in ((p, a), (p + len(pairs), b)):
            if reached[w]:
                value = float(grid[w, reached[w] - 1])
                added.append((value, q[w, reached[w] - 1][None]))
                links.add(tuple(sorted((value, values_at[origin]))))
    for value, completion in added:
        i = bisect_left(values_at, value)
        values_at.insert(i, value)
        completions.insert(i, completion)


def _continuous(a: np.ndarray, b: np.ndarray, gap: float) -> bool:
    """Whether some completion of ``a`` and some of ``b`` (at values ``gap`` apart) look like one branch.

    Their joint vectors must differ by at most ``max(0.3, 4 gap)`` in every joint.
    """
    diff = np.abs(a[:, None, :] - b[None, :, :]).max(axis=2)
    return bool(diff.min() <= max(0.3, 4.0 * abs(gap)))


class ScanRecord:
    """The completions of a scanned level, by value of its joint (sorted), for the values the tree picks."""

    def __init__(self, joint: int, tolerance: float):
        self.joint = joint
        self.tolerance = tolerance
        self.values: list[float] = []
        self.completions: list[np.ndarray] = []

    def add(self, value: float, completions: np.ndarray) -> None:
        """File completions under a value of the joint."""
        i = bisect_left(self.values, value)
        if i < len(self.values) and self.values[i] == value:
            self.completions[i] = distinct(np.vstack([self.completions[i], completions]))
            return
        self.values.insert(i, value)
        self.completions.insert(i, completions)

    def completions_at(self, value: float) -> np.ndarray | None:
        """The completions filed at exactly ``value``, or None."""
        i = bisect_left(self.values, value)
        if i < len(self.values) and self.values[i] == value:
            return self.completions[i]
        return None

    def nearest(self, value: float) -> np.ndarray:
        """The completions filed at the scanned value nearest to ``value``."""
        i = int(np.argmin(np.abs(np.asarray(self.values) - value)))
        return self.completions[i]

    def neighbours(self, value: float, per_side: int | None = None) -> np.ndarray:
        """Starts for a value between scanned ones: the neighbours' completions and their interpolation.

        Args:
            value: the joint value.
            per_side: how many of each neighbour's completions (all when None).
        """
        i = bisect_left(self.values, value)
        rows = []
        lo = self.completions[i - 1] if i > 0 else None
        hi = self.completions[i] if i < len(self.values) else None
        if lo is not None and hi is not None:
            w = (value - self.values[i - 1]) / (self.values[i] - self.values[i - 1])
            rows.append((1.0 - w) * lo[0] + w * hi[0])
        for side in (lo, hi):
            if side is not None:
                rows.extend(side[:per_side])
        out = np.array(rows)
        out[:, self.joint] = value
        return out


#: Continuation steps tried for a value of a range that its neighbours did not complete (a value that
#: fails them is replaced by the nearest scanned one, which has a completion).
VERIFY_FOLLOW_STEPS = 5
#: Most completions kept per value (a family of solutions, near a singular configuration, has no end).
MAX_COMPLETIONS = 12
#: Up to this many rows :func:`distinct` compares every pair in one array (above: row by row).
DISTINCT_MATRIX_ROWS = 256


def distinct(q: np.ndarray, tol: float = 1e-6, limit: int = MAX_COMPLETIONS) -> np.ndarray:
    """The first ``limit`` rows of q that differ from every earlier kept row by more than ``tol`` in some joint."""
    if len(q) <= 1:
        return q
    if len(q) > DISTINCT_MATRIX_ROWS:  # bounded memory: each row against the kept ones
        keep = [0]
        for i in range(1, len(q)):
            if len(keep) == limit:
                break
            if not np.any(np.max(np.abs(q[i] - q[keep]), axis=1) <= tol):
                keep.append(i)
        return q[keep]
    # every pair's largest joint difference at once (the same numbers as pair by pair), then the greedy pass
    close = (np.max(np.abs(q[:, None, :] - q[None, :, :]), axis=2) <= tol).tolist()
    keep = []
    for i, row in enumerate(close):
        if not any(row[k] for k in keep):
            keep.append(i)
            if len(keep) == limit:
                break
    return q[keep]
