"""How consistently a demonstrator assigns its fingers, measured in the frame its habits live in.

The 3-D demonstrator's own consistency (:func:`grasp_ik_ros.sim.demonstrator3d.self_consistency`)
counts, per object class, the share of examples with the class's most frequent *contact-order*
assignment. The contact order is the contacts sorted by azimuth about the object's centre, which
turns with where the object lies in the workspace: two grasps made the same way (the thumb on the
same side, seen from the robot) get different contact-order assignments when their objects lie at
different azimuths. So that number is not the ceiling of the imitation table's assignment match
(which asks: did the solver put each finger on the demonstrator's contact?).

:func:`side_consistency` measures the demonstrator the way the habit is defined: per class, leave
one example out, average the other examples' finger directions (each finger's contact seen from
the contacts' hull centre, in :func:`~grasp_ik_ros.core.surface.egocentric_frame`: towards the
object, left, up), and predict the left-out example's assignment as the ordering of its contacts
whose directions are nearest those means (the sum of squared differences); the share predicted
right. A demonstrator that always puts its thumb on the same side of each class's objects scores
1 however the objects lie. The same with another rule, the soft signs (:func:`sign_habit_scores`:
the ordering whose contacts are on the sides the class's fingers usually take, each axis counted
by how consistently they take it), and the soft signs of one axis alone; per class the best of
these rules (:func:`best_habit_rule`) is the share reported (what the class's examples can
predict). These rules measure a demonstrator; the solver does not use them. No ROS imports.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from grasp_ik_ros.core.example import Example
from grasp_ik_ros.core.surface import egocentric_frame, hull_centre_3d

__all__ = ['HABIT_RULES', 'best_habit_rule', 'finger_sides', 'habit_rule_hits', 'side_consistency']


#: The side feature (a direction component, 0..1) at which a contact counts as clearly on one side of an axis in the
#: soft-sign habit (:func:`side_consistency`): tanh(s / SIGN_SCALE).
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


#: The side-habit rules a class can have (:func:`side_consistency`), in the order ties go: the soft signs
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


def finger_sides(example: Example) -> np.ndarray | None:
    """``(n, 3)`` each finger's contact direction from the hull centre, seen from the robot; None if undefined."""
    points = example.contacts.points
    if points.shape[1] != 3:
        return None
    h = hull_centre_3d(points)
    frame = egocentric_frame(h)
    d = points[list(example.assignment)] - h
    length = np.linalg.norm(d, axis=1)
    if frame is None or np.any(length <= 1e-9):
        return None
    return (d / length[:, None]) @ frame.T


def side_consistency(examples: Sequence[Example]) -> dict:
    """Per class and overall, the share of examples whose assignment the class's other examples predict (module doc).

    Returns:
        ``{'classes': {cls: share}, 'assignment': overall share, 'assignment_mean': the mean habit's,
        'assignment_sign': the soft signs' of every axis, 'assignment_axis': the best single axis's per class}``:
        a class's share is its best rule's (:func:`best_habit_rule`; classes with one
        example, or examples without 3-D contacts, are left out; overall weighted by count; None when empty).
    """
    by_class: dict[str, list[np.ndarray]] = {}
    for ex in examples:
        sides = finger_sides(ex)
        if sides is not None:
            by_class.setdefault(ex.source.object_class, []).append(sides)
    out: dict = {'classes': {}}
    hits = {'best': 0, 'mean': 0, 'sign': 0, 'axis': 0}
    total = 0
    for cls, rows in sorted(by_class.items()):
        if len(rows) < 2:
            continue
        stack = np.array(rows)  # (k, n, 3) finger order
        n = stack.shape[1]
        perms = np.array(list(itertools.permutations(range(n))))
        rule_hits = habit_rule_hits(stack, perms)  # each example left out in turn
        best = rule_hits[best_habit_rule(rule_hits)]
        out['classes'][cls] = best / len(stack)
        hits['best'] += best
        hits['mean'] += rule_hits['mean']
        hits['sign'] += rule_hits['signs']
        hits['axis'] += max(v for rule, v in rule_hits.items() if rule.startswith('signs:'))
        total += len(stack)
    out['assignment'] = hits['best'] / total if total else None
    out['assignment_mean'] = hits['mean'] / total if total else None
    out['assignment_sign'] = hits['sign'] / total if total else None
    out['assignment_axis'] = hits['axis'] / total if total else None
    return out
