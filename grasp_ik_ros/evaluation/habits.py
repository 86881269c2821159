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
1 however the objects lie. The same with the imitate mode's other rule, the soft signs
(:meth:`~grasp_ik_ros.core.solver.GraspSolver.side_sign_habits`: the ordering whose contacts are
on the sides the class's fingers usually take, each axis counted by how consistently they take it),
and the soft signs of one axis alone; per class the best of these rules (as the imitate mode chooses
it, :func:`~grasp_ik_ros.core.solver.best_habit_rule`) is the share reported (what the class's examples
can predict). No ROS imports.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from grasp_ik_ros.core.example import Example
from grasp_ik_ros.core.solver import best_habit_rule, habit_rule_hits
from grasp_ik_ros.core.surface import egocentric_frame, hull_centre_3d

__all__ = ['finger_sides', 'side_consistency']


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
        a class's share is its best rule's (:func:`~grasp_ik_ros.core.solver.best_habit_rule`; classes with one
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
