"""The search of the IK tree (Sec. IV-B2): the paper's three modes and ``imitate``.

See :mod:`grasp_ik_ros.core.solver` for the rules and the cost; :class:`SearchContext` is one search
(the references, the tree, the preferences) and is made by :meth:`GraspSolver.solve
<grasp_ik_ros.core.solver.GraspSolver.solve>`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import numpy as np

from grasp_ik_ros.core.coherence import BRANCH_SPAN, same_branch
from grasp_ik_ros.core.config import SearchMode, SolverParams
from grasp_ik_ros.core.domain import DomainKind, linspace
from grasp_ik_ros.core.lockstep import branch_level, descend_together, expand_together
from grasp_ik_ros.core.preferences import Preferences
from grasp_ik_ros.core.refine import REFINE_ITERATIONS, friction_cones, refine_leaves, settle_tolerances
from grasp_ik_ros.core.result import Candidate
from grasp_ik_ros.core.robot import all_assignments
from grasp_ik_ros.core.tree import IKTree, Node

__all__ = ['FINITE_BRANCHING', 'IMITATE_BEAM', 'IMITATE_FIRST_ROUND', 'IMITATE_ROUND', 'IMITATE_SPREAD',
           'REFERENCE_ASSIGNMENTS', 'REFERENCE_ITERATIONS', 'REFINE_COUNT', 'RETRY_SPREAD', 'RETRY_TARGETS',
           'SearchContext', 'WINNER_ITERATIONS', 'ZOOM_ROUNDS', 'ZOOM_VALUES']

#: A finite domain with at most this many values is searched exhaustively by the imitate mode.
FINITE_BRANCHING = 8
#: The imitate mode's descents keep at most this many nodes per level below one assignment (the nearest to the
#: example, by the cost's weighted joint distance): a four-finger hand on a numeric IK otherwise follows every
#: combination of its fingers' small finite domains (hundreds of arm completions).
IMITATE_BEAM = 16
#: The imitate mode's descents start from at most this many values of the first ranges of all the hand's
#: assignments together: each assignment gets ``IMITATE_SPREAD // n!`` of its first range's values (at least one,
#: its ends included, evenly spaced): a gripper's two assignments 4 each, a three- or four-finger hand's one. The
#: first range's choice shapes the whole arm (a redundant arm's hand roll decides its swivel).
IMITATE_SPREAD = 8
#: The imitate mode descends up to this many feasible assignments (in bound order) together, each level of all of
#: them in one batch of the numeric IK (a four-finger hand's 24 in one round: 1.6-1.7 s against 1.9-2.0 s one by one).
IMITATE_ROUND = 24
#: The first round holds this many: the feasible assignment of the lowest bound alone (usually the most probable
#: one), whose best leaf then bounds out the others before any of them is descended (the same answers as a first
#: round of IMITATE_ROUND, in a third to a half of the time: docs/benchmarks.md).
IMITATE_FIRST_ROUND = 1
#: Values of the first range the imitate mode starts from when it searches the best leaf's assignment again because
#: that leaf is not in the most probable posture (:meth:`SearchContext._posture_retry`): a posture held on one side
#: of a range's value (a redundant arm's swivel) may lie between the values the first descents tried; towards at most
#: RETRY_TARGETS references (a search widened to 5 T after collisions made 88 descents: 6 s on a UR5 + Allegro set).
RETRY_SPREAD, RETRY_TARGETS = 8, 5
#: ``refine: 1``: this many of the cheapest leaves refined (:meth:`SearchContext._refined`); 0 (default): the winner.
REFINE_COUNT = 4
#: The winner's first range searched between its grid neighbours (a closed form's first level, ``refine: 0``): this
#: many values a round, :data:`ZOOM_ROUNDS` rounds, each round's interval the two steps around the last round's best.
ZOOM_VALUES, ZOOM_ROUNDS = 33, 1
#: The assignments (of the cheapest leaves) whose references are completed onto the contacts from their own joints
#: (:meth:`SearchContext._from_references`, a numeric partial IK), and the IRLS steps refining each completion.
REFERENCE_ASSIGNMENTS, REFERENCE_ITERATIONS = 2, 12
#: IRLS steps refining a descended tree's winner (``refine: 0``): refine.py's own (they stop once no joint moves).
WINNER_ITERATIONS = REFINE_ITERATIONS
#: ``x.sum(axis)`` without np.sum's wrapper (the same reduction).
_SUM = np.add.reduce


class SearchContext:
    """One search: the references (the T examples or the home posture), the tree and the query's preferences.

    ``preferences`` (:class:`~grasp_ik_ros.core.preferences.Preferences`) are what the imitate mode's
    discrete-choice term uses; the paper's modes ignore them.
    """

    def __init__(self, solver, refs, params: SolverParams, tree: IKTree, preferences: Preferences, previous=None):
        self.solver = solver
        #: The last answer of a coherent stream (:class:`~grasp_ik_ros.core.coherence.Previous`), or None.
        self.previous = previous
        self.refs = refs
        self.params = params
        self.tree = tree
        self.d_f = refs.d_f
        self.dc = refs.dc  # [contact, t, finger]
        robot = solver.robot
        self.n = robot.n_fingers
        f_l, f_g = refs.f_local, refs.f_global
        self.w_f = params.alpha / (self.n * f_l + f_g) if (f_l or f_g) else 0.0
        self.w_c = (1.0 - params.alpha) / max(f_l, 1)
        self.ex_q = refs.joints
        imitate = params.mode is SearchMode.IMITATE and not refs.cold  # (the paper's modes: its hierarchy)
        self.weights = solver.joint_weights() if imitate else None  # (the imitate mode's, chosen on the examples)
        rel = self.weights.relevance if imitate else params.decay ** solver._rank
        self.w_j = params.joint_weight * rel / solver._spans
        self.preferences = preferences
        #: The most probable posture: the descents also go towards a reference in it (:meth:`_descent_targets`).
        self.posture = preferences.posture
        self._ref_postures = robot.postures_of(refs.joints)
        self._fixed: dict | None = None  # assignment -> fixed_terms, when computed for every assignment at once
        self._votes: dict = {}  # assignment -> its :meth:`_assignment_votes` term (the preferences do not change)
        self._d_ts: dict = {}  # contact -> :meth:`d_t` as floats; assignment -> {t: :meth:`a_term`} (_ranked's)
        self._a_terms: dict = {}
        #: Branch and bound on (k_best 1): assignments whose bound reaches the best leaf are not searched.
        self.bounded = True
        #: Whether the bound left an assignment or a first level's leaves unsearched (the solver searches them
        #: when every candidate failed the answer's check: the bound came from leaves that were no answer).
        self.pruned = False
        #: A coherent solve's warm leaf (:meth:`_warm_start`), or None.
        self._warm: Candidate | None = None
        #: id of a candidate -> whether it passed the answer's check (:meth:`_verified_bar`).
        self._verdicts: dict[int, bool] = {}
        self._bar: tuple | None = None  # ((list, length) seen, the bar) of the last _verified_bar
        #: The unchecked bar (the solver's choice): :meth:`_verified_bar` is the cheapest leaf so far (``unchecked``:
        #: it pruned). It prunes only assignments whose every leaf costs at least the cheapest kept: when that one is
        #: the answer and no tree was ``descended``, the checked bar's answer too (else the solver searches again).
        self.unchecked_bar = False
        self.unchecked = False
        self.descended = False
        self.first_passed = False  # (the solver's: whether the answer was the cheapest candidate)

    # -- costs
    def d_t(self, contact: int) -> np.ndarray:
        """Eq. 11 for finger 1 on ``contact`` against each of the T examples."""
        return self.w_f * self.d_f + self.w_c * self.dc[contact, :, 0]

    def a_term(self, assignment, t: int) -> float:
        """The assignment term of the total cost: contact distances of fingers 1..n-1 to example t (eq. 10)."""
        return self.w_c * float(sum(self.dc[assignment[k], t, k] for k in range(self.n - 1)))

    def fixed_terms(self, assignment) -> np.ndarray:
        """(T,) the feature and assignment terms of the total cost against each of the T examples."""
        k = self.n - 1
        a_terms = self.dc[list(assignment[:k]), :, list(range(k))].sum(axis=0) if k else np.zeros(len(self.d_f))
        return self.w_f * self.d_f + self.w_c * a_terms

    def every_fixed_terms(self, assignments: list) -> np.ndarray:
        """(P, T) :meth:`fixed_terms` of several assignments in one gather (the same numbers, row by row)."""
        k = self.n - 1
        if not k:
            return np.broadcast_to(self.w_f * self.d_f, (len(assignments), len(self.d_f)))
        idx = np.array([a[:k] for a in assignments], dtype=int).reshape(len(assignments), k)
        a_terms = self.dc[idx, :, np.arange(k)].sum(axis=1)  # (P, k, T) summed over k, as fixed_terms does
        return self.w_f * self.d_f + self.w_c * a_terms

    def total(self, assignment, q, t: int) -> tuple[float, dict]:
        """The total cost of a leaf against example t, and its terms (the paper's; no discrete-choice term)."""
        a_term = self.a_term(assignment, t)
        j_term = float(np.sum(self.w_j * np.abs(q - self.ex_q[t])))
        f_term = self.w_f * float(self.d_f[t])
        terms = {'features': f_term, 'assignment': a_term, 'joints': j_term,
                 'd_T': float(self.d_t(assignment[0])[t])}
        return f_term + a_term + j_term, terms

    # -- search
    def search(self) -> list[Candidate]:
        """The candidate leaves of the parameters' mode, cheapest first."""
        search = {SearchMode.HEURISTIC: self._heuristic, SearchMode.HYBRID: self._hybrid,
                  SearchMode.FULL: self._full, SearchMode.IMITATE: self._imitate}[self.params.mode]
        cands = search()
        cands.sort(key=lambda c: (c.cost, c.assignment))
        return cands

    def _descend_joints(self, node: Node, t: int, alternatives: bool) -> list[Candidate]:
        """Greedy descent of the joint levels towards example t; optional runner-up branches."""
        tree = self.tree
        robot = self.solver.robot
        target = self.ex_q[t]
        out = []
        stack = [(node, alternatives)]
        while stack:
            cur, alt = stack.pop()
            while not tree.is_leaf(cur):
                kids = tree.children(cur)
                assert kids, f'dead end at level {cur.level}: every node must have a completion'
                j = robot.index(tree.level_joint(cur.level + 1))
                d = np.array([abs(k.value - target[j]) for k in kids])
                order = np.argsort(d, kind='stable')
                if alt and len(kids) > 1 and len(kids) <= 4:
                    stack.append((kids[order[1]], False))
                cur = kids[order[0]]
            q = tree.solution(cur)
            cost, terms = self.total(cur.assignment, q, t)
            out.append(Candidate(cur.assignment, q, t, cost, terms, cur))
        return out

    def _assignment_descent(self, t: int, first: Node) -> Node:
        """Greedy descent of the assignment levels below ``first`` with d_C to example t."""
        tree = self.tree
        cur = first
        while cur.level < self.n - 1:
            kids = tree.children(cur)
            assert kids, 'dead end in the assignment levels'
            k = cur.level  # finger index (0-based) of the children
            d = [self.dc[c.value, t, k] for c in kids]
            cur = kids[int(np.argmin(d))]
        return cur

    def _heuristic(self) -> list[Candidate]:
        tree = self.tree
        level1 = tree.children(tree.root)
        assert level1, 'no feasible first-level node'
        best = None
        for node in level1:
            dt = self.d_t(node.value)
            t = int(np.argmin(dt))
            if best is None or dt[t] < best[0]:
                best = (dt[t], node, t)
        _, node, t = best
        leaf_parent = self._assignment_descent(t, node)
        return self._descend_joints(leaf_parent, t, self.params.k_best > 1)

    def _assignment_leaves(self) -> list[Node]:
        tree = self.tree
        out = []
        stack = [tree.root]
        while stack:
            cur = stack.pop()
            if cur.level == self.n - 1:
                out.append(cur)
                continue
            stack.extend(reversed(tree.children(cur)))
        return out

    def _hybrid(self) -> list[Candidate]:
        leaves = self._assignment_leaves()
        ts = [int(np.argmin(self.d_t(leaf.assignment[0]))) for leaf in leaves]
        # the greedy paths first, every assignment's levels together (a numeric IK batches them)
        descend_together(self.tree, leaves, [self.ex_q[t] for t in ts])
        cands = []
        for leaf, t in zip(leaves, ts):
            cands.extend(self._descend_joints(leaf, t, self.params.k_best > 1))
        return cands

    def _descend_branching(self, node: Node, t: int) -> np.ndarray:
        """The leaves below ``node`` by :func:`~grasp_ik_ros.core.lockstep.branch_level`'s rule, towards example t.

        Every value of a finite domain of at most :data:`FINITE_BRANCHING` values, the value nearest
        example t in a range; at most :data:`IMITATE_BEAM` children kept per level, those nearest
        example t (the weighted joint distance of the cost).

        Returns:
            (N, m) the leaves' joint vectors.
        """
        tree = self.tree
        out = []
        frontier = [] if tree.is_leaf(node) else [(node, 0, 0.0)]
        if tree.is_leaf(node):
            out.append(tree.solution(node))
        while frontier:
            frontier, leaves = branch_level(tree, frontier, [self.ex_q[t]], FINITE_BRANCHING, IMITATE_BEAM, self.w_j)
            out.extend(tree.solution(leaf) for leaf, _i, _c in leaves)
        return np.array(out).reshape(-1, len(self.solver.robot.joints))

    def _first_level_leaves(self, leaf: Node, best: float = math.inf) -> np.ndarray | None:
        """Every leaf below the first joint level's discretized values, from the partial IK in one batch.

        None when the assignment's partial IK has no ``first_level_leaves`` (the tree is then descended).
        With one answer asked for (k_best = 1), no leaf (an empty array) when the first level's values
        already bound every leaf's cost at ``best`` or more (:meth:`_first_level_bound`): the batch is not made.
        """
        aik = self.tree.assignment_ik(leaf.assignment)
        complete = getattr(aik, 'first_level_leaves', None)
        if complete is None:
            return None
        values = [k.value for k in self.tree.children(leaf)]
        if self.params.k_best == 1 and values and best < math.inf and self._first_level_bound(leaf, values) >= best:
            return np.zeros((0, len(self.solver.robot.joints)))
        qs = self._batch_leaves(aik, values)
        if qs is None:
            return None
        self.tree.count_batch_leaves(len(qs))
        return qs if len(qs) else None

    def _batch_leaves(self, aik, values) -> np.ndarray | None:
        """``(k, m)`` the leaves ``aik.first_level_leaves`` gives below ``values``, concatenated (None: none batched).

        From its ``first_level_rows`` when it has one (the same leaves as one array).
        """
        rows = getattr(aik, 'first_level_rows', None)
        if rows is not None:
            return rows(values, self.params.resolution)
        sols = aik.first_level_leaves(values, self.params.resolution)
        if sols is None:
            return None
        return np.concatenate(sols) if sols else np.zeros((0, len(self.solver.robot.joints)))

    def _first_level_bound(self, leaf: Node, values: list) -> float:
        """A lower bound of the cost of every leaf below ``leaf`` whose first joint takes one of ``values``.

        A leaf's cost against example t is at least the fixed terms (features, assignment, vote) plus
        the first joint's share of the joint term, ``w_j |v - q_t|`` for its value v; the posture term
        and the other joints' shares are >= 0.
        """
        joint = self.solver.robot.index(self.tree.level_joint(leaf.level + 1))
        gap = np.abs(np.asarray(values, dtype=float)[:, None] - self.ex_q[None, :, joint]).min(axis=0)  # (T,)
        fixed = self._fixed.get(leaf.assignment) if self._fixed else None
        return float(np.min((self.fixed_terms(leaf.assignment) if fixed is None else fixed) + self.w_j[joint] * gap))

    def _ranked(self, assignment, qs: np.ndarray) -> list[Candidate]:
        """Leaves of one assignment scored against every one of the T examples, the best kept as candidates.

        A leaf's cost is the total cost against the example it is closest to (as the full
        search scores it) plus the discrete-choice term: ``posture_weight (1 - P(posture) / max P)`` of its
        posture and the same of its assignment (:meth:`_assignment_votes`, in its fixed terms). Kept:
        the cheapest few and the cheapest of each posture (the answer, alternatives, and spares
        should the check of the answer fail). In a coherent solve, the leaves of the last answer's assignment and
        posture are marked ``warm`` when the last choice has no warm leaf (:meth:`_warm_start`): they count
        ``coherence_margin`` less (:meth:`_effective`, the hysteresis).
        """
        robot = self.solver.robot
        total = self._totals(assignment, qs)
        ts = np.argmin(total, axis=1)
        postures = robot.postures_of(qs)
        off = self.preferences.posture_costs(postures)
        cost = total.min(axis=1) + self.params.posture_weight * off  # (the values at ts)
        prev = self.previous
        # (only when the last choice has no warm leaf: that one follows the contacts continuously, a grid leaf does not)
        last = prev is not None and self._warm is None and tuple(assignment) == tuple(prev.assignment)
        near = same_branch(qs, prev.q, self.solver._spans) if last else None  # (another branch's: a switch)
        order = np.argsort(cost, kind='stable').tolist()
        keep = order[: 2 * self.params.k_best + 2]
        for p in set(postures):
            first = next(i for i in order if postures[i] == p)
            if first not in keep:
                keep.append(first)
        # the kept leaves' terms as :meth:`total` gives them (the same operations), the per-example ones once
        vote = self._votes.get(assignment)
        if vote is None:
            vote = self._votes[assignment] = float(self._assignment_votes([assignment])[0])
        d_t = self._d_ts.get(assignment[0])
        if d_t is None:
            d_t = self._d_ts[assignment[0]] = self.d_t(assignment[0]).tolist()
        kept_ts = ts[keep].tolist()
        a_terms = self._a_terms.setdefault(assignment, {})
        for t in kept_ts:
            if t not in a_terms:
                a_terms[t] = self.a_term(assignment, t)
        j_terms = _SUM(self.w_j * np.abs(qs[keep] - self.ex_q[kept_ts]), axis=1).tolist()  # (np.sum's reduction)
        out = []
        for i, t, j_term in zip(keep, kept_ts, j_terms):
            f_term = self.w_f * float(self.d_f[t])
            posture = self.params.posture_weight * float(off[i])
            terms = {'features': f_term, 'assignment': a_terms[t], 'joints': j_term, 'd_T': d_t[t],
                     'posture': posture, 'assignment_vote': vote}
            out.append(Candidate(assignment, qs[i].copy(), t, f_term + a_terms[t] + j_term + posture + vote, terms,
                                 None, bool(last and near[i] and postures[i] == prev.posture)))
        return out

    def _imitate(self) -> list[Candidate]:
        """Assignments in the order of their cost bound, until the bound exceeds the best leaf found.

        Per assignment, every leaf below the first joint level's values (the partial IK's
        batched first_level_leaves, or the tree descended: every value of a finite domain, ranges
        greedily towards the nearest example, at most :data:`IMITATE_BEAM` nodes per level) is scored
        against every one of the T examples. The descended assignments go in rounds of
        :data:`IMITATE_ROUND` feasible ones, each round's levels made together (a numeric IK batches
        them), the first round the lowest bound's alone (:data:`IMITATE_FIRST_ROUND`); the bound is checked
        before each assignment joins a round. With one distinct answer
        asked for (k_best = 1), an assignment whose feature and assignment terms alone (at the best
        example) cost more than the best leaf so far cannot win, so its feasibility is never decided
        (branch and bound); with k_best > 1 every assignment is searched. The descents' references and
        starts: :meth:`_descent_targets`, :meth:`_spread_starts`.
        """
        tree = self.tree
        assignments = all_assignments(self.n)
        fixed = self.every_fixed_terms(assignments) + self._assignment_votes(assignments)[:, None]
        self._fixed = dict(zip(assignments, fixed))
        bounds = fixed.min(axis=1).tolist()
        last = tuple(self.previous.assignment) if self.previous is not None else None  # (a coherent solve's)
        bounds = [b - self.params.coherence_margin * (a == last) for b, a in zip(bounds, assignments)]  # (hysteresis)
        bounded = sorted(zip(bounds, assignments))
        lazy = getattr(tree.ctx, 'lazy_assignments', False)  # (the first searched alone, then the rest at once)
        if not lazy:
            tree.prepare()  # every assignment's partial IK at once; feasibility is asked below, in bound order
        cands: list[Candidate] = self._warm_start()
        # another leaf replaces a coherent solve's warm one only when cheaper by the margin: the bound starts there
        best = min([math.inf] + [self._effective(c) for c in cands])
        spread = max(1, IMITATE_SPREAD // len(assignments))
        pending = list(bounded)
        first_round, searched = True, 0
        while pending:
            # the next IMITATE_ROUND feasible assignments (bound order) are descended together: a
            # numeric IK makes one level of all of them at once
            batch = []
            size = IMITATE_FIRST_ROUND if first_round else IMITATE_ROUND
            first_round = False
            while pending and len(batch) < size:
                bound, assignment = pending.pop(0)
                if self.params.k_best == 1 and self.bounded and bound >= best:
                    best = self._verified_bar(cands)  # a bound set by leaves that fail the check prunes nothing
                if self.params.k_best == 1 and self.bounded and bound >= best:
                    self.pruned = True
                    pending = []
                    break
                if self.params.k_best == 1 and self.bounded and self._warm_kept(assignment, bound, best):
                    self.pruned = True
                    continue
                if lazy and searched == 1:  # a second assignment is searched: the rest in one batch
                    tree.prepare([assignment] + [a for _b, a in pending])
                searched += 1
                leaf = tree.assignment_leaf(assignment)
                if leaf is None:
                    continue
                qs = self._first_level_leaves(leaf, best if self.bounded else math.inf)
                if qs is not None and not len(qs) and self.bounded and best < math.inf:
                    bar = self._verified_bar(cands)
                    if bar > best:  # bounded out by leaves that fail the check: with the verified bar instead
                        best = bar
                        qs = self._first_level_leaves(leaf, best)
                if qs is not None:
                    self.pruned |= not len(qs) and best < math.inf
                    if len(qs):  # (none: bounded out)
                        found = self._ranked(assignment, qs)
                        cands.extend(found)
                        best = min([best] + [self._effective(c) for c in found])
                else:
                    batch.append((assignment, leaf, self._descent_targets(assignment)))
            self.descended |= bool(batch)
            for found in self._descend_batch(batch, spread):
                cands.extend(found)
                best = min([best] + [self._effective(c) for c in found])
        for more in (self._posture_retry, self._from_references):
            found = more(cands)
            self.descended |= bool(found)
            cands.extend(found)
        cands.extend(self._refined(cands))
        return cands

    def _from_references(self, cands: list[Candidate]) -> list[Candidate]:
        """Leaves started from the references' own joints: each of the T examples completed onto the contacts, refined.

        Where the tree is descended (a numeric partial IK's ``complete``, ``targets``), in the REFERENCE_ASSIGNMENTS
        assignments of the cheapest leaves: each reference completed from itself (contacts, limits, cones), moved down
        the joint term within the cones (``refine_leaves``, REFERENCE_ITERATIONS steps), both scored: starts that move
        with the contacts (a descent's basin did not: 23 of 31 unstable Panda answers, bench.stability's ``missed``).
        """
        ctx = self.tree.ctx
        complete, targets = getattr(ctx, 'complete', None), getattr(ctx, 'targets', None)
        if not cands or complete is None or targets is None or not np.any(self.w_j > 0):
            return []
        cheapest: dict = {}
        for c in cands:
            cheapest[c.assignment] = min(cheapest.get(c.assignment, math.inf), self._effective(c))
        chosen = sorted(cheapest, key=lambda a: (cheapest[a], a))[:REFERENCE_ASSIGNMENTS]
        robot, tol = self.solver.robot, self.params.tolerance
        out = []
        for assignment in chosen:
            start = np.array(self.ex_q, dtype=float)
            q, ok = complete(start, np.ones(start.shape[1], dtype=bool), targets(tuple(assignment), len(start)))
            rows = np.flatnonzero(ok)
            if not len(rows):
                continue
            pts = np.repeat(self.tree.contacts.points[list(assignment)][None], len(rows), axis=0)
            refined, error = refine_leaves(robot, q[rows], self.ex_q[rows], pts, self.w_j, with_error=True,
                                           iterations=REFERENCE_ITERATIONS, error=0.1 * tol,
                                           cones=self._cones([assignment] * len(rows)))
            out.extend(self._ranked(assignment, np.concatenate([q[rows], refined[error <= tol]])))
        return out

    def _cones(self, leaves: list):  # refine_leaves' friction cones of leaves (or assignments)
        return friction_cones(self.tree.contacts.normals, leaves, self.params.friction)

    def _effective(self, c: Candidate) -> float:
        """A leaf's cost in the choice of the answer: less the margin for the last answer's choice (hysteresis)."""
        return c.cost - (self.params.coherence_margin if c.warm else 0.0)

    def _verified_bar(self, cands: list[Candidate]) -> float:
        """The branch and bound's bar: the effective cost of the cheapest leaf that passes the answer's check.

        The answer's check (:meth:`~grasp_ik_ros.core.robot.Robot.violations`: contacts, limits, friction cones,
        collisions) is made in that order, only as far as the first leaf that passes (its verdicts kept for the next
        call); the solver checks the answer again. A bar set by leaves that fail it (a hand's links in the object)
        pruned the assignment of the cheapest answer in some solves and not in others: a noisy copy of a set could
        change the answer's assignment while its optimum stayed (UR5 + Allegro stream, ``bench.stability``).
        """
        if self.unchecked_bar:
            self.unchecked = True
            return min([math.inf] + [self._effective(c) for c in cands])
        if self._bar is not None and self._bar[0] == (id(cands), len(cands)):  # the list only grows: none new
            return self._bar[1]
        robot, contacts, params = self.solver.robot, self.tree.contacts, self.params
        bar = math.inf
        for c in sorted(cands, key=lambda c: (self._effective(c), c.assignment)):
            ok = self._verdicts.get(id(c))
            if ok is None:
                ok = self._verdicts[id(c)] = not robot.violations(c.q, contacts, c.assignment, params.friction,
                                                                  params.tolerance)
            if ok:
                bar = self._effective(c)
                break
        self._bar = ((id(cands), len(cands)), bar)
        return bar

    def _warm_kept(self, assignment, bound: float, best: float) -> bool:
        """Whether a coherent solve need not search the warm leaf's assignment: no leaf of it can replace the warm one.

        Its leaves in the warm leaf's posture are the same choice (the warm leaf stays, the joints follow the
        contacts); those of another posture cost at least the bound plus that posture's discrete-choice term, and
        must come under the bar (the warm leaf's cost less the margin).
        """
        warm = self._warm
        if warm is None or assignment != warm.assignment:
            return False
        robot = self.solver.robot
        others = [p for p in robot.postures if p != robot.posture(warm.q)]
        floor = float(np.min(self.preferences.posture_costs(others))) if others else math.inf
        # (the bound is the assignment's less the margin, as its leaves of the kept posture count: the others do not)
        return bound + self.params.coherence_margin + self.params.posture_weight * floor >= best

    def _warm_start(self) -> list[Candidate]:
        """A coherent solve's first leaf: the last answer's joints put onto the new contacts, scored.

        From the anchor (the answer where the stream took this choice: its projection is a function of the contacts
        alone, so the joints do not random-walk along the redundancy), else from the last joints when the anchor's do
        not reach the new contacts or fail the check. Below a closed form's first level (``first_level_leaves``) the
        projection is the exact leaf at the anchor's value of that joint nearest the anchor (one batched evaluation);
        elsewhere, or when that value has no leaf near it, minimum-norm Gauss-Newton steps (refined too with
        ``refine: 1``); when that fails the check, the partial IK's completion from it (:meth:`_warm_completions`).
        And the other choices the stream remembers (:class:`~grasp_ik_ros.core.coherence.Previous`: ``before``, the one
        it held before its last switch, when the last choice's projection fails; ``seen``, one a solve found cheaper
        once, waiting for confirmation) projected the same way, as plain leaves (not marked): a switch to an answer
        whose joints fail on the next copy (a shallow self-collision) goes back to where the stream was, not to
        whatever the search finds first; a cheaper choice seen once is found again on the next copy. Empty without a
        last answer, or when nothing reaches the contacts and passes.
        The leaf keeps the last assignment; its posture is whatever the joints moved to. It is marked ``warm``:
        another leaf (of any choice) replaces it only when cheaper by ``coherence_margin``, so the joints follow the
        contacts continuously while no leaf is clearly better (the solver's hysteresis, ``GraspSolver._result``).
        """
        prev = self.previous
        if prev is None:
            return []
        out = []
        q = self._projected(prev.assignment, [prev.q if prev.anchor is None else prev.anchor, prev.q])
        if q is not None:
            out = self._ranked(prev.assignment, q[None])[:1]
            out[0].warm = True
            self._warm = out[0]
        # the other choices the stream remembers, unmarked: the one it left (when the last one fails), one seen once
        for other in (getattr(prev, 'before', None) if not out else None, getattr(prev, 'seen', None)):
            if other is not None:
                q = self._projected(other.assignment, [other.q if other.anchor is None else other.anchor])
                if q is not None:
                    out.extend(self._ranked(other.assignment, q[None])[:1])
        self._verdicts.update((id(c), True) for c in out)  # (_projected checked them)
        return out  # empty: the joints did not reach the new contacts, a fresh search decides

    def _projected(self, assignment, starts: list) -> np.ndarray | None:
        """The first of ``starts`` (joint vectors) put onto the contacts in ``assignment`` that passes the check.

        See :meth:`_warm_start` (the closed form's leaf, else Gauss-Newton steps, else the partial IK's completion).
        """
        robot = self.solver.robot
        q0 = np.array(starts, dtype=float)
        qs = self._warm_leaves(assignment, q0)
        if qs is None:
            pts = np.repeat(self.tree.contacts.points[list(assignment)][None], len(q0), axis=0)
            t = int(np.argmin(self.fixed_terms(assignment) + np.abs(q0[:1] - self.ex_q) @ self.w_j))
            qs, error = refine_leaves(robot, q0, self.ex_q[[t] * len(q0)], pts, self.w_j, with_error=True,
                                      iterations=REFINE_ITERATIONS if self.params.refine else 0,
                                      error=0.1 * self.params.tolerance, cones=self._cones([assignment] * len(q0)))
            qs = [q for q, e in zip(qs, error) if e <= self.params.tolerance]
        contacts, params = self.tree.contacts, self.params
        for q in itertools.chain(qs, self._warm_completions(assignment, qs[:1] if len(qs) else q0[:1])):
            # the anchor's first: a warm leaf that fails the check must not set the bar (it would prune)
            if not robot.violations(q, contacts, assignment, params.friction, params.tolerance):
                return q
        return None

    def _warm_completions(self, assignment, starts) -> Iterator[np.ndarray]:
        """The partial IK's own completion (``complete``: contacts, limits, friction cones) from ``starts``, lazily.

        For a warm start whose projection fails the check: an answer on the edge of a friction cone (the cost pulls
        the fingers there) leaves the cone when a normal turns by a degree, and the minimum-norm projection does not
        look at the cones (UR5 + Allegro stream: 2 of 12 copies switched so). The completion of the numeric partial
        IK (``tree.ctx.complete`` and ``targets``, when it has them) starts from the projection and keeps the leaf
        only when it lands within a tenth of every joint's span (the same branch).
        """
        ctx = self.tree.ctx
        complete, targets = getattr(ctx, 'complete', None), getattr(ctx, 'targets', None)
        if complete is None or targets is None or not len(starts):
            return
        start = np.array(starts, dtype=float)
        q, ok = complete(start, np.ones(start.shape[1], dtype=bool), targets(tuple(assignment), len(start)))
        for row, good, s in zip(q, ok, start):
            if good and np.max(np.abs(row - s) / self.solver._spans) <= BRANCH_SPAN:
                yield row

    def _warm_leaves(self, assignment, q0: np.ndarray) -> list[np.ndarray] | None:
        """The closed form's leaf nearest each row at its first-level value (None: no closed form, or no leaf).

        A row's value, else (outside the new contacts' domain: an answer on a range's end) the nearest value of the
        domain's grid (the ends are in it), both in one batched evaluation. A leaf farther than a tenth of a
        joint's span from the row is of another branch: none for that row. None when no row has a leaf (the
        Gauss-Newton projection is tried instead).
        """
        complete = getattr(self.tree.assignment_ik(assignment), 'first_level_leaves', None)
        leaf = self.tree.assignment_leaf(assignment) if complete is not None else None
        if leaf is None:
            return None
        joint = self.solver.robot.index(self.tree.level_joint(leaf.level + 1))
        grid = np.array([k.value for k in self.tree.children(leaf)])
        if not len(grid):
            return None
        values = [(float(q[joint]), float(grid[np.argmin(np.abs(grid - q[joint]))])) for q in q0]
        sols = complete([v for pair in values for v in pair], self.params.resolution) or []
        spans = self.solver._spans
        out = []
        for i, q in enumerate(q0):
            for found in sols[2 * i: 2 * i + 2]:
                gap = np.max(np.abs(found - q) / spans, axis=1) if len(found) else np.zeros(0)
                if len(gap) and gap.min() <= BRANCH_SPAN:
                    out.append(found[int(np.argmin(gap))])
                    break
        return out or None

    def _refined(self, cands: list[Candidate]) -> list[Candidate]:
        """The :data:`REFINE_COUNT` cheapest leaves refined continuously (:mod:`grasp_ik_ros.core.refine`), scored.

        Each is moved along its contact manifold down the joint term towards its own reference, then scored
        against every one of the T examples as any leaf (:meth:`_ranked`): a grid value of a range is replaced
        by the cost's optimum near it, so small changes of the contacts move the answer a little.
        """
        if not cands or not np.any(self.w_j > 0):
            return []
        if self._warm is not None and min(cands, key=lambda c: (self._effective(c), c.assignment)) is self._warm:
            return []  # a coherent solve keeps its warm leaf: refining would move it off the stream's joints
        if not self.params.refine:
            return self._winner(cands)
        top = sorted(cands, key=lambda c: (c.cost, c.assignment))[:REFINE_COUNT]
        pts = self.tree.contacts.points
        qs = refine_leaves(self.solver.robot, np.array([c.q for c in top]), self.ex_q[[c.example_index for c in top]],
                           np.array([pts[list(c.assignment)] for c in top]), self.w_j, cones=self._cones(top))
        out = []
        for assignment in dict.fromkeys(c.assignment for c in top):
            rows = [i for i, c in enumerate(top) if c.assignment == assignment]
            out.extend(self._ranked(assignment, qs[rows]))
        return out

    def _winner(self, cands: list[Candidate]) -> list[Candidate]:
        """``refine: 0``: the cheapest leaf refined alone, so the answer is not left on a grid value of a range.

        Below a closed form's first level (``first_level_leaves``): that range between the winner's grid neighbours,
        ZOOM_VALUES exact leaves in one batch (a sixteenth of the grid's step; ZOOM_ROUNDS rounds, each around the last
        one's best). Elsewhere (a descended tree): the leaf moved along its contact manifold down the joint term within
        the cones (``refine_leaves``, WINNER_ITERATIONS steps). Scored as any leaf (``bench.stability``: one-shot).
        """
        best = min(cands, key=lambda c: (self._effective(c), c.assignment))
        leaf = self.tree.assignment_leaf(best.assignment)
        aik = self.tree.assignment_ik(best.assignment)
        if leaf is None or getattr(aik, 'first_level_leaves', None) is None:
            pts = self.tree.contacts.points[list(best.assignment)][None]
            q = refine_leaves(self.solver.robot, best.q[None], self.ex_q[[best.example_index]], pts, self.w_j,
                              iterations=WINNER_ITERATIONS, settle=settle_tolerances(self.solver.robot),
                              cones=self._cones([best.assignment]))
            return self._ranked(best.assignment, q)
        kids = self.tree.children(leaf)
        if leaf.children_domain is not DomainKind.RANGE:
            return []
        joint = self.solver.robot.index(self.tree.level_joint(leaf.level + 1))
        grid = np.array(sorted(k.value for k in kids))
        v = float(best.q[joint])
        below, above = grid[grid < v], grid[grid > v]
        lo, hi = float(below[-1]) if len(below) else v, float(above[0]) if len(above) else v
        q, cost = best.q, best.cost
        for _ in range(ZOOM_ROUNDS):
            if not hi > lo:
                break
            qs = self._batch_leaves(aik, linspace(lo, hi, ZOOM_VALUES))  # (np.linspace, less Python)
            if qs is None or not len(qs):
                break
            self.tree.count_batch_leaves(len(qs))
            costs = self._costs(best.assignment, qs)
            i = int(np.argmin(costs))
            if costs[i] < cost - 1e-12 * max(1.0, abs(cost)):
                q, cost = qs[i], float(costs[i])
            v, step = float(q[joint]), (hi - lo) / (ZOOM_VALUES - 1)
            lo, hi = max(lo, v - step), min(hi, v + step)
        return [] if q is best.q else self._ranked(best.assignment, q[None])

    def _totals(self, assignment, qs: np.ndarray) -> np.ndarray:
        """(N, T) each leaf's cost against each of the T examples: the fixed terms plus the joint term."""
        fixed = self._fixed.get(assignment) if self._fixed else None
        joints = np.abs(qs[:, None, :] - self.ex_q[None, :, :]) @ self.w_j
        return (self.fixed_terms(assignment) if fixed is None else fixed)[None, :] + joints

    def _costs(self, assignment, qs: np.ndarray) -> np.ndarray:
        """(N,) the leaves' costs as :meth:`_ranked` scores them, nothing kept (the assignment vote: in _fixed)."""
        total = self._totals(assignment, qs)
        off = self.preferences.posture_costs(self.solver.robot.postures_of(qs))
        return total.min(axis=1) + self.params.posture_weight * off

    def _descend_batch(self, batch: list, spread: int) -> list[list[Candidate]]:
        """Per ``(assignment, leaf, targets)`` of ``batch``, the ranked leaves of its descents.

        The descents start below the first range of each assignment (``spread`` values of it,
        :meth:`_spread_starts`) and go towards each of its targets (reference indices); the nodes they
        visit are made each level together for the whole batch.
        """
        if not batch:
            return []
        starts = self._spread_starts([leaf for _a, leaf, _ts in batch], spread)
        pairs = [(node, t) for (_a, _leaf, ts), nodes in zip(batch, starts) for node in nodes for t in ts]
        expand_together(self.tree, [node for node, _t in pairs], [self.ex_q[t] for _n, t in pairs],
                        FINITE_BRANCHING, IMITATE_BEAM, self.w_j)
        return [self._ranked(assignment, np.concatenate([self._descend_branching(node, t) for node in nodes
                                                         for t in ts]))
                for (assignment, _leaf, ts), nodes in zip(batch, starts)]

    def _posture_retry(self, cands: list[Candidate]) -> list[Candidate]:
        """The best leaf's assignment searched again when that leaf is not in the most probable posture.

        From :data:`RETRY_SPREAD` values of the assignment's first range, towards the references in the most probable
        posture (every reference when none is; the :data:`RETRY_TARGETS` of least d_T): the descents below one value
        of a range keep the value nearest their reference's, and a posture held on one side of a range (a redundant
        arm's swivel) may lie between the values tried. Only where the tree is descended (a numeric partial IK).
        """
        if not cands:
            return []
        best = min(cands, key=lambda c: (c.cost, c.assignment))
        robot = self.solver.robot
        if robot.posture(best.q) == self.posture or min(cands, key=self._effective).warm:
            return []  # (a coherent solve holding the last answer's posture: the stream keeps it)
        leaf = self.tree.assignment_leaf(best.assignment)
        if leaf is None or getattr(self.tree.assignment_ik(best.assignment), 'first_level_leaves', None) is not None:
            return []
        targets = [t for t, p in enumerate(self._ref_postures) if p == self.posture] or list(range(len(self.ex_q)))
        if len(targets) > RETRY_TARGETS:  # (the nearest, in their order)
            d_t = self.d_t(best.assignment[0])
            targets = sorted(sorted(targets, key=lambda t: (d_t[t], t))[:RETRY_TARGETS])
        return self._descend_batch([(best.assignment, leaf, targets)], RETRY_SPREAD)[0]

    def _assignment_votes(self, assignments: list) -> np.ndarray:
        """(P,) the imitate mode's assignment term: ``posture_weight (1 - P(a) / max P)`` of each assignment.

        P is the preference model's (0 for every assignment when it leaves them to the costs). The term is
        in the assignments' fixed terms, so it also orders the assignments' search (their bounds).
        """
        return self.params.posture_weight * self.preferences.assignment_costs(assignments)

    def _spread_starts(self, leaves: list[Node], spread: int) -> list[list[Node]]:
        """Per assignment leaf, the nodes its descents start from: ``spread`` values of its first range.

        The levels of a single value below the assignment are walked down (each level for every
        leaf together, :meth:`~grasp_ik_ros.core.robot.ContactIK.prefetch` when the partial IK has it);
        at the first range the descents start from ``spread`` of its discretized values (evenly spaced, its
        ends included), as below the first joint level of ``first_level_leaves``: a greedy choice in
        the first range that shapes the whole arm (a redundant arm's hand roll decides its swivel
        below) would otherwise follow the reference's raw joint value, which depends on where its
        object lay. With a spread of one, or at a finite domain of several values (a hand's finger
        joints) or a leaf, the descents start where the walk stopped (the range greedy, as before).
        """
        tree = self.tree
        prefetch = getattr(tree.ctx, 'prefetch', None)
        out: list[list[Node] | None] = [None] * len(leaves)
        current = dict(enumerate(leaves))
        while current:
            if prefetch is not None:
                asked = [(n.assignment, n.prefix) for n in current.values()
                         if n.children_ is None and not tree.is_leaf(n)]
                if asked:
                    prefetch(asked, tree.resolution)
            for i, node in list(current.items()):
                kids = [] if tree.is_leaf(node) else tree.children(node)
                if kids and node.children_domain is DomainKind.RANGE and spread > 1:
                    picks = np.unique(np.linspace(0, len(kids) - 1, min(len(kids), spread)).round().astype(int))
                    out[i] = [kids[k] for k in picks]
                elif len(kids) == 1:
                    current[i] = kids[0]
                    continue
                else:
                    out[i] = [node]
                current.pop(i)
        return out

    def _descent_targets(self, assignment) -> list[int]:
        """The references the imitate mode descends towards below one assignment: one, or two.

        The reference of the least d_T for the assignment's first finger (the paper's choice of
        example at level 1); and when its posture is not the most probable one (:attr:`posture`), also the
        reference in that posture with the least d_T. A descent keeps one value per range,
        the nearest to its reference's: a posture that a range holds on one side of a value (a
        redundant arm's swivel) is found only by a descent towards a reference in that posture.
        """
        d_t = self.d_t(assignment[0])
        first = int(np.argmin(d_t))
        if self._ref_postures[first] == self.posture:
            return [first]
        same = [t for t in np.argsort(d_t, kind='stable') if self._ref_postures[t] == self.posture]
        return [first, int(same[0])] if same else [first]

    def _full(self) -> list[Candidate]:
        tree = self.tree
        cands = []
        for leaf in tree.leaves():
            q = tree.solution(leaf)
            best = None
            for t in range(len(self.ex_q)):
                cost, terms = self.total(leaf.assignment, q, t)
                if best is None or cost < best.cost:
                    best = Candidate(leaf.assignment, q, t, cost, terms, leaf)
            cands.append(best)
        return cands
