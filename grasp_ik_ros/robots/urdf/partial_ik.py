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
* **Determined** -- a multi-start search (from the known completions' elbow flips, the
  completions of the shorter prefixes, the seeds, the home posture and
  :attr:`NumericIKSettings.inner_random_starts` random configurations, all with the prefix
  imposed) finds the solutions; their distinct values of ``j`` are the finite set (a single value when
  there is one). Below a level where every remaining joint is determined, the next levels only
  filter those solutions: no numeric work.
* **Varies** -- a scan of ``j``'s range (:mod:`grasp_ik_ros.robots.urdf.scan`): samples
  completed from the nearest known completions, the ends of the valid runs walked outwards and
  refined, runs split where neighbouring completions belong to branches with a hole between
  them. The runs are the ranges (discretized by the tree at R); a value the tree picks inside one
  is completed from its scanned neighbours (or followed to by continuation). A run narrower than a
  scan step is returned as the values verified in it (a finite set).

Assignments: the cheap tests of :mod:`grasp_ik_ros.robots.urdf.pruning` first, then one batched
multi-start over every surviving assignment (a completion found = feasible).

**Lockstep**: every level is a computation that yields the completion batches it needs
(:mod:`~grasp_ik_ros.robots.urdf.steps`); :meth:`NumericContactIK.prefetch` runs the next levels of
several assignments together, their batches joined, for a search that descends them all (the
hybrid search, :func:`grasp_ik_ros.core.lockstep.descend_together`). Each assignment draws its own
random starts, so a level's domain is the same whether it is computed alone or in lockstep.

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
from grasp_ik_ros.robots.urdf.scan import ScanRecord, VerifiedDomain, distinct, scan_level, verify_values
from grasp_ik_ros.robots.urdf.steps import Need, Steps, run, together

#: A cone cosine every direction satisfies: no friction term (the placement moves the hand as it is).
NO_CONE = -2.0


@dataclass(frozen=True)
class NumericIKSettings:
    """How hard the numeric partial IK searches.

    Attributes:
        scan_samples: values of a varying joint's range completed by a scan (its limits included).
        edge_steps: bisection steps refining each end of a range (the edge error is the scan step
            divided by ``2 ** edge_steps``).
        random_starts: most random configurations tried for each assignment with the first starts.
        root_rows: random rows over all assignments with the first starts (between 4 and
            ``random_starts`` each), and again when those completed none (up to four times
            ``random_starts`` each).
        inner_random_starts: random configurations added to the multi-start searches below the root.
        placement_starts: random arm postures (with the home hand) placed as starts of the first search
            (less one per seed: the seeds are placed too).
        nearest_starts: known completions that warm-start each scan sample.
        continuation_rounds: rounds walking the ends of the valid runs past missed samples.
        value_tolerance: two values of a joint closer than this are one value of a finite set.
        rank_tolerance: singular values below this fraction of the largest count as zero.
        completion: the Levenberg-Marquardt settings of the multi-start searches and single completions.
        scan_completion: the (shorter) settings of the scans' completions, warm-started from neighbours.
        inner_completion: the settings of the multi-start searches below the root.
        placement_completion: the settings of the hand placement (a start, not an answer: a few
            iterations carry the hand near the contacts).
        seed: seed of the random starts (the same query gives the same answer).
    """

    scan_samples: int = 17
    edge_steps: int = 2
    random_starts: int = 24
    root_rows: int = 192
    inner_random_starts: int = 6
    placement_starts: int = 3
    nearest_starts: int = 1
    continuation_rounds: int = 6
    value_tolerance: float = 1e-5
    rank_tolerance: float = 1e-8
    completion: CompletionSettings = field(default_factory=CompletionSettings)
    scan_completion: CompletionSettings = field(
        default_factory=lambda: CompletionSettings(iterations=30, stall_iterations=5))
    inner_completion: CompletionSettings = field(
        default_factory=lambda: CompletionSettings(iterations=25, stall_iterations=4))
    placement_completion: CompletionSettings = field(
        default_factory=lambda: CompletionSettings(iterations=15, stall_iterations=3))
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
        self._targets: dict[tuple[tuple[int, ...], int], CompletionTargets] = {}

    # ------------------------------------------------------------------ helpers for the assignments
    def targets(self, assignment: tuple[int, ...], rows: int) -> CompletionTargets:
        """The completion targets of ``rows`` rows of one assignment (read-only views, made once per size)."""
        key = (tuple(assignment), int(rows))
        made = self._targets.get(key)
        if made is None:
            a = list(assignment)
            made = self._targets[key] = CompletionTargets.repeat(self.points[a], self.inward[a], self.cos_mu, rows)
        return made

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

    def need(self, start: np.ndarray, free: np.ndarray, targets: CompletionTargets,
             settings: CompletionSettings | None = None) -> Need:
        """The request a computation yields for a batch of completions (default settings when None)."""
        return Need(np.asarray(start, dtype=float), np.asarray(free, dtype=bool), targets,
                    settings or self.settings.completion)

    def run(self, steps: Steps):
        """Run one computation (:mod:`~grasp_ik_ros.robots.urdf.steps`), counting its completions; its result."""
        return run(steps, self.complete)

    def prefetch(self, requests: Sequence[tuple[tuple[int, ...], Sequence[float]]], resolution: int) -> None:
        """Compute the domains of several (assignment, prefix) pairs together, for their :meth:`domain` calls.

        A search that descends several assignments (the hybrid search) asks for their next
        levels at once: the scans and multi-starts of all of them run in lockstep
        (:func:`~grasp_ik_ros.robots.urdf.steps.together`), each range's values at the
        resolution completed as the tree will ask for them. The answers are those
        :meth:`NumericAssignmentIK.domain` gives one by one.
        """
        todo, asked = [], set()
        for assignment, prefix in requests:
            aik = self.assignment(assignment)
            prefix = tuple(float(v) for v in prefix)
            # a node the frontier holds for several descents (towards several references) is asked for once
            if (aik.feasible() and len(prefix) < len(aik.order) and prefix not in aik.domains
                    and (aik.assignment, prefix) not in asked):
                asked.add((aik.assignment, prefix))
                todo.append(aik._prefetch(prefix, int(resolution)))
        if todo:
            self.run(together(todo))

    # ------------------------------------------------------------------ the protocol
    def assignments(self, assignments: Sequence[tuple[int, ...]]) -> list[NumericAssignmentIK]:
        """The partial IKs of several assignments; multi-starts batched over them decide which are feasible.

        The starts of each assignment: the seeds, the home posture and the home hand on
        ``placement_starts`` random arm postures (fewer by the number of seeds), each *placed*
        (its hand carried onto the contacts by the arm alone,
        :mod:`~grasp_ik_ros.robots.urdf.placement`), the home posture and the
        middle of the ranges, and random configurations (more branches for the scans; ``root_rows``
        over all assignments, between 4 and ``random_starts`` each: on a hand with many
        assignments the rows, not the iterations, cost), all in one batch. When that completes
        none, as many random starts as make ``root_rows`` rows (up to four times ``random_starts``
        each) in a second batch.
        """
        out = [self.assignment(a) for a in assignments]
        todo = [a for a in out if a._root is None and a.refusal is None]
        if not todo:
            return out
        m = len(self.robot.joints)
        pts = np.array([self.points[list(a.assignment)] for a in todo])
        inw = np.array([self.inward[list(a.assignment)] for a in todo])
        arm = arm_joints(self.robot.kinematics)
        # the seeds (examples' grasps) stand in for random arm postures
        varied = np.repeat(self.robot.home_vector[None], max(self.settings.placement_starts - len(self.seeds), 0),
                           axis=0)
        varied[:, arm] = self.random_configurations(len(varied))[:, arm]
        base = np.vstack([self.seeds, self.robot.home_vector[None], varied])
        placed = np.zeros((len(todo), 0, m))
        if np.any(arm):
            rows = np.tile(base, (len(todo), 1))
            owner = np.repeat(np.arange(len(todo)), len(base))
            goal = placed_points(self.robot.kinematics, rows, pts[owner])
            moved, _ok = self.complete(rows, arm, CompletionTargets(goal, inw[owner], NO_CONE),
                                       self.settings.placement_completion)
            placed = moved.reshape(len(todo), len(base), m)
        r = self.robot
        plain = np.vstack([r.home_vector[None], 0.5 * (r.lower + r.upper)[None]])
        # random starts (more branches for the scans) in the same batch: one sequence of iterations
        s = self.settings
        each = int(np.clip(s.root_rows // len(todo), min(4, s.random_starts), s.random_starts))
        found = self._first_search(todo, pts, inw, [np.vstack([placed[i], plain, self.random_configurations(each)])
                                                    for i in range(len(todo))])
        if not any(len(f) for f in found):  # none feasible yet: many more random starts for each
            count = int(np.clip(s.root_rows // len(todo), s.random_starts, 4 * s.random_starts))
            more = self._first_search(todo, pts, inw, [self.random_configurations(count) for _ in todo])
            found = [distinct(np.vstack([a, b])) for a, b in zip(found, more)]
        for aik, completions in zip(todo, found):
            aik._root = completions
        return out

    def _first_search(self, todo, pts, inw, starts: list[np.ndarray]) -> list[np.ndarray]:
        """The distinct completions of each assignment from its starts (one batch)."""
        rows = np.vstack(starts)
        owner = np.concatenate([np.full(len(x), i) for i, x in enumerate(starts)])
        q, ok = self.complete(rows, np.ones(rows.shape[1], dtype=bool),
                              CompletionTargets(pts[owner], inw[owner], self.cos_mu))
        return [distinct(q[(owner == i) & ok]) for i in range(len(todo))]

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
        order: the joint indices in hierarchy order.
        known: verified completions by prefix (see :meth:`completions`).
        scans: the :class:`~grasp_ik_ros.robots.urdf.scan.ScanRecord` of each scanned level, by prefix.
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
        self.known: dict[tuple[float, ...], np.ndarray] = {}  # completions by prefix
        self._finite: set[tuple[float, ...]] = set()
        self.scans: dict[tuple[float, ...], ScanRecord] = {}
        self.domains: dict[tuple[float, ...], JointDomain] = {}
        self.unverified: set[tuple[float, ...]] = set()  # range values no completion was found for
        # the assignment's own random starts: the same whether its levels run alone or in lockstep
        self.rng = np.random.default_rng([ctx.settings.seed, *assignment])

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
        dom = self.domains.get(prefix)
        if dom is None:
            dom = self.domains[prefix] = self.ctx.run(self._domain(prefix))
        return dom

    def _domain(self, prefix: tuple[float, ...]) -> Steps:
        """:meth:`domain`'s computation (yields the completions it needs)."""
        k = len(prefix)
        name = self.robot.hierarchy[k]
        known = yield from self._completions(prefix)
        if not len(known):
            return merge_domain(name, [], [])
        if prefix in self._finite:
            return self._values(prefix, known)
        fully, alone, nullity = self._analyse(known, k)
        if fully.all():
            solutions = yield from self._multistart(prefix, known)
            self.known[prefix] = solutions
            self._finite.add(prefix)
            return self._values(prefix, solutions)
        if alone.all():
            found = known if k == 0 else (yield from self._multistart(prefix, known))
            return self._values(prefix, found)
        return (yield from scan_level(self, prefix, known, known[alone | fully], branches=bool(np.any(nullity == 1))))

    def _prefetch(self, prefix: tuple[float, ...], resolution: int) -> Steps:
        """A level's domain and the completions of its values at ``resolution`` (for ``prefetch``)."""
        dom = self.domains[prefix] = yield from self._domain(prefix)
        if isinstance(dom, VerifiedDomain) and len(dom.intervals):
            yield from verify_values(self, prefix, dom, JointDomain.discretize(dom, resolution))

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
    def free_joints(self, k: int) -> np.ndarray:
        """(m,) True for the joints below the first ``k`` of the hierarchy."""
        free = np.zeros(len(self.order), dtype=bool)
        free[self.order[k:]] = True
        return free

    def with_prefix(self, q: np.ndarray, prefix: tuple[float, ...]) -> np.ndarray:
        """Copies of the (k, m) joint vectors ``q`` with the prefix's values set."""
        q = np.array(q, dtype=float, copy=True)
        if prefix:
            q[:, self.order[:len(prefix)]] = prefix
        return q

    def _solve(self, start: np.ndarray, k: int) -> Steps:
        """Converged completions of starts whose first ``k`` hierarchy joints are fixed."""
        if not len(start):
            return start
        q, ok = yield self.ctx.need(start, self.free_joints(k), self.ctx.targets(self.assignment, len(start)))
        return q[ok]

    def completions(self, prefix: Sequence[float] = ()) -> np.ndarray:
        """(k, m) verified completions of a prefix (hierarchy order), computed from the level above when new.

        Every row puts each contact point on its contact (within the completion tolerance), holds
        the limits and the friction cones, and has the prefix's values (within
        ``value_tolerance`` for the values of a finite set). For the tree's own values
        (those :meth:`domain` returned) there is at least one row.
        """
        return self.ctx.run(self._completions(prefix))

    def _completions(self, prefix: Sequence[float]) -> Steps:
        """:meth:`completions`' computation (yields the completions it needs)."""
        prefix = tuple(float(v) for v in prefix)
        hit = self.known.get(prefix)
        if hit is not None:
            return hit
        if not prefix:
            self.feasible()
            self.known[()] = self._root
            return self._root
        parent = prefix[:-1]
        value = prefix[-1]
        j = self.order[len(parent)]
        above = yield from self._completions(parent)
        tol = self.ctx.settings.value_tolerance
        if parent in self._finite:
            out = above[np.abs(above[:, j] - value) <= tol]
        else:
            scan = self.scans.get(parent)
            if scan is not None:
                out = scan.completions_at(value)
                if out is None:
                    out = yield from self._solve(self.with_prefix(scan.neighbours(value), prefix), len(prefix))
                if not len(out):
                    out = yield from self.follow(prefix, scan.nearest(value))
            else:
                exact = above[np.abs(above[:, j] - value) <= tol]
                out = exact if len(exact) else (yield from self._solve(self.with_prefix(above, prefix), len(prefix)))
            if not len(out):
                out = yield from self._multistart(prefix, above[:0])
            out = distinct(out)
        if parent in self._finite:
            self._finite.add(prefix)
        self.known[prefix] = out
        return out

    def follow(self, prefix: tuple[float, ...], start: np.ndarray, steps: int = 40) -> Steps:
        """Completions of ``prefix`` by continuation from completions of a nearby value of its last joint.

        The last joint moves from the starts' value towards the prefix's in steps that double after
        a success and halve after a failure (a branch that varies fast, near a singular
        configuration, is followed where a single jump loses it); each step is a short completion
        from the last one reached (the scans' settings).
        """
        k = len(prefix)
        j = self.order[k - 1]
        goal = prefix[-1]
        cur = self.with_prefix(start, prefix[:-1])
        here = float(cur[0, j])
        step = goal - here
        for _ in range(steps):
            if abs(step) < 1e-12 or here == goal:
                break
            to = goal if abs(goal - here) <= abs(step) else here + step
            trial = cur.copy()
            trial[:, j] = to
            q, ok = yield self.ctx.need(trial, self.free_joints(k), self.ctx.targets(self.assignment, len(trial)),
                                        self.ctx.scan_settings)
            if np.any(ok):
                cur, here, step = q[ok], to, 2.0 * step
            else:
                step *= 0.5
        return cur if here == goal else cur[:0]

    def _multistart(self, prefix: tuple[float, ...], known: np.ndarray) -> Steps:
        """Solutions with the prefix fixed, from starts with the prefix imposed.

        The starts: the known solutions' posture flips (:meth:`UrdfRobot.flip_posture` of each
        free posture joint), the first two completions of every shorter prefix of this one (other
        branches found higher up), the seeds, home and random configurations.
        """
        ctx = self.ctx
        k = len(prefix)
        free = self.free_joints(k)
        flips = self.robot.flip_postures(known, [name for name in self.robot.posture_joints
                                                 if free[self.robot.index(name)] and len(known)])
        above = [self.known[prefix[:i]][:2] for i in range(k) if prefix[:i] in self.known]
        starts = np.vstack(flips + above + [ctx.seeds, self.robot.home_vector[None],
                                            self.random_configurations(ctx.settings.inner_random_starts)])
        q, ok = yield ctx.need(self.with_prefix(starts, prefix), free, ctx.targets(self.assignment, len(starts)),
                               ctx.settings.inner_completion)
        return distinct(np.vstack([known, q[ok]]))

    def random_configurations(self, count: int) -> np.ndarray:
        """(count, m) uniform joint vectors within the limits, from this assignment's own generator."""
        lo, hi = self.robot.lower, self.robot.upper
        return lo + self.rng.random((count, len(lo))) * (hi - lo)

    # ------------------------------------------------------------------ the kinds of level
    def _analyse(self, known: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per known completion: (every free joint determined, joint ``hierarchy[k]`` determined, nullity)."""
        free = self.free_joints(k)
        ev = self.robot.kinematics.evaluate(known, jacobian=True, free=free, compiled=True)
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
                self.known[prefix + (v,)] = solutions[np.abs(solutions[:, j] - v) <= tol]
        return merge_domain(self.robot.hierarchy[k], values, [])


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
