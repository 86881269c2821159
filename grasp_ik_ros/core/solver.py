"""The grasp IK solver: features, the T nearest examples, and the search of the IK tree (Sec. IV-B2).

Search rules (the paper's, with the choices it leaves open made explicit):

* Level 1 (finger 1's contact): for each of the T nearest examples e and each candidate contact
  c, ``d_T = alpha / (n f_L + f_G) * d_F(S, e) + (1 - alpha) / f_L * d_C(c, e_1)`` (eq. 11),
  where ``d_F(S, e)`` is the order-free set distance (the minimum over the n! orderings, see
  :mod:`grasp_ik_ros.core.database`) and ``e_1`` the contact finger 1 holds in e. The pair with the
  smallest d_T is chosen and its example is kept for every deeper level.
* Deeper assignment levels (finger k): the free contact with the smallest ``d_C(c, e_k)`` (eq. 10).
* Joint levels: the value with the smallest ``d_j = |q_j - e_j|`` (eq. 12) to the kept example.
* Ties are broken by the tree's order (lower contact index, lower joint value): deterministic.

Total cost of a leaf (the path's assignment sigma and joints q) with example e, the quantity
``hybrid`` minimizes over the assignment leaves and ``full`` minimizes over every leaf and every
one of the T examples::

    cost = alpha / (n f_L + f_G) * d_F(S, e)
         + (1 - alpha) / f_L * sum_{k=1..n-1} d_C(sigma_k, e_k)
         + joint_weight * sum_j decay^rank(j) * |q_j - e_j| / span_j

``rank(j)`` is the joint's place in the hierarchy (0 = most relevant) and ``span_j`` its range
(upper - lower limit), so the joint term is unit-free and weighs relevant joints more, as the
hierarchy intends. ``heuristic`` makes one greedy descent (no backtracking); ``hybrid`` (the
paper's choice) searches all assignment leaves fully and descends greedily below each, choosing
the example at level 1 for that leaf's first node; ``full`` is exhaustive.

``imitate`` (the default, not the paper's) adds the demonstrator's discrete choices to that cost:
the preference model (:mod:`grasp_ik_ros.core.preferences`, learnt from the examples) gives the
query a probability P for each posture class and each finger assignment, and a leaf pays
``posture_weight * (1 - P / max P)`` for its posture and for its assignment; its joint term weighs the
joints by the paper's hierarchy or by the examples' spread, whichever the examples choose
(:mod:`grasp_ik_ros.core.joint_weights`). The search
(:class:`~grasp_ik_ros.core.search.SearchContext`) visits the assignments in the order of a lower
bound of their cost and stops when the bound reaches the best leaf found (branch and bound); below
an assignment it scores every leaf under the first joint level's values against every one of the T
examples (details in :mod:`grasp_ik_ros.core.search` and docs/DESIGN.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.core.coherence import Previous, same_branch
from grasp_ik_ros.core.config import SearchMode, SolverParams
from grasp_ik_ros.core.contacts import INWARD_HINT, ContactSet, normals_face_inward
from grasp_ik_ros.core.database import ExampleDatabase, Neighbour, QueryFeatures
from grasp_ik_ros.core.joint_weights import JointWeights
from grasp_ik_ros.core.preferences import PreferenceModel, Preferences
from grasp_ik_ros.core.result import Candidate, SolveResult
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.core.search import SearchContext
from grasp_ik_ros.core.tree import IKTree
from grasp_ik_ros.errors import InvalidContactsError, InvalidParameterError

__all__ = ['Candidate', 'GraspSolver', 'SolveResult']


class GraspSolver:
    """Answers contact sets with the examples' way of grasping (see the module docstring).

    Args:
        robot: the robot model.
        database: the example database (may be None or replaced later; solving then fails
            with a reason).
        params: search parameters.
    """

    def __init__(self, robot: Robot, database: ExampleDatabase | None, params: SolverParams | None = None):
        """Set up the robot's partial IK at the parameters' friction."""
        self.robot = robot
        self.params = params or SolverParams()
        self.ik = robot.partial_ik(self.params.friction)
        self.database = None
        self._model: PreferenceModel | None = None  # of self.database, fitted when first needed
        self._weights: JointWeights | None = None  # the imitate mode's joint weights of self.database, chosen once
        #: True once :meth:`prepare` has solved once (the warm-up).
        self.warm = False
        if database is not None:
            self.set_database(database)
        self._spans = np.maximum(robot.upper - robot.lower, 1e-12)
        self._rank = np.zeros(len(robot.joints))
        for r, name in enumerate(robot.hierarchy):
            self._rank[robot.index(name)] = r

    def set_database(self, database: ExampleDatabase) -> None:
        """Use another example database (checks its joints and fingers match the robot)."""
        if database is not None:
            if tuple(database.joint_names) != tuple(self.robot.joint_names):
                raise InvalidParameterError(
                    f'the examples have joints {list(database.joint_names)} but the robot has '
                    f'{list(self.robot.joint_names)}')
            if database.n_fingers != self.robot.n_fingers:
                raise InvalidParameterError(
                    f'the examples have {database.n_fingers} fingers but the robot has {self.robot.n_fingers}')
        self.database = database

    def prepare(self) -> None:
        """Fit the preference model now, and warm the solve path up once, so the first request costs what others do.

        The node calls this when it loads examples, the CLI when it has loaded them. The warm-up solves the first
        example's own contacts once per solver (imports, caches and compiled code loaded: a first solve had cost up
        to 1.8x the warm median). Answers do not change.
        """
        self.preference_model()
        self.joint_weights()
        if not self.warm and self.database is not None and len(self.database):
            self.warm = True
            self.solve(self.database.examples[0].contacts)

    def preference_model(self) -> PreferenceModel:
        """The preference model of the current examples (:mod:`grasp_ik_ros.core.preferences`), fitted once."""
        if self._model is None or self._model.database is not self.database:
            self._model = PreferenceModel.fit(self.robot, self.database, previous=self._model)
        return self._model

    def joint_weights(self) -> JointWeights:
        """The imitate mode's joint relevance of the current examples (:mod:`grasp_ik_ros.core.joint_weights`)."""
        w = self._weights
        if w is None or w.database is not self.database:
            w = self._weights = JointWeights.fit(self.robot, self.database, self.params.decay ** self._rank,
                                                 self._spans, self.params.examples_count, previous=w)
        return w

    def preferences(self, contacts: ContactSet | QueryFeatures) -> Preferences:
        """The preference model's probabilities of each posture and assignment for a query (no IK).

        The home posture alone when no examples are loaded.
        """
        db = self.database
        if db is None or len(db) == 0:
            return PreferenceModel.home(self.robot)
        return self.preference_model().predict(db.prepare(contacts))

    def leaf_cost(self, contacts: ContactSet, assignment, q) -> float:
        """The imitate mode's cost of joint vector ``q`` with ``assignment`` for ``contacts``, as a fresh solve scores.

        The T nearest examples', the features', the assignment's and the discrete-choice terms of a leaf, nothing
        searched or checked (``q`` need not reach the contacts); for diagnosis (``bench.stability``).
        """
        params = self.params
        db = self.database
        refs = (_References.cold_start(self.robot) if db is None or len(db) == 0 else
                _References.nearest(db, contacts, min(params.examples_count, len(db))))
        prefs = PreferenceModel.home(self.robot) if refs.cold else self.preference_model().predict(refs.query)
        ctx = SearchContext(self, refs, params, IKTree(self.ik, contacts, params.resolution), prefs)
        assignment = tuple(int(a) for a in assignment)
        vote = float(ctx._assignment_votes([assignment])[0])
        ctx._fixed = {assignment: ctx.fixed_terms(assignment) + vote}
        return float(ctx._costs(assignment, np.asarray(q, dtype=float)[None])[0])

    def with_params(self, **changes) -> GraspSolver:
        """A solver sharing the robot and database with some parameters changed (validated).

        It shares the preference model this one learnt from the examples.
        """
        other = GraspSolver(self.robot, self.database, self.params.replaced(**changes))
        other._model = self._model
        if (other.params.decay, other.params.examples_count) == (self.params.decay, self.params.examples_count):
            other._weights = self._weights  # (they depend on the hierarchy's decay and on T)
        return other

    # ------------------------------------------------------------------ solving
    def solve(self, contacts: ContactSet, previous: Previous | None = None, **overrides) -> SolveResult:
        """Solve one contact set.

        Args:
            contacts: the contacts (any order), in the robot's base frame.
            previous: the last answer of a stream (:class:`~grasp_ik_ros.core.coherence.Previous`), given when
                this set is close to the one it answered (:class:`~grasp_ik_ros.core.coherence.Coherence` decides):
                its assignment and posture are kept unless another choice is cheaper by ``coherence_margin``,
                its joints, put onto the new contacts, are the search's first leaf (not a seed of the partial IK:
                an extra seed made a Panda solve 1.2-1.5x slower). Ignored when ``coherence_tolerance`` is 0.
            **overrides: SolverParams fields to change for this call only.

        Returns:
            A :class:`SolveResult`; infeasible or unanswerable queries give ``success=False``
            with the reason.

        Raises:
            InvalidParameterError: for invalid overrides.
            InvalidContactsError: when the contacts are not one per finger or not in the base frame.
        """
        t0 = time.perf_counter()
        params = self.params.replaced(**overrides) if overrides else self.params
        if not isinstance(contacts, ContactSet):
            raise InvalidContactsError(f'contacts must be a ContactSet, got {type(contacts).__name__}')
        contacts.require_count(self.robot.n_fingers)
        if contacts.frame_id and contacts.frame_id != self.robot.base_frame:
            raise InvalidContactsError(
                f'contacts are in frame {contacts.frame_id!r}; give them in the robot base frame '
                f'{self.robot.base_frame!r} (transform them first)')
        ik = self.ik if params.friction == self.params.friction else self.robot.partial_ik(params.friction)
        db = self.database
        notes = []
        tf = time.perf_counter()
        if params.coherence_tolerance <= 0 or params.mode is not SearchMode.IMITATE:
            previous = None  # coherence is the imitate mode's; the paper's modes answer each set alone
        if db is None or len(db) == 0:
            refs = _References.cold_start(self.robot)
            notes.append("cold start: no examples loaded, so the search imitates the robot's home posture; "
                         'record or load examples to imitate a demonstrator')
        else:
            if params.examples_count > len(db):
                notes.append(f'T (examples_count) = {params.examples_count} is larger than the {len(db)} examples '
                             f'loaded: used T = {len(db)}')
            kept = previous is not None and previous.database is db and previous.references
            refs = (_References.of(db, contacts, previous.references) if kept else
                    _References.nearest(db, contacts, min(params.examples_count, len(db))))
        feat_ms = (time.perf_counter() - tf) * 1e3
        ts = time.perf_counter()
        tree = IKTree(ik, contacts, params.resolution, seeds=refs.joints)
        if params.mode is not SearchMode.IMITATE:
            prefs = Preferences({})
        elif previous is not None and previous.preferences is not None and previous.database is db:
            prefs = previous.preferences  # a coherent stream keeps its anchor's (see core/coherence.py)
        elif refs.cold:
            prefs = PreferenceModel.home(self.robot)
        else:
            prefs = self.preference_model().predict(refs.query)
        ctx = SearchContext(self, refs, params, tree, prefs, previous)
        # a partial IK whose leaves all come batched (``batched_leaves``, no tree descended): the unchecked bar first
        ctx.unchecked_bar = (params.mode is SearchMode.IMITATE and params.k_best == 1 and previous is None
                             and getattr(tree.ctx, 'batched_leaves', False))
        cands = ctx.search() if params.mode is SearchMode.IMITATE or tree.feasible_assignments else []
        if not cands:  # every assignment was decided infeasible
            reason = tree.ctx.infeasible_reason() + (INWARD_HINT if normals_face_inward(contacts) else '')
            res = self._fail(reason, params, t0, tree)
            res.missing_features = refs.missing
            return res
        search_ms = (time.perf_counter() - ts) * 1e3
        res = self._result(ctx, cands, params, t0, feat_ms, search_ms)
        if ctx.unchecked and (ctx.descended or not res.success or not ctx.first_passed):
            # the unchecked bar pruned and its answer is not surely the checked bar's (SearchContext.unchecked_bar)
            ctx = SearchContext(self, refs, params, tree, prefs, previous)
            res = self._result(ctx, ctx.search(), params, t0, feat_ms, (time.perf_counter() - ts) * 1e3)
        if not res.success and res.reason.startswith(CHECK_FAILED) and ctx.pruned:
            # the bound that left assignments unsearched came from leaves that failed the check: search them all
            ctx = SearchContext(self, refs, params, tree, prefs, previous)
            ctx.bounded = False
            res = self._result(ctx, ctx.search(), params, t0, feat_ms, (time.perf_counter() - ts) * 1e3)
            if res.success:
                notes.append('every candidate within the bound failed the check; the assignments it had left '
                             'out were searched')
        if notes:
            res.stats['notes'] = notes
        if (not res.success and res.reason.startswith(CHECK_FAILED) and db is not None
                and len(db) > params.examples_count and 'examples_count' not in overrides):
            # every leaf near the T nearest examples failed the check (collisions): search from more of them
            wider = min(len(db), CHECK_RETRY_FACTOR * params.examples_count)
            retry = self.solve(contacts, previous, **{**overrides, 'examples_count': wider})
            if retry.success:
                retry.stats.setdefault('notes', []).append(
                    f'every candidate from the {params.examples_count} nearest examples failed the check; '
                    f'searched again from {wider}')
                return retry
        return res

    def _fail(self, reason, params, t0, tree: IKTree | None = None) -> SolveResult:
        stats = tree.stats.to_dict() if tree is not None else {}
        stats['time_ms'] = (time.perf_counter() - t0) * 1e3
        return SolveResult(False, reason, joint_names=self.robot.joint_names, stats=stats, mode=params.mode.value,
                           finger_names=self.robot.finger_names)

    def _result(self, ctx: SearchContext, cands: list[Candidate], params, t0, feat_ms, search_ms) -> SolveResult:
        tree = ctx.tree
        r = self.robot
        stats = tree.stats.to_dict()
        stats.update(references=[int(nb.index) for nb in ctx.refs.neighbours])
        stats.update(features_ms=feat_ms, search_ms=search_ms, examples=ctx.refs.database_size,
                     T=len(ctx.refs.joints), resolution=params.resolution, alpha=params.alpha,
                     cold_start=ctx.refs.cold,
                     joint_weights=ctx.weights.choice if ctx.weights is not None else 'hierarchy')
        kept = None
        if ctx.previous is not None:  # hysteresis: the last answer's choice wins unless another is cheaper by margin
            last = (ctx.previous.assignment, ctx.previous.posture)
            margin = params.coherence_margin
            cands = sorted(cands, key=lambda c: c.cost - (margin if c.warm else 0.0))
        # verify in cost order, only as far as the answer and its distinct alternatives need
        best = None
        alts = []
        seen = set()
        passed = ctx._verdicts  # candidates the search's bar already checked (the same check): id -> passed
        first_failed = None  # (the cheapest failing candidate, its violations; None: the bar's verdict alone)
        for c in cands:
            verdict = passed.get(id(c))
            found = [] if verdict else None if verdict is False else r.violations(
                c.q, tree.contacts, c.assignment, params.friction, params.tolerance)
            if found is None or found:
                first_failed = first_failed or (c, found)
                continue
            key = (c.assignment, r.posture(c.q))
            if best is None:
                best = c
                seen.add(key)
                if ctx.previous is not None:  # (the last choice in another branch than the warm start: a switch)
                    ref = ctx._warm.q if ctx._warm is not None else ctx.previous.q
                    kept = key == last and bool(c.warm or same_branch(c.q, ref, self._spans))
            elif key not in seen:
                seen.add(key)
                alts.append({'assignment': list(c.assignment), 'joints': r.as_dict(c.q), 'cost': float(c.cost),
                             'posture': key[1], 'example': ctx.refs.example_id(c.example_index)})
            if len(alts) >= params.k_best - 1:
                break
        ctx.first_passed = best is not None and best is cands[0]
        if best is None:
            failed, first_violations = first_failed or (None, [])
            if first_violations is None:  # (its violations only now, for the reason)
                first_violations = r.violations(failed.q, tree.contacts, failed.assignment, params.friction,
                                                params.tolerance)
            stats['time_ms'] = (time.perf_counter() - t0) * 1e3
            why = ('; '.join(first_violations[:3]) if first_violations else 'no candidate')
            return SolveResult(False, f'{CHECK_FAILED} (the best: {why})',
                               joint_names=r.joint_names, stats=stats, mode=params.mode.value,
                               missing_features=ctx.refs.missing, finger_names=r.finger_names)
        tips = r.fingertips(best.q).points
        pts = tree.contacts.points[list(best.assignment)]
        err = float(np.max(np.linalg.norm(tips - pts, axis=1)))
        stats.update(r.check_report(best.q, tree.contacts, best.assignment))
        example = ctx.refs.describe(best.example_index, float(best.terms.get('d_T', float('nan'))))
        stats['time_ms'] = (time.perf_counter() - t0) * 1e3  # the whole solve, the check of the answer included
        return SolveResult(True, '', best.assignment, r.joint_names, tuple(float(v) for v in best.q), tips, err,
                           example, float(best.cost), best.terms, stats, alts, ctx.refs.missing, params.mode.value,
                           r.finger_names, '' if kept is None else ('kept' if kept else 'switched'), ctx.preferences)


#: The start of the reason when every candidate failed the answer's check (collisions, say).
CHECK_FAILED = 'every candidate failed the check'
#: When they did, the search is made once more from this many times T nearest examples.
CHECK_RETRY_FACTOR = 5


@dataclass
class _References:
    """What the search imitates: the T nearest examples, or the home posture at a cold start.

    Attributes:
        joints: (T, m) the references' joint vectors.
        d_f: (T,) feature distances d_F of the query to each reference.
        dc: (n, T, n) contact distances ``[contact, reference, finger]`` (eq. 10).
        f_local: local features per contact (the weights of eq. 11 divide by it).
        f_global: global features per set.
        neighbours: the database's neighbours (empty at a cold start).
        missing: features the query lacked.
        database_size: examples in the database (0 at a cold start).
        cold: True at a cold start.
        query: the query's features (None at a cold start).
    """

    joints: np.ndarray
    d_f: np.ndarray
    dc: np.ndarray
    f_local: int
    f_global: int
    neighbours: list[Neighbour]
    missing: tuple[str, ...]
    database_size: int
    cold: bool = False
    query: QueryFeatures | None = None

    @classmethod
    def nearest(cls, db: ExampleDatabase, contacts: ContactSet | QueryFeatures, count: int,
                exclude: int | None = None) -> _References:
        """The ``count`` examples nearest to the contacts (eq. 8), example ``exclude`` (an index) left out."""
        query = db.prepare(contacts)
        neighbours = db.nearest(query, count + (exclude is not None))
        if exclude is not None:
            neighbours = [nb for nb in neighbours if nb.index != exclude][:count]
        idx = np.array([nb.index for nb in neighbours])
        return cls(db.joints[idx], np.array([nb.distance for nb in neighbours]), db.contact_distances(query, idx),
                   db.f_local, db.f_global, neighbours, tuple(query.missing), len(db), query=query)

    @classmethod
    def of(cls, db: ExampleDatabase, contacts: ContactSet | QueryFeatures, indices) -> _References:
        """These examples (database indices) as the references, nearest first (a coherent stream keeps its own)."""
        query = db.prepare(contacts)
        idx = np.asarray(indices, dtype=int)
        orderings, dist = db.feature_distances(query, idx)
        which = dist.argmin(axis=0)
        d = dist[which, np.arange(len(idx))]
        order = np.lexsort((idx, d))
        idx, d, which = idx[order], d[order], which[order]
        neighbours = [Neighbour(int(i), db.examples[int(i)], float(v), tuple(int(x) for x in orderings[w]))
                      for i, v, w in zip(idx, d, which)]
        return cls(db.joints[idx], d, db.contact_distances(query, idx), db.f_local, db.f_global, neighbours,
                   tuple(query.missing), len(db), query=query)

    @classmethod
    def cold_start(cls, robot: Robot) -> _References:
        """The robot's home posture as the only reference; no feature or contact terms."""
        n = robot.n_fingers
        return cls(np.asarray(robot.home(), dtype=float)[None, :], np.zeros(1), np.zeros((n, 1, n)), 0, 0, [], (), 0,
                   cold=True)

    def example_id(self, t: int) -> str:
        """The id of reference t ('home' at a cold start)."""
        return 'home' if self.cold else self.neighbours[t].example.source.id

    def describe(self, t: int, d_t: float) -> dict:
        """The result's ``example`` entry for reference t."""
        if self.cold:
            return {'id': 'home', 'object_name': '', 'object_class': '', 'bag': '', 'stamp': None, 'index': -1,
                    'd_F': 0.0, 'd_T': d_t, 'cold_start': True}
        nb = self.neighbours[t]
        src = nb.example.source
        return {'id': src.id, 'object_name': src.object_name, 'object_class': src.object_class, 'bag': src.bag,
                'stamp': src.stamp, 'index': int(nb.index), 'd_F': float(nb.distance), 'd_T': d_t}


