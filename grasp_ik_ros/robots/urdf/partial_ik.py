"""The numeric partial IK: the levels of the IK tree for any URDF robot (paper Sec. IV-B1).

For the level of joint ``j = hierarchy[k]`` with the joints above fixed (the prefix), the valid
values of ``j`` are those for which the joints below can complete the grasp: every contact point
on its contact, joint limits, friction cones where pad normals are given. Every value returned
comes with a verified completion (FK within ``CompletionSettings.tolerance``, 1e-10 m), kept so
that the next level and :meth:`NumericAssignmentIK.solution` start from it: a descent never
dead-ends. How a level is answered, from the completions known for its prefix:

* **What kind of level** -- the null space of the contact Jacobian over the free joints at those
  completions: no null space, the remaining joints are *determined*; a null space without a
  component along ``j``, ``j`` alone is determined; otherwise ``j`` can *vary*.
* **Determined** -- a multi-start search (the known completions, the seeds, the home posture and
  :attr:`NumericIKSettings.random_starts` random configurations, all with the prefix imposed)
  finds the solutions; their distinct values of ``j`` are the finite set (a single value when
  there is one). Below a level where every remaining joint is determined, the next levels only
  filter those solutions: no numeric work.
* **Varies** -- a scan of ``j``'s range at :attr:`NumericIKSettings.scan_samples` values: each
  sample completed from the nearest known completions (and their elbow flips when the joints
  below are then determined: isolated branches), batched, then each end of a run of valid
  samples walked outwards from its completion on a grid ``2 ** edge_steps`` times finer up to the
  next sample (continuation past samples the first pass missed, and the refinement of the end).
  The runs are the ranges (discretized by the tree at R); a value the tree picks inside one is
  completed from its scanned neighbours (or followed to by continuation). A run narrower than a
  scan step is returned as its two verified ends (a finite set).

Assignments: the cheap tests of :mod:`grasp_ik_ros.robots.urdf.pruning` first, then one batched
multi-start over every surviving assignment (a completion found = feasible).

**Seeds** (e.g. the T nearest examples' joint vectors) warm-start every search: give them per
contact set (``for_contacts(contacts, seeds=...)``) or bind them to a partial IK that is then
handed to the tree (``robot.partial_ik(mu).seeded(seeds)``).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.domain import JointDomain, merge_domain
from grasp_ik_ros.core.robot import all_assignments
from grasp_ik_ros.errors import InvalidContactsError, InvalidParameterError
from grasp_ik_ros.robots.urdf.completion import CompletionSettings, CompletionTargets, complete, friction_cosine
from grasp_ik_ros.robots.urdf.placement import arm_joints, placed_points
from grasp_ik_ros.robots.urdf.pruning import AssignmentBounds, Refusal


@dataclass(frozen=True)
class NumericIKSettings:
    """How hard the numeric partial IK searches.

    Attributes:
        scan_samples: values of a varying joint's range completed by a scan (its limits included).
        edge_steps: bisection steps refining each end of a range (the edge error is the scan step
            divided by ``2 ** edge_steps``).
        random_starts: random configurations added to the first multi-start search (feasibility), per
            assignment, at least.
        root_rows: rows of the first multi-start over all assignments (more random starts per
            assignment when few assignments pass the cheap tests, up to four times ``random_starts``).
        inner_random_starts: random configurations added to the multi-start searches below the root.
        placement_starts: random arm postures (with the home hand) placed as starts of the first search.
        nearest_starts: known completions that warm-start each scan sample.
        continuation_rounds: rounds walking the ends of the valid runs past missed samples.
        value_tolerance: two values of a joint closer than this are one value of a finite set.
        rank_tolerance: singular values below this fraction of the largest count as zero.
        completion: the Levenberg-Marquardt settings of the multi-start searches and single completions.
        scan_completion: the (shorter) settings of the scans' completions, warm-started from neighbours.
        inner_completion: the settings of the multi-start searches below the root.
        seed: seed of the random starts (the same query gives the same answer).
    """

    scan_samples: int = 17
    edge_steps: int = 2
    random_starts: int = 6
    root_rows: int = 96
    inner_random_starts: int = 6
    placement_starts: int = 3
    nearest_starts: int = 1
    continuation_rounds: int = 2
    value_tolerance: float = 1e-5
    rank_tolerance: float = 1e-8
    completion: CompletionSettings = field(default_factory=CompletionSettings)
    scan_completion: CompletionSettings = field(
        default_factory=lambda: CompletionSettings(iterations=15, stall_iterations=3))
    inner_completion: CompletionSettings = field(
        default_factory=lambda: CompletionSettings(iterations=25, stall_iterations=4))
    seed: int = 0


class NumericPartialIK:
    """A URDF robot's partial IK at one friction coefficient (see the module docstring).

    Args:
        robot: the robot (:class:`~grasp_ik_ros.robots.urdf.robot.UrdfRobot`).
        friction: Coulomb friction coefficient (cone half-angle ``atan(mu)``).
        settings: search settings.
        seeds: (k, m) joint vectors that warm-start every search (see :meth:`seeded`).
        bounds: the cheap tests' bounds (shared between seeded copies; computed when None).
    """

    def __init__(self, robot, friction: float, settings: NumericIKSettings | None = None, seeds=None,
                 bounds: AssignmentBounds | None = None):
        if isinstance(friction, (bool, np.bool_)) or not isinstance(friction, numbers.Real) \
                or not math.isfinite(friction) or friction < 0:
            raise InvalidParameterError(f'friction coefficient must be a finite number >= 0, got {friction!r}')
        self.robot = robot
        self.friction = float(friction)
        self.settings = settings or NumericIKSettings()
        self.seeds = self._seeds(seeds)
        self.bounds = bounds or AssignmentBounds(robot.kinematics, robot.finger_names, self.settings.seed)

    def _seeds(self, seeds) -> np.ndarray:
        m = len(self.robot.joints)
        if seeds is None:
            return np.zeros((0, m))
        arr = np.asarray(seeds, dtype=float)
        if arr.ndim == 1:
            arr = arr[None]
        if arr.ndim != 2 or arr.shape[1] != m or not np.all(np.isfinite(arr)):
            raise InvalidParameterError(f'seeds must be finite joint vectors of {m} values (k, {m}), got {arr.shape}')
        return np.clip(arr, self.robot.lower, self.robot.upper)

    def seeded(self, seeds) -> NumericPartialIK:
        """A copy whose searches also start from ``seeds`` (k, m), sharing the precomputed bounds."""
        return NumericPartialIK(self.robot, self.friction, self.settings, seeds, self.bounds)

    def for_contacts(self, contacts: ContactSet, seeds=None) -> NumericContactIK:
        """The partial IK of one contact set (spatial; a planar set is taken at z = 0).

        Args:
            contacts: one contact per finger, base frame.
            seeds: (k, m) joint vectors warm-starting the searches, added to this object's seeds.
        """
        contacts.require_count(self.robot.n_fingers)
        extra = self._seeds(seeds)
        return NumericContactIK(self, contacts, np.vstack([self.seeds, extra]))


class NumericContactIK:
    """The numeric partial IK of one contact set, for all its assignments.

    Attributes:
        evaluations: configurations evaluated by forward kinematics so far (statistics).
    """

    def __init__(self, ik: NumericPartialIK, contacts: ContactSet, seeds: np.ndarray):
        self.ik = ik
        self.robot = ik.robot
        self.contacts = contacts
        self.settings = ik.settings
        pts, nrm = contacts.points, contacts.normals
        if pts.shape[1] == 2:
            pts, nrm = np.pad(pts, ((0, 0), (0, 1))), np.pad(nrm, ((0, 0), (0, 1)))
        self.points = np.ascontiguousarray(pts, dtype=float)
        self.inward = np.ascontiguousarray(-nrm, dtype=float)
        if not np.all(np.isfinite(self.points)) or not np.all(np.isfinite(self.inward)):
            raise InvalidContactsError('contact points and normals must be finite')
        self.seeds = seeds
        self.cos_mu = friction_cosine(ik.friction)
        self.scan_settings = self.settings.scan_completion
        self.rng = np.random.default_rng(self.settings.seed)
        self.evaluations = 0
        self.refusals: dict[tuple[int, ...], Refusal] = {}
        self._made: dict[tuple[int, ...], NumericAssignmentIK] = {}

    # ------------------------------------------------------------------ helpers for the assignments
    def targets(self, assignment: tuple[int, ...], rows: int) -> CompletionTargets:
        """The completion targets of ``rows`` rows of one assignment."""
        a = list(assignment)
        return CompletionTargets.repeat(self.points[a], self.inward[a], self.cos_mu, rows)

    def random_configurations(self, count: int) -> np.ndarray:
        """(count, m) uniform joint vectors within the limits."""
        lo, hi = self.robot.lower, self.robot.upper
        return lo + self.rng.random((count, len(lo))) * (hi - lo)

    def complete(self, start: np.ndarray, free: np.ndarray, targets: CompletionTargets,
                 settings: CompletionSettings | None = None):
        """:func:`~grasp_ik_ros.robots.urdf.completion.complete`, counted in :attr:`evaluations`."""
        q, ok, evaluations = complete(self.robot.kinematics, start, free, targets, settings or self.settings.completion)
        self.evaluations += evaluations
        return q, ok

    # ------------------------------------------------------------------ the protocol
    def assignments(self, assignments: Sequence[tuple[int, ...]]) -> list[NumericAssignmentIK]:
        """The partial IKs of several assignments; one batched multi-start decides which are feasible.

        The starts of each assignment: the seeds, the home posture and the home hand on
        ``placement_starts`` random arm postures, each *placed* (its hand carried onto the contacts
        by the arm alone, :mod:`~grasp_ik_ros.robots.urdf.placement`); then the home posture, the
        middle of the ranges and random configurations, as many as make ``root_rows`` rows over
        all assignments (between ``random_starts`` and four times as many per assignment).
        """
        out = [self.assignment(a) for a in assignments]
        todo = [a for a in out if a._root is None and a.refusal is None]
        if not todo:
            return out
        m = len(self.robot.joints)
        pts = np.array([self.points[list(a.assignment)] for a in todo])
        inw = np.array([self.inward[list(a.assignment)] for a in todo])
        arm = arm_joints(self.robot.kinematics)
        varied = np.repeat(self.robot.home_vector[None], self.settings.placement_starts, axis=0)
        varied[:, arm] = self.random_configurations(len(varied))[:, arm]
        base = np.vstack([self.seeds, self.robot.home_vector[None], varied])
        placed = np.zeros((len(todo), 0, m))
        if np.any(arm):
            rows = np.tile(base, (len(todo), 1))
            owner = np.repeat(np.arange(len(todo)), len(base))
            goal = placed_points(self.robot.kinematics, rows, pts[owner])
            moved, _ok = self.complete(rows, arm, CompletionTargets(goal, inw[owner], -2.0))
            placed = moved.reshape(len(todo), len(base), m)
        s = self.settings
        count = int(np.clip(s.root_rows // len(todo), s.random_starts, 4 * s.random_starts))
        r = self.robot
        rest = np.vstack([r.home_vector[None], 0.5 * (r.lower + r.upper)[None], self.random_configurations(count)])
        starts = [np.vstack([placed[i], rest]) for i in range(len(todo))]
        rows = np.vstack(starts)
        owner = np.concatenate([np.full(len(x), i) for i, x in enumerate(starts)])
        q, ok = self.complete(rows, np.ones(m, dtype=bool), CompletionTargets(pts[owner], inw[owner], self.cos_mu))
        for i, aik in enumerate(todo):
            aik._root = _distinct(q[(owner == i) & ok])
        return out

    def assignment(self, assignment) -> NumericAssignmentIK:
        """The partial IK of one assignment (``assignment[i]`` = contact of finger i); cheap tests applied."""
        key = _as_assignment(assignment, self.robot.n_fingers)
        aik = self._made.get(key)
        if aik is None:
            refusal = self.ik.bounds.refuse(self.points, self.inward, key, self.ik.friction)
            if refusal is not None:
                self.refusals[key] = refusal
            aik = self._made[key] = NumericAssignmentIK(self, key, refusal)
        return aik

    def infeasible_reason(self) -> str:
        """Which test ruled the assignments out (all n! are examined when none was yet)."""
        made = self.assignments(all_assignments(self.robot.n_fingers))
        if any(a.feasible() for a in made):
            return 'a feasible assignment exists'
        counts: dict[str, list[NumericAssignmentIK]] = {}
        for a in made:
            counts.setdefault(a.refusal.test if a.refusal else 'numeric', []).append(a)
        parts = []
        for test, what in (('reach', 'reach'), ('workspace', 'finger workspace'), ('friction', 'friction cones'),
                           ('numeric', 'the numeric search')):
            if test in counts:
                first = counts[test][0]
                detail = first.refusal.message if first.refusal else 'no completion from any start'
                parts.append(f'{len(counts[test])} by {what} (e.g. assignment {first.assignment}: {detail})')
        return f'no finger assignment of the {len(made)} is feasible: ' + '; '.join(parts)


class NumericAssignmentIK:
    """The numeric partial IK of one contact set and one finger assignment (see the module docstring).

    Attributes:
        assignment: ``assignment[i]`` = contact held by finger i.
        calls: how many times :meth:`domain` was called.
        refusal: the cheap test that ruled the assignment out, or None.
    """

    def __init__(self, ctx: NumericContactIK, assignment: tuple[int, ...], refusal: Refusal | None):
        self.ctx = ctx
        self.robot = ctx.robot
        self.assignment = assignment
        self.refusal = refusal
        self.calls = 0
        r = self.robot
        self.order = np.array([r.index(n) for n in r.hierarchy], dtype=int)
        self._root: np.ndarray | None = np.zeros((0, len(r.joints))) if refusal else None
        self._known: dict[tuple[float, ...], np.ndarray] = {}
        self._finite: set[tuple[float, ...]] = set()
        self._scans: dict[tuple[float, ...], _Scan] = {}

    # ------------------------------------------------------------------ the protocol
    def feasible(self) -> bool:
        """True when a completion was found (the cheap tests first, then a multi-start)."""
        if self._root is None:
            self.ctx.assignments([self.assignment])
        return len(self._root) > 0

    def domain(self, prefix: Sequence[float] = ()) -> JointDomain:
        """Valid values of ``robot.hierarchy[len(prefix)]`` given the prefix (each with a completion)."""
        prefix = tuple(float(v) for v in prefix)
        k = len(prefix)
        if k >= len(self.order):
            raise InvalidParameterError('the prefix already fixes every joint')
        self.calls += 1
        name = self.robot.hierarchy[k]
        known = self.completions(prefix)
        if not len(known):
            return merge_domain(name, [], [])
        if prefix in self._finite:
            return self._values(prefix, known)
        fully, alone, nullity = self._analyse(known, k)
        if np.all(fully):
            solutions = self._multistart(prefix, known)
            self._known[prefix] = solutions
            self._finite.add(prefix)
            return self._values(prefix, solutions)
        if np.all(alone):
            found = known if k == 0 else self._multistart(prefix, known)
            return self._values(prefix, found)
        return self._scan(prefix, known, known[alone | fully], branches=bool(np.any(nullity == 1)))

    def solution(self, prefix: Sequence[float]) -> np.ndarray:
        """The joint vector (``robot.joint_names`` order) of a prefix fixing every joint."""
        prefix = tuple(float(v) for v in prefix)
        if len(prefix) != len(self.order):
            raise InvalidParameterError(f'a solution needs all {len(self.order)} hierarchy values')
        known = self.completions(prefix)
        if not len(known):
            raise InvalidParameterError(f'no solution with joint values {prefix} (not produced by this tree)')
        return known[0].copy()

    # ------------------------------------------------------------------ completions of a prefix
    def _free(self, k: int) -> np.ndarray:
        free = np.zeros(len(self.order), dtype=bool)
        free[self.order[k:]] = True
        return free

    def _impose(self, q: np.ndarray, prefix: tuple[float, ...]) -> np.ndarray:
        q = np.array(q, dtype=float, copy=True)
        if prefix:
            q[:, self.order[:len(prefix)]] = prefix
        return q

    def _solve(self, start: np.ndarray, k: int) -> np.ndarray:
        """Converged completions of starts whose first ``k`` hierarchy joints are fixed."""
        if not len(start):
            return start
        q, ok = self.ctx.complete(start, self._free(k), self.ctx.targets(self.assignment, len(start)))
        return q[ok]

    def completions(self, prefix: Sequence[float] = ()) -> np.ndarray:
        """(k, m) verified completions of a prefix (hierarchy order), computed from the level above when new.

        Every row puts each contact point on its contact (within the completion tolerance), holds
        the limits and the friction cones, and has the prefix's values (within
        ``value_tolerance`` for the values of a finite set). For the tree's own values
        (those :meth:`domain` returned) there is at least one row.
        """
        prefix = tuple(float(v) for v in prefix)
        hit = self._known.get(prefix)
        if hit is not None:
            return hit
        if not prefix:
            self.feasible()
            self._known[()] = self._root
            return self._root
        parent = prefix[:-1]
        value = prefix[-1]
        j = self.order[len(parent)]
        above = self.completions(parent)
        tol = self.ctx.settings.value_tolerance
        if parent in self._finite:
            out = above[np.abs(above[:, j] - value) <= tol]
        else:
            scan = self._scans.get(parent)
            if scan is not None:
                out = scan.completions_at(value)
                if out is None:
                    out = self._solve(self._impose(scan.neighbours(value), prefix), len(prefix))
                if not len(out):
                    out = self._follow(prefix, scan.nearest(value))
            else:
                exact = above[np.abs(above[:, j] - value) <= tol]
                out = exact if len(exact) else self._solve(self._impose(above, prefix), len(prefix))
            if not len(out):
                out = self._multistart(prefix, above[:0])
            out = _distinct(out)
        if parent in self._finite:
            self._finite.add(prefix)
        self._known[prefix] = out
        return out

    def _follow(self, prefix: tuple[float, ...], start: np.ndarray, steps: int = 40) -> np.ndarray:
        """Completions of ``prefix`` by continuation from completions of a nearby value of its last joint.

        The last joint moves from the starts' value towards the prefix's in steps that double after
        a success and halve after a failure (a branch that varies fast, near a singular
        configuration, is followed where a single jump loses it).
        """
        k = len(prefix)
        j = self.order[k - 1]
        goal = prefix[-1]
        cur = self._impose(start, prefix[:-1])
        here = float(cur[0, j])
        step = goal - here
        for _ in range(steps):
            if abs(step) < 1e-12 or here == goal:
                break
            to = goal if abs(goal - here) <= abs(step) else here + step
            trial = cur.copy()
            trial[:, j] = to
            q, ok = self.ctx.complete(trial, self._free(k), self.ctx.targets(self.assignment, len(trial)))
            if np.any(ok):
                cur, here, step = q[ok], to, 2.0 * step
            else:
                step *= 0.5
        return cur if here == goal else cur[:0]

    def _multistart(self, prefix: tuple[float, ...], known: np.ndarray) -> np.ndarray:
        """Solutions with the prefix fixed, from starts with the prefix imposed.

        The starts: the known solutions' posture flips (:meth:`UrdfRobot.flip_posture` of each
        free posture joint), the completions of every shorter prefix of this one (other branches found
        higher up), the seeds, home and random configurations.
        """
        ctx = self.ctx
        k = len(prefix)
        free = self._free(k)
        flips = [self.robot.flip_posture(known, name) for name in self.robot.posture_joints
                 if free[self.robot.index(name)] and len(known)]
        above = [self._known[prefix[:i]] for i in range(k) if prefix[:i] in self._known]
        starts = np.vstack(flips + above + [ctx.seeds, self.robot.home_vector[None],
                                            ctx.random_configurations(ctx.settings.inner_random_starts)])
        q, ok = ctx.complete(self._impose(starts, prefix), free, ctx.targets(self.assignment, len(starts)),
                             ctx.settings.inner_completion)
        return _distinct(np.vstack([known, q[ok]]))

    # ------------------------------------------------------------------ the kinds of level
    def _analyse(self, known: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per known completion: (every free joint determined, joint ``hierarchy[k]`` determined, nullity)."""
        free = self._free(k)
        ev = self.robot.kinematics.evaluate(known, jacobian=True, free=free)
        jac = ev.jacobian_cm.reshape(len(known), -1, int(free.sum()))
        _u, sv, vt = np.linalg.svd(jac)
        rank = np.sum(sv > self.ctx.settings.rank_tolerance * np.maximum(sv[:, :1], 1e-300), axis=1)
        nfree = jac.shape[2]
        column = int(np.sum(free[: self.order[k]]))  # position of joint hierarchy[k] among the free joints
        fully = rank >= nfree
        alone = np.array([fully[c] or float(np.linalg.norm(vt[c, rank[c]:, column])) < 1e-6
                          for c in range(len(known))])
        return fully, alone, nfree - rank

    def _values(self, prefix: tuple[float, ...], solutions: np.ndarray) -> JointDomain:
        """A finite domain: the distinct values of the level's joint among ``solutions``."""
        k = len(prefix)
        j = self.order[k]
        tol = self.ctx.settings.value_tolerance
        values: list[float] = []
        for v in np.sort(solutions[:, j]):
            if not values or v - values[-1] > tol:
                values.append(float(v))
        if prefix not in self._finite:
            for v in values:
                self._known[prefix + (v,)] = solutions[np.abs(solutions[:, j] - v) <= tol]
        return merge_domain(self.robot.hierarchy[k], values, [])

    def _scan(self, prefix: tuple[float, ...], known: np.ndarray, isolated: np.ndarray,
              branches: bool = True) -> JointDomain:
        """A varying joint: the valid runs of a scan of its range, edges refined (see the module docstring).

        ``branches``: the joints below are determined once this one is fixed (a one-dimensional
        solution set), so the completions of a value are isolated branches; the first pass then
        also starts from the elbow flips of the nearest completions.
        """
        ctx, s = self.ctx, self.ctx.settings
        k = len(prefix)
        j = self.order[k]
        joint = self.robot.joints[j]
        grid = np.linspace(joint.lower, joint.upper, s.scan_samples)
        # the known completions' own values are valid samples: a range that shrank to them is not lost
        samples = np.unique(np.concatenate([grid, known[:, j]]))
        found: list[np.ndarray | None] = [None] * len(samples)
        for i, v in enumerate(samples):
            mine = known[known[:, j] == v]
            if len(mine):
                found[i] = mine
        todo = np.array([i for i, f in enumerate(found) if f is None], dtype=int)
        pool = np.vstack([known, self._impose(ctx.seeds, prefix)])
        # round 1: each sample from its nearest known completions
        near = np.argsort(np.abs(pool[None, :, j] - samples[todo, None]), axis=1)[:, :s.nearest_starts]
        starts = pool[near].reshape(-1, pool.shape[1]).copy()
        owner = np.repeat(todo, near.shape[1])
        free = self._free(k + 1)
        flips = [self.robot.flip_posture(starts, n) for n in self.robot.flippable_joints
                 if branches and free[self.robot.index(n)]]
        starts = np.vstack([starts] + flips)
        owner = np.tile(owner, 1 + len(flips))
        starts[:, j] = samples[owner]
        self._collect(starts, owner, k + 1, found)
        scan = _Scan(j, ctx.settings.value_tolerance)
        for v, f in zip(samples, found):
            if f is not None:
                scan.add(float(v), f)
        runs = self._walk_edges(prefix, samples, found, scan)
        # a window narrower than a scan step is only known at its verified ends (near a singular
        # configuration a branch can vary too fast for the values between them to be completed)
        step = (joint.upper - joint.lower) / max(s.scan_samples - 1, 1)
        intervals = [(lo, hi) for lo, hi in runs if hi - lo >= step]
        thin = [v for lo, hi in runs if hi - lo < step for v in (lo, hi)]
        self._scans[prefix] = scan
        values = [float(v) for v in isolated[:, j]] if len(isolated) else []
        for v in values:
            scan.add(v, isolated[np.abs(isolated[:, j] - v) <= s.value_tolerance])
        return merge_domain(self.robot.hierarchy[k], values + thin, intervals)

    def _collect(self, starts: np.ndarray, owner: np.ndarray, k: int, found: list) -> None:
        """Complete the starts (joints hierarchy[:k] fixed) and file the converged ones under their sample."""
        if not len(starts):
            return
        q, ok = self.ctx.complete(starts, self._free(k), self.ctx.targets(self.assignment, len(starts)),
                                  self.ctx.scan_settings)
        for i in np.unique(owner[ok]):
            got = q[ok & (owner == i)]
            found[i] = _distinct(got if found[i] is None else np.vstack([found[i], got]))

    def _walk_edges(self, prefix, samples, found, scan: _Scan) -> list[tuple[float, float]]:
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
        ctx = self.ctx
        k = len(prefix)
        j = self.order[k]
        parts = 2 ** ctx.settings.edge_steps
        t = np.arange(1, parts + 1) / parts
        values_at = [float(v) for v in samples]
        completions = list(found)
        final: set[tuple[float, int]] = set()
        links: set[tuple[float, float]] = set()
        for _ in range(ctx.settings.continuation_rounds + 1):
            edges = [(g, d) for g, f in enumerate(completions) for d in (-1, 1)
                     if f is not None and 0 <= g + d < len(completions) and completions[g + d] is None
                     and (values_at[g], d) not in final]
            if not edges:
                break
            grid = np.array([values_at[g] + t * (values_at[g + d] - values_at[g]) for g, d in edges])  # (E, parts)
            branches = [completions[g][:ctx.settings.nearest_starts + 2] for g, _d in edges]
            starts = np.concatenate([np.repeat(b, parts, axis=0) for b in branches])
            starts[:, j] = np.concatenate([np.tile(grid[e], len(b)) for e, b in enumerate(branches)])
            q, ok = ctx.complete(starts, self._free(k + 1), ctx.targets(self.assignment, len(starts)),
                                 ctx.scan_settings)
            row, added = 0, []
            for e, (g, d) in enumerate(edges):
                reached, best = 0, None
                for _b in range(len(branches[e])):
                    good = ok[row:row + parts]
                    got = parts if np.all(good) else int(np.argmin(good))
                    for i in range(got):
                        scan.add(float(grid[e, i]), q[row + i][None])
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
                i = int(np.searchsorted(values_at, value))
                values_at.insert(i, value)
                completions.insert(i, completion)
        self._check_jumps(k, values_at, completions, links, scan)
        runs: list[list[int]] = []
        for i, f in enumerate(completions):
            if runs and runs[-1][1] == i - 1 and f is not None and (values_at[i - 1], values_at[i]) in links:
                runs[-1][1] = i
            elif f is not None:
                runs.append([i, i])
        return [(values_at[a], values_at[b]) for a, b in runs]

    def _check_jumps(self, k: int, values_at: list[float], completions: list, links: set, scan: _Scan) -> None:
        """Link neighbouring valid values, walking between those whose completions jump (in place).

        Neighbours whose completions are close (:func:`_continuous`) are linked, and so are those
        whose midpoint is completed from either side. The others are
        walked between, from each side (all pairs in one batch): a walk that gets through, or two
        walks that overlap (two branches whose valid ranges overlap), link them; otherwise the
        farthest values reached from each side join as valid values and the hole between them
        separates two runs.
        """
        ctx = self.ctx
        j = self.order[k]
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
        if pairs:  # first the midpoint from each side: one completion there links the pair
            mids = np.array([0.5 * (values_at[a] + values_at[b]) for a, b in pairs] * 2)
            starts = np.array([completions[a][0] for a, _b in pairs] + [completions[b][0] for _a, b in pairs])
            starts[:, j] = mids
            q, ok = ctx.complete(starts, self._free(k + 1), ctx.targets(self.assignment, len(starts)),
                                 ctx.scan_settings)
            left = []
            for p, (a, b) in enumerate(pairs):
                hit = [r for r in (p, p + len(pairs)) if ok[r]]
                if hit:
                    scan.add(float(mids[p]), q[hit])
                    links.add((values_at[a], values_at[b]))
                else:
                    left.append((a, b))
            pairs = left
        if not pairs:
            return
        parts = 2 ** ctx.settings.edge_steps
        t = np.arange(1, parts + 1) / parts
        walks = [(a, b) for a, b in pairs] + [(b, a) for a, b in pairs]
        grid = np.array([values_at[g] + t * (values_at[h] - values_at[g]) for g, h in walks])
        starts = np.repeat(np.array([completions[g][0] for g, _h in walks]), parts, axis=0)
        starts[:, j] = grid.reshape(-1)
        q, ok = ctx.complete(starts, self._free(k + 1), ctx.targets(self.assignment, len(starts)), ctx.scan_settings)
        q, ok = q.reshape(len(walks), parts, -1), ok.reshape(len(walks), parts)
        reached = [parts if np.all(ok[w]) else int(np.argmin(ok[w])) for w in range(len(walks))]
        for w in range(len(walks)):
            for i in range(reached[w]):
                scan.add(float(grid[w, i]), q[w, i][None])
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
            i = int(np.searchsorted(values_at, value))
            values_at.insert(i, value)
            completions.insert(i, completion)


def _continuous(a: np.ndarray, b: np.ndarray, gap: float) -> bool:
    """Whether some completion of ``a`` and some of ``b`` (at values ``gap`` apart) look like one branch.

    Their joint vectors must differ by at most ``max(0.3, 4 gap)`` in every joint.
    """
    diff = np.abs(a[:, None, :] - b[None, :, :]).max(axis=2)
    return bool(diff.min() <= max(0.3, 4.0 * abs(gap)))


class _Scan:
    """The completions of a scanned level, by value of its joint (sorted), for the values the tree picks."""

    def __init__(self, joint: int, tolerance: float):
        self.joint = joint
        self.tolerance = tolerance
        self.values: list[float] = []
        self.completions: list[np.ndarray] = []

    def add(self, value: float, completions: np.ndarray) -> None:
        """File completions under a value of the joint."""
        i = int(np.searchsorted(self.values, value))
        if i < len(self.values) and self.values[i] == value:
            self.completions[i] = _distinct(np.vstack([self.completions[i], completions]))
            return
        self.values.insert(i, value)
        self.completions.insert(i, completions)

    def completions_at(self, value: float) -> np.ndarray | None:
        """The completions filed at exactly ``value``, or None."""
        i = int(np.searchsorted(self.values, value))
        if i < len(self.values) and self.values[i] == value:
            return self.completions[i]
        return None

    def nearest(self, value: float) -> np.ndarray:
        """The completions filed at the scanned value nearest to ``value``."""
        i = int(np.argmin(np.abs(np.asarray(self.values) - value)))
        return self.completions[i]

    def neighbours(self, value: float) -> np.ndarray:
        """Starts for a value between scanned ones: the neighbours' completions and their interpolation."""
        i = int(np.searchsorted(self.values, value))
        rows = []
        lo = self.completions[i - 1] if i > 0 else None
        hi = self.completions[i] if i < len(self.values) else None
        if lo is not None and hi is not None:
            w = (value - self.values[i - 1]) / (self.values[i] - self.values[i - 1])
            rows.append((1.0 - w) * lo[0] + w * hi[0])
        for side in (lo, hi):
            if side is not None:
                rows.extend(side)
        out = np.array(rows)
        out[:, self.joint] = value
        return out


def _distinct(q: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Rows of q that differ from every earlier row by more than ``tol`` in some joint."""
    if len(q) <= 1:
        return q
    keep: list[int] = []
    for i in range(len(q)):
        if not any(np.max(np.abs(q[i] - q[k])) <= tol for k in keep):
            keep.append(i)
    return q[keep]


def _as_assignment(assignment, n: int) -> tuple[int, ...]:
    """Validate a finger assignment: a permutation of 0..n-1."""
    what = f'an assignment must be a permutation of 0..{n - 1} (assignment[i] = contact held by finger i)'
    try:
        items = [int(v) for v in assignment]
    except (TypeError, ValueError):
        raise InvalidContactsError(f'{what}, got {assignment!r}') from None
    if sorted(items) != list(range(n)):
        raise InvalidContactsError(f'{what}, got {tuple(items)}')
    return tuple(items)
