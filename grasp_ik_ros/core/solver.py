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

``imitate`` (the default, not the paper's) visits the assignments in the order of a lower bound
of their cost (the feature and assignment terms at the best example) and stops when the bound
reaches the best leaf found (branch and bound). Below an assignment it takes every leaf under the
first joint level's discretized values -- from the partial IK in one batch when it offers
``first_level_leaves`` (a closed form can), else by descending the tree: every value of a
finite domain, ranges greedily towards the nearest example, at most ``IMITATE_BEAM`` nodes per
level kept (the nearest to that example), up to ``IMITATE_ROUND`` assignments descended together
before the bound is checked again -- and scores each against every one
of the T examples, as ``full`` does, plus ``posture_weight`` when its posture is not the one the
references agree on. In that vote a reference of a known object class votes with its class's
posture shares among the examples (:meth:`GraspSolver.posture_habits`) -- where its examples split
between postures, the shares at the query's place in the workspace, its examples weighted by how near
they were grasped (:meth:`GraspSolver.place_shares`, the width chosen on the examples,
:meth:`GraspSolver.place_width`) --, one without a class with its own posture, and counts
``share + AFFINITY_FLOOR`` of its weight when the query's object has a form (3-D shape
descriptors): its class's share among the classes of the examples nearest in form
(:meth:`GraspSolver.form_classes`). The descents go towards the reference of the least d_T and, when its posture is
not the consensus, also towards the nearest reference in the consensus posture (a range keeps one
value per descent: a posture decided inside a range is reached only towards a reference in it);
with a tree descended (a numeric IK) they start from ``IMITATE_SPREAD // n!`` evenly spaced values of
each assignment's first range (a redundant arm's hand roll decides its swivel below, and the
reference's raw value of it depends on where its object lay). When the features see which side of
the grasp each contact is on, seen from the robot (3-D examples, :class:`~grasp_ik_ros.core.features.SurfaceFeatures`),
the references also vote for an assignment (each with the best ordering of its d_F; when the query's
object has a form, each counts by how far its class's side habit agrees with the query's form classes',
:meth:`GraspSolver.side_agreement`, and those classes' habits vote too, :meth:`GraspSolver.habit_orderings`),
and an assignment other than the consensus pays ``posture_weight`` too (in its bound and its leaves).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from grasp_ik_ros.core.config import SearchMode, SolverParams
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase, Neighbour, QueryFeatures
from grasp_ik_ros.core.domain import DomainKind
from grasp_ik_ros.core.lockstep import branch_level, descend_together, expand_together
from grasp_ik_ros.core.robot import Robot, all_assignments
from grasp_ik_ros.core.tree import IKTree, Node
from grasp_ik_ros.errors import InvalidContactsError, InvalidParameterError


@dataclass
class Candidate:
    """A leaf reached by the search, with its cost."""

    assignment: tuple[int, ...]
    q: np.ndarray
    example_index: int
    cost: float
    terms: dict
    leaf: Node | None = None


@dataclass
class SolveResult:
    """The answer to one contact set.

    Attributes:
        success: True when a verified solution was found.
        reason: why it failed ('' on success), a sentence a person can act on.
        assignment: ``assignment[i]`` = index of the contact held by finger i.
        joint_names: the robot's actuated joints (URDF names).
        positions: joint values, same order.
        fingertips: (n, 2) fingertip positions from FK, finger order.
        max_error: largest fingertip-to-contact distance (m), from FK.
        example: the chosen example: id, object, class, bag, stamp, d_F, d_T.
        cost: total cost (see module docstring), with its terms in ``cost_terms``.
        stats: tree statistics and times.
        alternatives: further distinct solutions (assignment, joints, cost, posture), best first.
        missing_features: features the query lacked (e.g. no contour).
        mode: the search mode used (its name).
        finger_names: the robot's fingers, in assignment order.
    """

    success: bool
    reason: str = ''
    assignment: tuple[int, ...] | None = None
    joint_names: tuple[str, ...] = ()
    positions: tuple[float, ...] = ()
    fingertips: np.ndarray | None = None
    max_error: float = float('nan')
    example: dict | None = None
    cost: float = float('nan')
    cost_terms: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    alternatives: list = field(default_factory=list)
    missing_features: tuple[str, ...] = ()
    mode: str = ''
    finger_names: tuple[str, ...] = ()

    @property
    def joints(self) -> dict[str, float]:
        """Joint name to value."""
        return dict(zip(self.joint_names, self.positions))

    def summary(self) -> str:
        """One line a person can read (the node's service message)."""
        if not self.success:
            return f'failed: {self.reason}'
        ex = self.example or {}
        t = self.stats.get('time_ms', float('nan'))
        names = self.finger_names or tuple(f'finger {i + 1}' for i in range(len(self.assignment)))
        asg = ', '.join(f'{name}->contact {c}' for name, c in zip(names, self.assignment))
        return (f'solved: {asg}; like example {ex.get("id", "?")} ({ex.get("object_class") or "?"}); '
                f'cost {self.cost:.4f}; max error {self.max_error:.1e} m; {t:.1f} ms ({self.mode})')

    def to_dict(self) -> dict:
        """JSON-friendly form (the CLI's ``--json`` answer)."""
        def clean(v):
            if isinstance(v, float) and not math.isfinite(v):
                return None
            return v

        return {
            'success': bool(self.success),
            'reason': self.reason,
            'mode': self.mode,
            'assignment': list(self.assignment) if self.assignment is not None else None,
            'joints': {k: float(v) for k, v in self.joints.items()},
            'joint_names': list(self.joint_names),
            'positions': [float(v) for v in self.positions],
            'fingertips': self.fingertips.tolist() if self.fingertips is not None else None,
            'max_error': clean(float(self.max_error)),
            'cost': clean(float(self.cost)),
            'cost_terms': {k: float(v) for k, v in self.cost_terms.items()},
            'example': self.example,
            'stats': self.stats,
            'alternatives': self.alternatives,
            'missing_features': list(self.missing_features),
        }


#: The left-out tests of the examples (:meth:`GraspSolver.reference_hits`, :meth:`GraspSolver.own_posture_classes`,
#: :meth:`GraspSolver.place_width`)
#: leave out at most this many examples of each class: their cost is bounded by the classes, not the examples (a
#: node that records examples makes them again at each record: from 70 to 150 examples, 100 of one class, they cost
#: 6.6 -> 11.4 ms; 40 a class had cost 6 -> 20 ms once the place habits' test joined them). The shipped bags hold
#: at most 17 examples of a class: their verdicts are those of every example left out.
LEFT_OUT_PER_CLASS = 20
#: The GraspSolver attributes that hold what it learnt from its examples (each checks the database it is of).
_LEARNT = ('_habits', '_postures', '_form_index', '_side_habits', '_sign_habits', '_decides', '_own_postures',
           '_left_outs', '_places', '_place_width')
#: The widths (m) a class's posture habit at a place may have (:meth:`GraspSolver.place_width`): its examples count
#: ``exp(-d^2 / (2 w^2))``, d the distance of their grasp's place from the query's.
PLACE_WIDTHS = tuple(0.05 * 2.0 ** k for k in range(5))  # 5 cm to 80 cm, doubling
#: ... plus this many examples' worth of the class's shares over all its examples (:meth:`GraspSolver.posture_habits`).
PLACE_PRIOR = 1.0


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
        self._habits: tuple | None = None
        self._postures: dict[int, tuple] = {}
        self._form_index: tuple | None = None  # form_classes' classes and rows of the current database
        self._side_habits: tuple | None = None  # side_habits' database and habits
        self._sign_habits: tuple | None = None  # side_sign_habits' database, weights and rule hits
        self._decides: tuple | None = None  # habit_decides' database, T and verdicts
        self._own_postures: tuple | None = None  # own_posture_classes' database, T and classes
        self._places: tuple | None = None  # _place_table's database, places, postures and classes' rows
        self._place_width: tuple | None = None  # place_width's database and width
        self._left_outs: tuple | None = None  # _left_out's database, T and left-out references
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
        self.posture_habits()  # once per database, before the first solve

    def prepare(self) -> None:
        """Learn what the imitate mode's votes use from the examples now, not in the first solve.

        The posture habits, the side habit rules and the left-out tests of the examples
        (:meth:`habit_decides`, :meth:`own_posture_classes`): 50-150 ms for 50-100 3-D examples, once per
        database (the node calls this when it loads examples; a solver made for one call need not).
        """
        self.posture_habits()
        self.habit_decides()
        self.place_width()
        self.own_posture_classes()

    def posture_habits(self) -> dict[str, dict[str, float]]:
        """Per object class of the examples, the share of each posture among its examples (computed once).

        Examples without a class are left out. A class's shares are the demonstrator's habit
        for that kind of object; a single demonstration's posture may have been forced by where
        the object lay (the preferred one out of reach or limits).
        """
        db = self.database
        if self._habits is None or self._habits[0] is not db:
            counts: dict[str, dict[str, int]] = {}
            known, kept = self._postures, {}  # per example: a database extended by one asks for one posture
            for ex, q in zip(db.examples if db is not None else (), db.joints if db is not None else ()):
                cls = ex.source.object_class
                if cls:
                    per = counts.setdefault(cls, {})
                    hit = known.get(id(ex))
                    if hit is None or hit[0] is not ex:
                        hit = (ex, self.robot.posture(q))
                    kept[id(ex)] = hit
                    per[hit[1]] = per.get(hit[1], 0) + 1
            self._postures = kept
            shares = {c: {p: k / sum(per.values()) for p, k in per.items()} for c, per in counts.items()}
            self._habits = (db, shares)
        return self._habits[1]

    def posture_votes(self, refs: _References) -> list:
        """What each reference votes for in the imitate mode's consensus posture.

        A reference of a known object class votes with its class's posture habit at the query's place
        (:meth:`place_shares`), one without a class (or the home posture), or of a class whose
        examples' own postures predict each other better than its habit does
        (:meth:`own_posture_classes`), with its own posture.
        """
        own = [self.robot.posture(q) for q in refs.joints]
        if refs.cold:
            return own
        habits, mixed = self.posture_habits(), self.own_posture_classes()
        placed = refs.query is not None and self.place_width() is not None
        where = grasp_place(refs.query.contacts) if placed else None
        out, at_place = [], {}
        for nb, p in zip(refs.neighbours, own):
            c = nb.example.source.object_class
            if not c or c in mixed:
                out.append(p)
            elif placed and len(habits.get(c, ())) > 1:
                if c not in at_place:
                    at_place[c] = self.place_shares(c, where)
                out.append(at_place[c])
            else:
                out.append(habits.get(c) or p)
        return out

    def place_shares(self, object_class: str, where, exclude: int | None = None,
                     width: float | None = None) -> dict[str, float]:
        """A class's posture habit at a place: its examples' postures weighted by how near they were grasped.

        Example i of the class counts ``exp(-d_i^2 / (2 w^2))``, d_i the distance of its grasp's place
        (:func:`grasp_place`) from ``where`` and w ``width`` (default :meth:`place_width`), and the class's
        shares over all its examples count :data:`PLACE_PRIOR` examples more; normalized to sum to 1. Where
        the demonstrator's arm fell back from its habit follows where the object lay (the preferred posture
        out of reach there, or the arm sliding into another on its way), so near a fallback another is
        likely; far from every example of the class, or where its examples agree, this is the habit. With no
        width (the examples' postures do not follow their places) it is the habit. Example ``exclude`` (an
        index) is left out (a left-out test). Empty when the class has no other example.

        Measured (imitate, posture match; the widths :meth:`place_width` chose: 0.2 m for the four-finger
        hand on a 6-joint arm, 100 shipped examples whose cylinders, capsules and ellipsoids split between their habit
        and another posture at low grasps; none for the gripper on a redundant arm):
        the four-finger hand's held-out seeds 1-4, 7, 11, on which it was designed, 111 -> 120 of 144; fresh
        seeds 14-23 193 -> 206 of 240 (the demonstrator's preferred posture in 202), 8-10, 12, 13 97 -> 104 of
        120, the bench's blind seeds 5, 6 34 -> 39 of 48 (the demonstrator's own consistency there, 39);
        assignments 225 = 225 of 240 on the fresh seeds. The gripper's answers unchanged.
        """
        _db, places, codes, names, per = self._place_table()
        if object_class not in per:
            return {}
        rows, order = per[object_class]
        if exclude is not None:
            rows = rows[rows != exclude]
        if not len(rows):
            return {}
        width = self.place_width() if width is None else width
        mine = codes[rows]
        sums = np.bincount(mine, minlength=len(names)) * (PLACE_PRIOR / len(rows))
        if width is not None and width != math.inf:
            d2 = np.sum((places[rows] - np.asarray(where, dtype=float)) ** 2, axis=1)
            sums = sums + np.bincount(mine, weights=np.exp(-0.5 * d2 / width ** 2), minlength=len(names))
        order = order[sums[order] > 0]  # (a posture only the left-out example held is gone)
        total = float(sums[order].sum())
        return {names[k]: float(sums[k]) / total for k in order}

    def _place_table(self) -> tuple:
        """The examples' grasp places, posture codes and names, and per class its rows and postures (once per db).

        Per class: its examples' indices and its postures' codes in the order its examples first hold them.
        """
        db = self.database
        if self._places is None or self._places[0] is not db:
            examples = db.examples if db is not None else []
            places = np.array([grasp_place(ex.contacts) for ex in examples]) if examples else np.zeros((0, 3))
            names, codes = np.unique(np.array(self.robot.postures_of(db.joints) if examples else [], dtype=object),
                                     return_inverse=True)
            codes = codes.reshape(-1)
            members: dict[str, list[int]] = {}
            for k, ex in enumerate(examples):
                members.setdefault(ex.source.object_class, []).append(k)
            per = {}
            for c, idx in members.items():
                kinds, first = np.unique(codes[idx], return_index=True)
                per[c] = (np.array(idx), kinds[np.argsort(first, kind='stable')])
            self._places = (db, places, codes, list(names), per)
        return self._places

    def place_width(self) -> float | None:
        """The width of the posture habits at a place (:meth:`place_shares`), chosen on the examples (once per db).

        Kernel bandwidth by leave-one-out: each example of a class whose examples hold more than one posture
        is predicted by its class's others, at its place, for each width of :data:`PLACE_WIDTHS` and for none
        (the habit); the width with most hits is kept, ties going to the wider and to none. None where no width
        predicts more than the habit (a demonstrator whose splits do not follow where the objects lay), or no
        class's examples split.
        """
        db = self.database
        if self._place_width is not None and self._place_width[0] is db:
            return self._place_width[1]
        widths = (math.inf,) + tuple(sorted(PLACE_WIDTHS, reverse=True))
        hits = np.zeros(len(widths), dtype=int)
        if db is not None and len(db) > 1:
            _db, places, codes, _names, per = self._place_table()
            for c, (rows, order) in per.items():
                if not c or len(order) < 2:  # (two postures: two examples at least)
                    continue
                left = np.array(_evenly_spread(list(rows), LEFT_OUT_PER_CLASS))
                mine = codes[rows]
                onehot = (mine[:, None] == order[None, :]).astype(float)  # (rows, postures in the class's order)
                others = (rows[None, :] != left[:, None]).astype(float)  # each left-out example not its own voter
                prior = (others @ onehot) * (PLACE_PRIOR / (len(rows) - 1))
                d2 = np.sum((places[left][:, None, :] - places[rows][None, :, :]) ** 2, axis=2)
                column = {int(code): k for k, code in enumerate(order)}
                truth = np.array([column[int(code)] for code in codes[left]])  # each left-out one's posture's column
                for k, w in enumerate(widths):
                    sums = prior if w == math.inf else prior + (np.exp(-0.5 * d2 / w ** 2) * others) @ onehot
                    hits[k] += int(np.sum(np.argmax(sums, axis=1) == truth))  # ties: the class's first-held posture
        best = int(np.argmax(hits))  # ties: none, then the wider
        width = None if widths[best] == math.inf else widths[best]
        self._place_width = (db, width)
        return width

    def own_posture_classes(self) -> frozenset[str]:
        """The object classes whose references vote with their own postures, not the class's habit (once per database).

        Each example is a query in turn (its T nearest *other* examples the references, its form classes
        those of the others, the votes counted by class affinity as in a solve): the consensus posture
        with the references voting their classes' habits at its place (:meth:`place_shares`, it left out)
        against the one with each voting its own posture; a class is here where the own postures predict
        more of its examples. Classes whose examples all hold one posture vote it either way and are not
        tested.

        Measured before the habits were taken at the query's place (the four-finger hand on a 6-joint arm,
        100 shipped examples: only its cylinders were here, 8 of 17 predicted against 3, their habit split 8
        against 9; none of the gripper's 6 classes): held-out seeds 1-4, 7, 11 (144 queries), on which it was
        chosen, posture match 109 -> 111, assignment 133 -> 135; fresh seeds 8-10, 12, 13 (120): posture 94 -> 97,
        assignment 118 = 118. Since, the habits at the left-out examples' places predict every shipped class
        at least as well: no class is here.
        """
        db, count = self.database, self.params.examples_count
        if self._own_postures is not None and self._own_postures[0] is db and self._own_postures[1] == count:
            return self._own_postures[2]
        out: frozenset[str] = frozenset()
        if db is not None and len(db) > 1:
            _db, _places, codes, names, per = self._place_table()
            own = [names[k] for k in codes]
            classes = [ex.source.object_class for ex in db.examples]
            # a class whose examples all hold one posture votes it either way: only the others are tested
            split = {c for c, (_rows, order) in per.items() if c and len(order) > 1}
            hits: dict[str, list[int]] = {c: [0, 0] for c in split}
            for i, c, refs, shares in self._left_out(split):
                affinity = self.class_affinity(refs, shares)
                where = grasp_place(db.examples[i].contacts)
                votes_habit, placed = [], {}
                for nb in refs.neighbours:
                    k = classes[nb.index]
                    vote = None
                    if k in split:  # its class's habit at the left-out example's place, it left out
                        if k not in placed:
                            placed[k] = self.place_shares(k, where, exclude=i)
                        vote = placed[k]
                    elif k:
                        vote = names[per[k][1][0]]  # the one posture of its class
                    votes_habit.append(vote or own[nb.index])
                votes_own = [own[nb.index] for nb in refs.neighbours]
                hits[c][0] += _consensus(votes_habit, refs.d_f, affinity=affinity) == own[i]
                hits[c][1] += _consensus(votes_own, refs.d_f, affinity=affinity) == own[i]
            out = frozenset(c for c, (habit, mine) in hits.items() if mine > habit)
        self._own_postures = (db, count, out)
        return out

    def form_posture(self, shares: dict[str, float] | None) -> str | None:
        """The posture the query's form classes' habits favour: ``argmax_p sum_f share_f habit_f(p)``, or None.

        ``shares``: :meth:`form_classes`; the habits: :meth:`posture_habits` (None when no form class has one).
        """
        habits = self.posture_habits()
        votes: dict[str, float] = {}
        for f, share in sorted((shares or {}).items()):
            for p, x in sorted(habits.get(f, {}).items()):
                votes[p] = votes.get(p, 0.0) + share * x
        return max(votes, key=votes.get) if votes else None

    def form_classes(self, refs: _References, exclude: int | None = None) -> dict[str, float] | None:
        """The object classes of the :data:`FORM_NEIGHBOURS` examples nearest the query in its object's form, as shares.

        The form is the global features the feature set names in ``form_names`` (the 3-D
        :class:`~grasp_ik_ros.core.features.SurfaceFeatures`' shape descriptors), each divided by its spread
        within the examples' classes (:func:`_within_class_spread`): a feature that a class's objects share
        closely (how much of its box an object fills) tells classes apart more than one that varies within
        a class (how long a cylinder is, whether it stands or lies). Examples without a class or a form are
        left out, and example ``exclude`` (an index: the query is that example, :meth:`reference_hits`). None
        when the features have no form (the planar ones), the query lacks it (no shape attached), or no
        example has both.
        """
        db, q = self.database, refs.query
        names = tuple(getattr(db.features, 'form_names', ())) if db is not None and q is not None else ()
        cols = [c for c in (db.features.global_names.index(name) for name in names) if q.global_mask[c]]
        if not cols:
            return None
        key = tuple(cols)
        if self._form_index is None or self._form_index[0] != key or self._form_index[1] is not db:
            classes = [ex.source.object_class for ex in db.examples]
            rows = np.flatnonzero(np.array([bool(c) for c in classes]) & db.global_mask[:, cols].all(axis=1))
            values = db.global_[np.ix_(rows, cols)]
            spread = _within_class_spread(values, [classes[int(i)] for i in rows])
            self._form_index = (key, db, classes, rows, values / spread, spread)  # once per database and form
        _key, _db, classes, have, scaled, spread = self._form_index
        if not len(have):
            return None
        d = np.linalg.norm(scaled - q.global_[cols] / spread, axis=1)
        if exclude is not None:
            d[have == exclude] = np.inf
        nearest = [classes[int(i)] for i in have[np.argsort(d, kind='stable')[:FORM_NEIGHBOURS]]]
        return {c: nearest.count(c) / len(nearest) for c in set(nearest)}

    def class_affinity(self, refs: _References, shares: dict | None = None) -> np.ndarray | None:
        """(T,) each reference's class share in the query's :meth:`form_classes` (0 for another class), or None.

        ``shares``: the query's form classes when already known (else computed).
        """
        shares = self.form_classes(refs) if shares is None else shares
        if shares is None:
            return None
        return np.array([shares.get(nb.example.source.object_class, 0.0) for nb in refs.neighbours])

    def side_habits(self) -> dict[str, np.ndarray]:
        """Per object class, the mean of its examples' side features in finger order, flattened (computed once).

        The side features are the local features the feature set names in ``side_names`` (the 3-D
        :class:`~grasp_ik_ros.core.features.SurfaceFeatures`' direction of each contact from the contacts' hull
        centre, seen from the robot), raw (not normalized): row i of an example is the contact finger i
        holds, so a class's mean says where, seen from the robot, the demonstrator puts each finger on
        that kind of object (a gripper's thumb on the left, say). Examples without a class or the
        features are left out; empty when the features name no sides (the planar ones).
        """
        db = self.database
        if self._side_habits is None or self._side_habits[0] is not db:
            habits = {c: block.mean(axis=0).ravel() for c, block in self._side_blocks().items()}
            self._side_habits = (db, habits)
        return self._side_habits[1]

    def side_sign_habits(self) -> dict[str, np.ndarray | None]:
        """Per object class, the soft-sign habit's weights, (n, 3), or None where the mean habit predicts better.

        The weights are the log-odds that finger i's side feature a is positive among the class's examples
        (Laplace: ``(k_+ + 1) / (k + 2)``); an ordering sigma of a query's contacts scores
        ``sum_i,a w_i,a tanh(s_sigma[i],a / SIGN_SCALE)`` (:meth:`habit_orderings`): a contact clearly on
        one side of an axis counts fully however far, an axis on which the class's fingers change sides
        from one grasp to the next counts little. The mean habit (:meth:`side_habits`, the nearest squared
        distance) weighs each axis by how far the fingers usually are along it, so a gripper's thumb a little
        left of the hull centre on a class whose rule is "thumb on the left" loses against a large but
        inconsistent radial offset; but where the fingers of a row differ by how far along an axis they are
        (a four-finger hand), the signs cannot tell them apart. Summed over every axis, axes the class's
        fingers keep only mostly (a thumb usually nearer the robot) can together outvote the one they always
        keep (the thumb left): the soft signs of one axis alone are a rule too. Per class the rule of
        :data:`HABIT_RULES` that predicts most of the class's own examples, each left out in turn, is used
        (:func:`habit_rule_hits`; ties in that order: every axis's soft signs, the mean, one axis's): None for
        the classes where the mean habit wins. Computed once per database.

        Measured (the gripper on a redundant arm, 50 shipped examples; the consensus of imitate replayed on
        the held-out seeds 1-4, 7, 11, 540 queries): one axis (left) wins in one class (ellipsoids, 8 of 8
        against 7 of 8), assignment match 516 -> 519; the four-finger hand's rules are unchanged.
        """
        return self._habit_rules()[0]

    def _habit_rules(self) -> tuple[dict[str, np.ndarray | None], dict[str, int]]:
        """:meth:`side_sign_habits`' weights and, per class of two examples or more, its rule's left-out hits."""
        db = self.database
        if self._sign_habits is None or self._sign_habits[0] is not db:
            out: dict[str, np.ndarray | None] = {}
            hits: dict[str, int] = {}
            for c, block in self._side_blocks().items():
                if len(block) < 2:
                    out[c] = None
                    continue
                rule_hits = habit_rule_hits(block, db.orderings)
                rule = best_habit_rule(rule_hits)
                out[c] = habit_rule_weights(block, rule)
                hits[c] = rule_hits[rule]
            self._sign_habits = (db, out, hits)
        return self._sign_habits[1], self._sign_habits[2]

    def reference_hits(self) -> dict[str, tuple[int, int]]:
        """Per object class, how many of its examples the references' assignment vote predicts: ``(hits, count)``.

        Each example of a class with side features is a query in turn (its features as stored, its contacts
        in finger order, so its assignment is the identity), its references the T nearest *other* examples
        and its form classes those of the others (:meth:`form_classes`); the vote is the imitate mode's
        without the side habits (:meth:`assignment_consensus`). The features stay normalized with the
        whole database. Empty when the features name no sides or there are fewer than two examples.
        """
        blocks = self._side_blocks()
        if not blocks:
            return {}
        identity = tuple(range(self.database.n_fingers))
        out: dict[str, tuple[int, int]] = {}
        for _i, c, refs, shares in self._left_out(blocks):
            vote = self.assignment_consensus(refs, shares, habits=False)
            hits, total = out.get(c, (0, 0))
            out[c] = (hits + int(vote == identity), total + 1)
        return out

    def _left_out(self, classes) -> list[tuple[int, str, _References, dict | None]]:
        """Per example of one of ``classes``, each left out in turn: ``(index, class, references, form classes)``.

        The example is the query (:meth:`ExampleDatabase.example_query`: its assignment the identity), its
        references the T nearest *other* examples and its form classes those of the others. At most
        :data:`LEFT_OUT_PER_CLASS` examples of a class, evenly spread over them. Empty when the database
        has fewer than two examples. Each example's references are found once per database and T (both
        left-out tests read them).
        """
        db = self.database
        if db is None or len(db) < 2:
            return []
        count = min(self.params.examples_count, len(db) - 1)
        if self._left_outs is None or self._left_outs[0] is not db or self._left_outs[1] != count:
            self._left_outs = (db, count, {})
        done = self._left_outs[2]
        rows: dict[str, list[int]] = {}
        for i, ex in enumerate(db.examples):
            if ex.source.object_class in classes:
                rows.setdefault(ex.source.object_class, []).append(i)
        chosen = [i for idx in rows.values() for i in _evenly_spread(idx, LEFT_OUT_PER_CLASS)]
        out = []
        for i in sorted(chosen):
            if i not in done:
                refs = _References.nearest(db, db.example_query(i), count, exclude=i)
                done[i] = (refs, self.form_classes(refs, exclude=i))
            out.append((i, db.examples[i].source.object_class) + done[i])
        return out

    def habit_decides(self) -> dict[str, bool]:
        """Per object class: does its side habit alone decide a query's assignment? (once per database and T).

        True where the class's habit rule (:meth:`side_sign_habits`) predicts more of the class's examples,
        each left out in turn, than the references' vote does (:meth:`reference_hits`): a demonstrator that
        always puts a gripper's thumb on the left of a class's objects is predicted by the habit every time,
        while the nearest examples' orderings follow what their contacts look like -- one above the other,
        the thumb left of the other by a few millimetres, looks like its mirror image. On a tie, or where the
        references predict more (a four-finger hand, whose fingers of a row a habit tells apart less well),
        the habit votes beside the references (:data:`HABIT_VOTE`).

        Measured with the shipped examples (the gripper on a redundant arm, 50: the habit decides for 3 of its 6
        classes; the four-finger hand on a 6-joint arm, 100: for 1 of 6), imitate's assignment match on the
        held-out seeds 1-4, 7, 11 whose misses it was designed on (540 and 144 queries): 519 -> 531 and
        134 = 134; on fresh seeds 8, 9, 10 (270 and 72), with the one-axis rule: 260 -> 269 and 66 -> 70;
        the postures unchanged on both (457 and 108, 231 and 56). Overruling unanimous references by every
        soft-sign habit instead (no comparison with the references) had lost on fresh seeds; so would it on
        the four-finger hand (117 of 144 replayed).
        """
        db, count = self.database, self.params.examples_count
        if self._decides is None or self._decides[0] is not db or self._decides[1] != count:
            hits = self._habit_rules()[1]
            refs = self.reference_hits()
            self._decides = (db, count, {c: c in hits and hits[c] > refs.get(c, (0, 0))[0] for c in refs})
        return self._decides[2]

    def assignment_consensus(self, refs: _References, shares: dict | None, habits: bool = True) -> tuple | None:
        """The assignment the references (and the query's form classes' side habits) agree on, or None.

        Each reference votes with its best ordering of the query's contacts (the one of its d_F, eq. 8),
        weighted as the posture votes with a narrower kernel (:data:`ASSIGNMENT_VOTE_WIDTH`). None at a cold
        start, and when the features do not see which side of the grasp a contact is on (a feature set's
        ``sees_sides``, as SurfaceFeatures do): features invariant to every rigid motion (the planar ones)
        cannot tell the fingers of a symmetric grasp apart, and their orderings are no evidence of the
        examples' assignments (the planar robot's multi-assignment queries: 100 % assignment match without
        the vote, 53 % with it).

        With the query's form classes known (``shares``, :meth:`form_classes`), each reference's vote counts
        by its class's side agreement with them (:meth:`side_agreement`, no floor: a reference of the
        mirrored habit does not vote), as before when no reference agrees -- unless every reference is of a
        class whose habit is known to be the mirrored one and the form classes' habits vote: then they alone
        decide (a cylinder whose 5 nearest examples are capsules, whose thumb is on the other side). The
        habits (:meth:`habit_orderings`, left out with ``habits=False``) vote with :data:`HABIT_VOTE`, or
        decide alone where every form class's habit predicts its examples better than the references do
        (:meth:`habit_decides`; the references then only break the habit's ties).

        Measured (held-out seeds 3, 7, 11, the gripper on a redundant arm, 270 queries): the mirrored-habit
        rule, imitate's assignment match 261 -> 262; fresh seeds 2, 4 (180): 175 -> 176; the four-finger
        hand's 65 = 65 of 72 and 45 = 45 of 48; postures unchanged.
        """
        db = self.database
        sided = db is not None and getattr(db.features, 'sees_sides', False)
        if not refs.neighbours or not sided:
            return None
        agreement = self.side_agreement(refs, shares)
        habit = self.habit_orderings(refs, shares) if habits else None
        if agreement is not None and not agreement.any():
            known = self.side_habits()
            if habit is None or not all(nb.example.source.object_class in known for nb in refs.neighbours):
                agreement = None
        decides = self.habit_decides() if habit else {}
        vote = HABIT_DECISIVE if shares and all(decides.get(f, False) for f in shares) else HABIT_VOTE
        return _consensus([nb.ordering for nb in refs.neighbours], refs.d_f, ASSIGNMENT_VOTE_WIDTH,
                          affinity=agreement, floor=0.0, habit=habit, habit_vote=vote)

    def _side_blocks(self) -> dict[str, np.ndarray]:
        """Per object class, (k, n, 3): its examples' side features in finger order (rows without them left out)."""
        db = self.database
        names = tuple(getattr(db.features, 'side_names', ())) if db is not None else ()
        if not names:
            return {}
        cols = [db.features.local_names.index(name) for name in names]
        have = db.local_mask[:, cols].all(axis=1)
        rows: dict[str, list[int]] = {}
        for i, ex in enumerate(db.examples):
            if ex.source.object_class and have[i]:
                rows.setdefault(ex.source.object_class, []).append(i)
        return {c: db.local[np.ix_(idx, range(db.n_fingers), cols)] for c, idx in rows.items()}

    def habit_orderings(self, refs: _References, shares: dict | None = None) -> dict[tuple, float] | None:
        """The orderings of the query's contacts that its form classes' :meth:`side_habits` give, as shares.

        Form class f (share ``share_f``, :meth:`form_classes`) gives the ordering sigma (finger i holds
        query contact sigma[i]) its rule scores best: where the class has soft-sign weights W_f
        (:meth:`side_sign_habits`) ``argmax_sigma sum_i,a W_f,i,a tanh(s_sigma[i],a / SIGN_SCALE)``, else the
        ordering whose contacts' side features are nearest the class's mean finger sides,
        ``argmin_sigma sum_i |s_sigma[i] - H_f,i|^2``; s the query's raw side features (the rules of
        :func:`~grasp_ik_ros.evaluation.habits.side_consistency`). None when the query has no form classes
        or no side features, or the features name no sides.
        """
        shares = self.form_classes(refs) if shares is None else shares
        habits = self.side_habits()
        db, q = self.database, refs.query
        if shares is None or not habits or q is None:
            return None
        cols = [db.features.local_names.index(name) for name in db.features.side_names]
        if not q.local_mask[cols].all():
            return None
        sides = q.local[:, cols][db.orderings]  # (n!, n, 3): finger i's contact in each ordering
        out: dict[tuple, float] = {}
        signs = self.side_sign_habits()
        for f, share in sorted(shares.items()):
            h = habits.get(f)
            if h is None:
                continue
            w = signs.get(f)
            if w is not None:
                cost = -sign_habit_scores(sides, w)
            else:
                cost = ((sides - h.reshape(db.n_fingers, len(cols))) ** 2).sum(axis=(1, 2))
            best = tuple(int(c) for c in db.orderings[int(np.argmin(cost))])
            out[best] = out.get(best, 0.0) + share
        return out or None

    def side_agreement(self, refs: _References, shares: dict | None = None) -> np.ndarray | None:
        """(T,) how far each reference's class places the fingers as the query's form classes do, or None.

        For reference r of class c: ``sum_f share_f max(0, cos(H_c, H_f))`` over the query's
        :meth:`form_classes` f, H being the classes' :meth:`side_habits` (a class agrees with itself
        fully; a reference without a class or a habit, or a form class without one, adds 0). A
        reference of another class whose demonstrations put the fingers on the same sides (seen from
        the robot) agrees as much as one of the query's class; one of a class with the mirrored habit
        (the thumb on the other side) not at all: its ordering of the query's contacts is evidence of
        the other habit. None when the query has no form classes or the features name no sides.
        """
        shares = self.form_classes(refs) if shares is None else shares
        habits = self.side_habits()
        if shares is None or not habits:
            return None

        def agree(a: str, b: str) -> float:
            if a == b:
                return 1.0
            ha, hb = habits.get(a), habits.get(b)
            if ha is None or hb is None:
                return 0.0
            norm = float(np.linalg.norm(ha) * np.linalg.norm(hb))
            return max(0.0, float(ha @ hb) / norm) if norm > 1e-12 else 0.0

        out = []
        for nb in refs.neighbours:
            c = nb.example.source.object_class
            out.append(sum(share * agree(c, f) for f, share in shares.items()) if c and c in habits else 0.0)
        return np.array(out)

    def with_params(self, **changes) -> GraspSolver:
        """A solver sharing the robot and database with some parameters changed (validated).

        It shares what this one learnt from the examples too (each table is keyed by its database, and the
        left-out tests by T: one of another T is learnt again).
        """
        other = GraspSolver(self.robot, self.database, self.params.replaced(**changes))
        for name in _LEARNT:
            setattr(other, name, getattr(self, name))
        return other

    # ------------------------------------------------------------------ solving
    def solve(self, contacts: ContactSet, **overrides) -> SolveResult:
        """Solve one contact set.

        Args:
            contacts: the contacts (any order), in the robot's base frame.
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
        if db is None or len(db) == 0:
            refs = _References.cold_start(self.robot)
            notes.append("cold start: no examples loaded, so the search imitates the robot's home posture; "
                         'record or load examples to imitate a demonstrator')
        else:
            if params.examples_count > len(db):
                notes.append(f'T (examples_count) = {params.examples_count} is larger than the {len(db)} examples '
                             f'loaded: used T = {len(db)}')
            refs = _References.nearest(db, contacts, min(params.examples_count, len(db)))
        feat_ms = (time.perf_counter() - tf) * 1e3
        ts = time.perf_counter()
        tree = IKTree(ik, contacts, params.resolution, seeds=refs.joints)
        ctx = _Context(self, refs, params, tree)
        cands = ctx.search() if params.mode is SearchMode.IMITATE or tree.feasible_assignments else []
        if not cands:  # every assignment was decided infeasible
            res = self._fail(tree.ctx.infeasible_reason(), params, t0, tree)
            res.missing_features = refs.missing
            return res
        search_ms = (time.perf_counter() - ts) * 1e3
        res = self._result(ctx, cands, params, t0, feat_ms, search_ms)
        if notes:
            res.stats['notes'] = notes
        return res

    def _fail(self, reason, params, t0, tree: IKTree | None = None) -> SolveResult:
        stats = tree.stats.to_dict() if tree is not None else {}
        stats['time_ms'] = (time.perf_counter() - t0) * 1e3
        return SolveResult(False, reason, joint_names=self.robot.joint_names, stats=stats, mode=params.mode.value,
                           finger_names=self.robot.finger_names)

    def _result(self, ctx: _Context, cands: list[Candidate], params, t0, feat_ms, search_ms) -> SolveResult:
        tree = ctx.tree
        r = self.robot
        stats = tree.stats.to_dict()
        stats.update(features_ms=feat_ms, search_ms=search_ms, examples=ctx.refs.database_size,
                     T=len(ctx.refs.joints), resolution=params.resolution, alpha=params.alpha,
                     cold_start=ctx.refs.cold)
        # verify in cost order, only as far as the answer and its distinct alternatives need
        best = None
        alts = []
        seen = set()
        for c in cands:
            if r.violations(c.q, tree.contacts, c.assignment, params.friction, params.tolerance):
                continue
            key = (c.assignment, r.posture(c.q))
            if best is None:
                best = c
                seen.add(key)
            elif key not in seen:
                seen.add(key)
                alts.append({'assignment': list(c.assignment), 'joints': r.as_dict(c.q), 'cost': float(c.cost),
                             'posture': key[1], 'example': ctx.refs.example_id(c.example_index)})
            if len(alts) >= params.k_best - 1:
                break
        if best is None:
            stats['time_ms'] = (time.perf_counter() - t0) * 1e3
            return SolveResult(False, 'internal error: no candidate passed the forward-kinematics check',
                               joint_names=r.joint_names, stats=stats, mode=params.mode.value,
                               missing_features=ctx.refs.missing, finger_names=r.finger_names)
        tips = r.fingertips(best.q).points
        pts = tree.contacts.points[list(best.assignment)]
        err = float(np.max(np.linalg.norm(tips - pts, axis=1)))
        example = ctx.refs.describe(best.example_index, float(best.terms.get('d_T', float('nan'))))
        stats['time_ms'] = (time.perf_counter() - t0) * 1e3  # the whole solve, the check of the answer included
        return SolveResult(True, '', best.assignment, r.joint_names, tuple(float(v) for v in best.q), tips, err,
                           example, float(best.cost), best.terms, stats, alts, ctx.refs.missing, params.mode.value,
                           r.finger_names)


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


#: A finite domain with at most this many values is searched exhaustively by the imitate mode.
FINITE_BRANCHING = 8
#: The imitate mode's descents keep at most this many nodes per level below one assignment (the
#: nearest to the example, by the cost's weighted joint distance): a four-finger hand on a numeric IK
#: otherwise follows every combination of its fingers' small finite domains (hundreds of arm completions).
IMITATE_BEAM = 16
#: The imitate mode's descents start from at most this many values of the first ranges of all the hand's
#: assignments together: each assignment gets ``IMITATE_SPREAD // n!`` of its first range's values (at least one,
#: its ends included, evenly spaced). The first range's choice shapes the whole arm (a redundant arm's hand roll
#: decides its swivel): a gripper's two assignments get 4 values each (held-out seeds 3, 7, 11 of a gripper on a
#: redundant arm: the same matches as with 8 each, in 60 ms against 100 ms), a three-finger hand's 6 one, a four-finger
#: hand's 24 one (a four-finger hand on a 6-joint arm, 24 queries: 8 each measured assignment match 92 % against
#: 88 %, 6.9 s against 0.8 s a solve).
IMITATE_SPREAD = 8
#: The imitate mode descends up to this many feasible assignments (in bound order) together, each level of all of
#: them in one batch of the numeric IK (a four-finger hand's 24 in one round: 1.6-1.7 s against 1.9-2.0 s one by one).
IMITATE_ROUND = 24
#: The first round holds this many: the feasible assignment of the lowest bound alone, usually the references'
#: consensus, whose best leaf then bounds out the others (each of which pays ``posture_weight``) before any of them is
#: descended. The same answers as a first round of IMITATE_ROUND (held-out seeds 1, 3, 11 of a gripper on a redundant
#: arm, 270 queries, and 3, 7 of a four-finger hand on a 6-joint arm, 48: every answer bit for bit), in 39-43 ms
#: against 65-75 ms and 250-300 ms against 760-820 ms a solve.
IMITATE_FIRST_ROUND = 1
#: Values of the first range the imitate mode starts from when it searches the best leaf's assignment again because
#: that leaf is not in the consensus posture (:meth:`_Context._posture_retry`). Held-out seeds 3, 7, 11 (270 queries of
#: a gripper on a redundant arm, 72 of a four-finger hand on a 6-joint arm): posture match 229 -> 230 and 57 -> 56
#: (the gripper wins one where the demonstrator took its class's posture; the hand wins one such and loses two where
#: the demonstrator fell back to the other posture, which the search had matched by missing the habit); fresh seeds 2,
#: 4 (180 and 48): 147 -> 149 and 33 -> 34; the same at 8, 16 and 32; assignments unchanged.
RETRY_SPREAD = 8


#: The examples nearest the query in its object's form that give its form classes (:meth:`GraspSolver.form_classes`).
FORM_NEIGHBOURS = 3
#: A form feature's within-class spread (:func:`_within_class_spread`) is at least this fraction of its range over
#: the examples (a feature every class holds exactly would otherwise divide by 0).
FORM_SPREAD_FLOOR = 1e-3


def _within_class_spread(values: np.ndarray, labels: list) -> np.ndarray:
    """(f,) each column's pooled within-class standard deviation over the rows (labels: each row's class).

    ``sqrt(sum_c sum_{i in c} (x_i - mean_c)^2 / (N - K))`` for N rows of K classes, at least
    :data:`FORM_SPREAD_FLOOR` of the column's range (and > 0); the range itself when no class has two
    rows (N = K: no spread within a class is known).
    """
    values = np.asarray(values, dtype=float)
    if not len(values):
        return np.ones(values.shape[1])
    span = np.ptp(values, axis=0)
    groups: dict = {}
    for i, label in enumerate(labels):
        groups.setdefault(label, []).append(i)
    dof = len(values) - len(groups)
    if dof < 1:
        return np.where(span > 0, span, 1.0)
    squares = sum(((values[idx] - values[idx].mean(axis=0)) ** 2).sum(axis=0) for idx in groups.values())
    return np.maximum(np.sqrt(squares / dof), np.maximum(FORM_SPREAD_FLOOR * span, 1e-12))


#: In the posture vote, a reference of a class the query's form does not share (affinity 0) still counts this much
#: of its kernel weight, one of a form class ``share + AFFINITY_FLOOR`` (:func:`_consensus`). A
#: cylinder's T nearest by d_F are often capsules (the contacts' geometry alike; their forms are not: a cylinder
#: fills 0.79 of its box, a capsule 0.65), and vote for the capsules' habit. Measured on held-out seeds 3, 7 and 11
#: (the gripper on the redundant arm, 30 queries each, and the four-finger hand on a 6-joint arm, 24): posture match
#: 69 -> 72 of 90 and 57 -> 57 of 72 at 0.1 (the same at three times that); at 0 (only the form's classes vote)
#: 72 of 90 and 55 of 72: where a class's habit is split (the four-finger hand's cylinders, 8 against 8) the
#: others decide. The form's classes alone predict a held-out object's class 86 of 90 times (3 nearest in form;
#: 1: 87) with the descriptors normalized as in d_F, 89 of 90 (the four-finger hand's 100 examples: 87 = 87) with each
#: divided by its spread within the classes (:func:`_within_class_spread`): imitate on the gripper's same seeds
#: then matched posture 72 -> 73 and assignment 85 -> 86 of 90, the four-finger hand's (30 queries each) 71 = 71 and
#: 72 = 72. The assignment vote weighted alike (or by the references' own postures being the consensus) gained 1-3
#: of 90 on the gripper and lost 2-4 of 72 on the four-finger hand: it is weighted by side agreement instead
#: (:meth:`GraspSolver.side_agreement`, see :data:`ASSIGNMENT_VOTE_WIDTH`).
AFFINITY_FLOOR = 0.1


#: The weight of the query's form classes' side habits in the assignment vote (:meth:`GraspSolver.habit_orderings`),
#: the references' weights summing to 1 (:func:`_consensus`): below 1, the habit decides where the
#: references disagree and never against all of them. Measured on held-out seeds 3, 7, 11 (30 queries each; the
#: consensus alone, then imitate's answers): the gripper's consensus right 86 -> 88 of 90 and the four-finger hand's
#: 74 -> 79 at 0.5 (at 0.20: 86, 77; 0.30: 87, 78; 0.7: 87, 81; 1: 84, 79; the habits alone: 84, 72); imitate's
#: assignment match 86 -> 88 and 72 -> 77 of 90, the postures the same (73, 71); at 0.30 87 and 76, at 0.7 87 and 78.
#: With the soft-sign habits (:meth:`GraspSolver.side_sign_habits`), on the same seeds with 90 queries each for the
#: gripper (270) and 24 each for the four-finger hand (72), imitate's assignment match: 258 and 62 at 0.5, 258 and 62
#: at 0.7, 261 and 65 at 0.9, 265 and 62 at 1.2 (above 1 the habit overrules unanimous references), 265 at 1.5; the
#: mean habits alone at 0.5: 255 and 62; postures 227 and 57 at every value. Checked on fresh seeds 2 and 4 (the
#: gripper, 90 each): 170 of 180 before (mean habits, 0.5), 175 at 0.9; the four-finger hand (24 each) 45 = 45 of 48,
#: its postures 34 -> 33. Not kept: a vote above 1 for the soft-sign
#: classes alone (265 of 270 on the tuning seeds at 1.2 to 3, but 174 of 180 at 1.5 on seeds 2 and 4).
HABIT_VOTE = 0.9
#: The habit's weight in the assignment vote where it decides alone (:meth:`GraspSolver.habit_decides`): the
#: references' weights sum to 1, so they only break ties between the orderings the form classes' habits give.
HABIT_DECISIVE = 1e3


#: The side feature (a direction component, 0..1) at which a contact counts as clearly on one side of an axis in the
#: soft-sign habit (:meth:`GraspSolver.side_sign_habits`): tanh(s / SIGN_SCALE).
SIGN_SCALE = 0.1


#: A side feature within this of 0 is on neither side of its axis (:func:`sign_habit_weights`,
#: :func:`sign_habit_scores`): a grasp from above puts a gripper's two contacts at one height, their
#: ``side_up`` +-1e-17 by rounding, whose signs would otherwise be learnt as a habit and "predict" examples by chance.
SIGN_FLOOR = 1e-6


def sign_habit_weights(block: np.ndarray) -> np.ndarray:
    """(n, 3) log-odds that each finger's side feature is positive over ``block`` (k, n, 3), Laplace-smoothed.

    ``(k_+ + 1) / (k_+ + k_- + 2)`` with k_+ and k_- the examples beyond :data:`SIGN_FLOOR` on either side.
    """
    plus = (block > SIGN_FLOOR).sum(axis=0)
    minus = (block < -SIGN_FLOOR).sum(axis=0)
    p = (plus + 1.0) / (plus + minus + 2.0)
    return np.log(p) - np.log1p(-p)


def sign_habit_scores(sides: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(P,) the soft-sign habit's score of each ordering: ``sides`` (P, n, 3), ``weights`` (n, 3).

    ``sum tanh(s / SIGN_SCALE) w``, a side within :data:`SIGN_FLOOR` of 0 counting 0.
    """
    signs = np.where(np.abs(sides) > SIGN_FLOOR, np.tanh(sides / SIGN_SCALE), 0.0)
    return (signs * weights).sum(axis=(1, 2))


#: The side-habit rules a class can have (:meth:`GraspSolver.side_sign_habits`), in the order ties go: the soft signs
#: of every robot-facing axis, the mean habit, the soft signs of one axis alone (``signs:a``, a = 0 towards the
#: object, 1 left, 2 up).
HABIT_RULES = ('signs', 'mean', 'signs:0', 'signs:1', 'signs:2')


def habit_rule_weights(block: np.ndarray, rule: str, signs: np.ndarray | None = None) -> np.ndarray | None:
    """A rule's soft-sign weights (n, 3) learnt from ``block`` (k, n, 3); None for the mean habit.

    ``signs``: :func:`sign_habit_weights` (of ``block``, when already computed); ``signs:a``: those of axis a
    alone (the others' 0).
    """
    if rule == 'mean':
        return None
    weights = sign_habit_weights(block) if signs is None else signs
    if rule != 'signs':
        keep = np.zeros(weights.shape[1])
        keep[int(rule.split(':')[1])] = 1.0
        weights = weights * keep
    return weights


def habit_rule_hits(block: np.ndarray, orderings: np.ndarray) -> dict[str, int]:
    """How many of a class's examples each of :data:`HABIT_RULES` predicts, each example left out in turn.

    ``block`` (k, n, 3): the examples' side features in finger order; ``orderings`` (n!, n) with the
    identity among them (an example's own assignment). The mean rule predicts the ordering of the
    left-out example's contacts nearest the others' mean (squared distance), a soft-sign rule the
    one :func:`sign_habit_scores` scores best with the others' :func:`habit_rule_weights`; a rule that
    scores another ordering as well (within 1e-9) predicts nothing (a miss).
    """
    identity = int(np.nonzero((orderings == np.arange(orderings.shape[1])).all(axis=1))[0][0])
    hits = dict.fromkeys(HABIT_RULES, 0)
    for i in range(len(block)):
        rest = np.delete(block, i, axis=0)
        sides = block[i][orderings]  # the left-out example's fingers' sides, re-assigned by each ordering
        signs = sign_habit_weights(rest)
        for rule in HABIT_RULES:
            weights = habit_rule_weights(rest, rule, signs)
            if weights is None:
                score = -((sides - rest.mean(axis=0)) ** 2).sum(axis=(1, 2))
            else:
                score = sign_habit_scores(sides, weights)
            others = np.delete(score, identity)
            hits[rule] += int(not len(others) or score[identity] > others.max() + 1e-9)
    return hits


def best_habit_rule(hits: dict[str, int]) -> str:
    """The rule of :func:`habit_rule_hits` that predicts most, ties going in the order of :data:`HABIT_RULES`."""
    return max(HABIT_RULES, key=lambda rule: (hits[rule], -HABIT_RULES.index(rule)))


#: The assignment vote's kernel width, as a fraction of the posture vote's (d_F,min): an ordering of the query's
#: contacts is a relation between two grasps and carries over only from a grasp made alike (a class's posture habit
#: carries over from any of its grasps). Measured on held-out seeds 3, 7 and 11 (a gripper on a redundant arm, 30
#: queries, and a four-finger hand, 24, on each: 162 in all): 144 consensus assignments right at 0.1, 142 at a quarter,
#: 139 at 1 (the posture vote's width); the nearest reference's ordering alone 142. Each vote also counts by its
#: reference's side agreement with the query's form classes (:meth:`GraspSolver.side_agreement`, floor 0): the same
#: seeds' consensus assignments right 85 of 90 (gripper) and 61 of 72 (four-finger hand), against 83 and 61 unweighted
#: and 84-85 and 59 weighted by the form classes' share of the reference's own class (``class_affinity``, floor 0 or
#: 0.1): a cylinder's nearest are often capsules, whose thumb is on the other side, and a four-finger hand's
#: cylinder learns as much from the ellipsoids, whose thumb is on the same side. Floor 0.1: 84 and 61.
ASSIGNMENT_VOTE_WIDTH = 0.1


def _evenly_spread(idx: list[int], count: int) -> list[int]:
    """At most ``count`` of ``idx``, evenly spread over it (its first and last in)."""
    if len(idx) <= count:
        return list(idx)
    return [idx[k] for k in np.unique(np.linspace(0, len(idx) - 1, count).round().astype(int))]


def grasp_place(contacts: ContactSet) -> np.ndarray:
    """Where a grasp is in the workspace: its contacts' centroid in the base frame (metres)."""
    return np.asarray(contacts.points, dtype=float).mean(axis=0)


def _consensus(postures: list, d_f: np.ndarray, width: float = 1.0, affinity: np.ndarray | None = None,
               floor: float = AFFINITY_FLOOR, habit: dict | None = None, habit_vote: float = HABIT_VOTE) -> str:
    """The posture (or assignment) the references agree on: votes weighted ``exp(-(d_F - d_F,min) / (width d_F,min))``.

    A vote is a posture, or a mapping posture -> share (a class's habit, summing to 1). The
    nearest reference counts 1, one twice as far about 0.37 (width 1); ties go to the posture voted
    for first. Any hashable vote works (the assignment vote's orderings). With an ``affinity`` (per
    reference, >= 0: its class's share among the query's form classes) the weights are multiplied by
    ``affinity + floor`` (:data:`AFFINITY_FLOOR`; the assignment vote's side agreement: 0). With a
    ``habit`` (vote -> share, summing to 1: the assignment vote's :meth:`GraspSolver.habit_orderings`) the
    references' weights are scaled to sum to 1 and the habit adds ``habit_vote`` times its shares
    (voted for after the references): at :data:`HABIT_VOTE` it decides where the references disagree,
    not against them all; at :data:`HABIT_DECISIVE` it decides, the references breaking its ties.
    """
    d = np.asarray(d_f, dtype=float)
    scale = max(float(d.min()), 1e-3) * width
    weights = np.exp(-(d - d.min()) / scale)
    if affinity is not None:
        weights = weights * (np.asarray(affinity, dtype=float) + floor)
    votes: dict[str, float] = {}
    first = {}
    if habit:
        total = float(weights.sum())
        weights = weights / total if total > 0 else weights
        postures = list(postures) + [dict(habit)]
        weights = np.append(weights, habit_vote)
    for i, (posture, w) in enumerate(zip(postures, weights)):
        share = posture if isinstance(posture, dict) else {posture: 1.0}
        for p, f in share.items():
            votes[p] = votes.get(p, 0.0) + float(w) * f
            first.setdefault(p, i)
    return max(votes, key=lambda p: (votes[p], -first[p]))


class _Context:
    """One search: the references (the T examples or the home posture) and the tree."""

    def __init__(self, solver: GraspSolver, refs: _References, params: SolverParams, tree: IKTree):
        self.solver = solver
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
        self.w_j = params.joint_weight * params.decay ** solver._rank / solver._spans
        shares = solver.form_classes(refs)
        affinity = solver.class_affinity(refs, shares)
        self.posture = _consensus(solver.posture_votes(refs), self.d_f, affinity=affinity)
        #: When no reference is of the query's form classes (a cylinder whose 5 nearest examples are capsules),
        #: the form classes' posture habits decide, not the other classes' (:meth:`GraspSolver.form_posture`).
        #: Held-out seeds 3, 7, 11 (the gripper on a redundant arm, 270 queries): posture match 227 -> 229; fresh
        #: seeds 2, 4 (180): 148 -> 147 (a query where the demonstrator did not take its class's posture and the
        #: capsules' habit matched it by chance); the four-finger hand's 57 = 57 of 72 and 33 = 33 of 48.
        if affinity is not None and not affinity.any():
            self.posture = solver.form_posture(shares) or self.posture
        self._ref_postures = robot.postures_of(refs.joints)
        #: The assignment the references and the form classes' habits agree on (None without side features).
        self.assignment = solver.assignment_consensus(refs, shares)
        self._fixed: dict | None = None  # assignment -> fixed_terms, when computed for every assignment at once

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
        a_term = self.a_term(assignment, t)
        j_term = float(np.sum(self.w_j * np.abs(q - self.ex_q[t])))
        f_term = self.w_f * float(self.d_f[t])
        terms = {'features': f_term, 'assignment': a_term, 'joints': j_term,
                 'd_T': float(self.d_t(assignment[0])[t])}
        return f_term + a_term + j_term, terms

    # -- search
    def search(self) -> list[Candidate]:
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
        if self.params.k_best == 1 and values and self._first_level_bound(leaf, values) >= best:
            return np.zeros((0, len(self.solver.robot.joints)))
        sols = complete(values, self.params.resolution)
        if sols is None:
            return None
        qs = np.concatenate(sols) if sols else np.zeros((0, len(self.solver.robot.joints)))
        self.tree.count_batch_leaves(len(qs))
        return qs if len(qs) else None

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
        search scores it) plus ``posture_weight`` when its posture is not the consensus, and the
        assignment's vote term (:meth:`_assignment_votes`, in its fixed terms). Kept:
        the cheapest few and the cheapest of each posture (the answer, alternatives, and spares
        should the check of the answer fail).
        """
        robot = self.solver.robot
        joints = np.abs(qs[:, None, :] - self.ex_q[None, :, :]) @ self.w_j
        fixed = self._fixed.get(assignment) if self._fixed else None
        total = (self.fixed_terms(assignment) if fixed is None else fixed)[None, :] + joints  # (N, T)
        ts = np.argmin(total, axis=1)
        postures = robot.postures_of(qs)
        off = np.array([p != self.posture for p in postures], dtype=float)
        cost = total[np.arange(len(qs)), ts] + self.params.posture_weight * off
        order = np.argsort(cost, kind='stable').tolist()
        keep = order[: 2 * self.params.k_best + 2]
        for p in set(postures):
            first = next(i for i in order if postures[i] == p)
            if first not in keep:
                keep.append(first)
        # the kept leaves' terms as :meth:`total` gives them (the same operations), the per-example ones once
        vote = float(self._assignment_votes([assignment])[0])
        d_t = self.d_t(assignment[0])
        kept_ts = ts[keep].tolist()
        a_terms = {t: self.a_term(assignment, t) for t in set(kept_ts)}
        j_terms = np.sum(self.w_j * np.abs(qs[keep] - self.ex_q[kept_ts]), axis=1).tolist()
        out = []
        for i, t, j_term in zip(keep, kept_ts, j_terms):
            f_term = self.w_f * float(self.d_f[t])
            posture = self.params.posture_weight * float(off[i])
            terms = {'features': f_term, 'assignment': a_terms[t], 'joints': j_term, 'd_T': float(d_t[t]),
                     'posture': posture, 'assignment_vote': vote}
            out.append(Candidate(assignment, qs[i].copy(), t, f_term + a_terms[t] + j_term + posture + vote, terms,
                                 None))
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
        bounded = sorted(zip(bounds, assignments))
        cands: list[Candidate] = []
        best = math.inf
        tree.prepare()  # every assignment's partial IK at once; feasibility is asked below, in bound order
        spread = max(1, IMITATE_SPREAD // len(assignments))
        pending = list(bounded)
        first_round = True
        while pending:
            # the next IMITATE_ROUND feasible assignments (bound order) are descended together: a
            # numeric IK makes one level of all of them at once
            batch = []
            size = IMITATE_FIRST_ROUND if first_round else IMITATE_ROUND
            first_round = False
            while pending and len(batch) < size:
                bound, assignment = pending.pop(0)
                if self.params.k_best == 1 and bound >= best:
                    pending = []
                    break
                leaf = tree.assignment_leaf(assignment)
                if leaf is None:
                    continue
                qs = self._first_level_leaves(leaf, best)
                if qs is not None:
                    if len(qs):  # (none: bounded out)
                        found = self._ranked(assignment, qs)
                        cands.extend(found)
                        best = min([best] + [c.cost for c in found])
                else:
                    batch.append((assignment, leaf, self._descent_targets(assignment)))
            for found in self._descend_batch(batch, spread):
                cands.extend(found)
                best = min([best] + [c.cost for c in found])
        cands.extend(self._posture_retry(cands))
        return cands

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
        """The best leaf's assignment searched again when that leaf is not in the consensus posture.

        From :data:`RETRY_SPREAD` values of the assignment's first range, towards every reference in the
        consensus posture (every reference when none is): the descents below one value of a range keep the
        value nearest their reference's, and a posture held on one side of a range (a redundant arm's swivel)
        may lie between the values tried. Only where the tree is descended (a numeric partial IK): a closed
        form's first level leaves are every leaf already.
        """
        if not cands:
            return []
        best = min(cands, key=lambda c: (c.cost, c.assignment))
        robot = self.solver.robot
        if robot.posture(best.q) == self.posture:
            return []
        leaf = self.tree.assignment_leaf(best.assignment)
        if leaf is None or getattr(self.tree.assignment_ik(best.assignment), 'first_level_leaves', None) is not None:
            return []
        targets = [t for t, p in enumerate(self._ref_postures) if p == self.posture] or list(range(len(self.ex_q)))
        return self._descend_batch([(best.assignment, leaf, targets)], RETRY_SPREAD)[0]

    def _assignment_votes(self, assignments: list) -> np.ndarray:
        """(P,) the imitate mode's consensus term of each assignment: ``posture_weight`` unless it is the consensus.

        The references' best orderings (:attr:`assignment`) are what the features say about which
        finger holds which contact; the joint term compares raw joint values, which depend on where
        each reference's object lay, and may otherwise outvote them.
        """
        if self.assignment is None:
            return np.zeros(len(assignments))
        return self.params.posture_weight * np.array([tuple(a) != self.assignment for a in assignments], dtype=float)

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
        example at level 1); and when its posture is not the consensus (:attr:`posture`), also the
        reference of the consensus posture with the least d_T. A descent keeps one value per range,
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
