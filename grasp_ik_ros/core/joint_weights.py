"""The imitate mode's joint weights, chosen on the examples: the paper's hierarchy or the examples' spread.

The joint term of a leaf's cost is ``sum_j w_j |q_j - e_j|`` with ``w_j = joint_weight * r_j / span_j``.
The paper sets the relevance ``r_j = decay^rank(j)`` by the robot's joint hierarchy: on an arm with a
hand, the arm's first joints weigh a hundredth of the fingers', so the cost hardly cares where the arm
goes (and a little noise on the contacts can move it far). A demonstrator may instead keep some joints
close to their usual values and let others vary; the examples show which:

* ``hierarchy``: ``r_j = decay^rank(j)`` (the paper's; the paper's modes always use it);
* ``spread``: ``r_j`` proportional to ``span_j / std_j`` of the examples' joint values (a standard deviation
  below 1 % of the span counts as 1 %), scaled to the hierarchy's sum: the examples share the joint term's
  weight among the joints, it weighs as much against the other terms and the coherence margin (with the
  least varying joint 1, the Panda's joint term weighed 2.8x more: its solves searched every assignment,
  1.8x slower, and a stream switched arm basins by 0.7 rad).

**Chosen on the examples by inverse optimality**: the demonstrated answers should be near the
optimum of the cost that imitates them. For each example (at most :data:`MAX_EXAMPLES`, spread evenly
over the database), its own joints are moved along its own contact manifold down the joint term
towards the cheapest of its T nearest other examples (:func:`~grasp_ik_ros.core.refine.refine_leaves`,
the fingertips kept on the contacts); the weighting whose moves are the smaller on average (the
span-normalized RMS of the move) wins; a tie, or fewer than :data:`MIN_EXAMPLES` examples, keeps the
hierarchy. Plain numpy; the robot is seen through ``fingertip_jacobian`` and its limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from grasp_ik_ros.core.preferences.model import REFIT_GROWTH
from grasp_ik_ros.core.refine import refine_leaves

__all__ = ['CHOICES', 'JointWeights']

#: The candidate relevance vectors.
CHOICES = ('hierarchy', 'spread')
#: Most examples the choice is made on (spread evenly over a larger database).
MAX_EXAMPLES = 100
#: Fewer examples than this: the hierarchy, unchosen.
MIN_EXAMPLES = 5
#: Most steps of each example's move down the joint term.
ITERATIONS = 40
#: The spread's smallest standard deviation, as a share of the joint's span.
MIN_SPREAD = 0.01


def spread_relevance(joints: np.ndarray, spans: np.ndarray, total: float | None = None) -> np.ndarray:
    """``(m,)`` ``span_j / std_j`` of the examples' joints ``(N, m)`` (std floored at 1 % of span).

    Scaled so that they sum to ``total`` (the hierarchy's sum: the examples choose how the joint term's weight is
    shared among the joints, not how much it weighs against the other terms and the coherence margin); without it,
    the largest is 1.
    """
    sd = np.maximum(np.std(np.asarray(joints, dtype=float), axis=0), MIN_SPREAD * spans)
    r = spans / sd
    return r * (total / float(np.sum(r))) if total is not None else r / float(np.max(r))


@dataclass(frozen=True)
class JointWeights:
    """The imitate mode's joint relevance of one database, and how it was chosen."""

    #: ``(m,)`` the relevance ``r_j`` (the weights are ``joint_weight * r_j / span_j``)
    relevance: np.ndarray
    #: one of :data:`CHOICES`
    choice: str
    #: the database (by identity) it belongs to
    database: object = field(repr=False, compare=False)
    #: examples the choice was made on (0: not chosen)
    chosen_on: int = 0
    #: the mean move of each candidate (the choice's scores), empty when not chosen
    scores: dict = field(default_factory=dict)

    def describe(self) -> dict:
        """For the solver's report: the choice, its scores and the relevance."""
        return {'choice': self.choice, 'chosen_on': self.chosen_on,
                'scores': {k: round(v, 5) for k, v in self.scores.items()},
                'relevance': [round(float(r), 4) for r in self.relevance]}

    @classmethod
    def fit(cls, robot, database, hierarchy: np.ndarray, spans: np.ndarray, count: int,
            previous: JointWeights | None = None) -> JointWeights:
        """The relevance for ``database`` (its T = ``count`` nearest examples as the search takes them).

        With ``previous`` chosen on a database at most ``REFIT_GROWTH`` smaller (the preference model's rule), its
        choice is kept (the spread computed again on the new examples): a taught example does not pay for a new choice.
        """
        hierarchy = np.asarray(hierarchy, dtype=float)
        n = 0 if database is None else len(database)
        if n < MIN_EXAMPLES:
            return cls(hierarchy, 'hierarchy', database)
        joints = np.asarray(database.joints, dtype=float)
        candidates = {'hierarchy': hierarchy, 'spread': spread_relevance(joints, spans, float(np.sum(hierarchy)))}
        if previous is not None and previous.chosen_on and n <= (1.0 + REFIT_GROWTH) * previous.chosen_on:
            return cls(candidates[previous.choice], previous.choice, database, previous.chosen_on, previous.scores)
        scores = {name: _mean_move(robot, database, joints, rel / spans, spans, count)
                  for name, rel in candidates.items()}
        best = min(CHOICES, key=lambda c: (scores[c], CHOICES.index(c)))
        if not scores[best] < scores['hierarchy']:
            best = 'hierarchy'
        return cls(candidates[best], best, database, n, scores)


def _mean_move(robot, database, joints: np.ndarray, w: np.ndarray, spans: np.ndarray, count: int) -> float:
    """The mean span-normalized RMS move of the examples' joints down the joint term ``w`` (module docstring)."""
    n = len(database)
    rows = np.unique(np.linspace(0, n - 1, min(n, MAX_EXAMPLES)).round().astype(int))
    starts, targets, points = [], [], []
    for i in rows.tolist():
        others = [nb.index for nb in database.nearest(database.example_query(i), min(count + 1, n)) if nb.index != i]
        others = others[:count]
        if not others:
            continue
        costs = np.abs(joints[others] - joints[i]) @ w  # the cheapest of the T by the joint term, as a leaf scores
        starts.append(joints[i])
        targets.append(joints[others[int(np.argmin(costs))]])
        example = database.examples[i]
        points.append(np.asarray(example.contacts.points, dtype=float)[list(example.assignment)])
    if not starts:
        return 0.0
    q0 = np.array(starts)
    q = refine_leaves(robot, q0, np.array(targets), np.array(points), w, iterations=ITERATIONS)
    d = (q - q0) / spans
    return float(np.mean(np.sqrt(np.mean(d * d, axis=1))))
