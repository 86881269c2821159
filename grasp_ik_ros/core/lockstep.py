"""Greedy descents of several tree nodes in lockstep: the hybrid search's descents, one per assignment.

A numeric partial IK spends its time in sequences of batched completions, whose cost is the
number of sequential iterations more than the rows. Descending the assignments one after the
other pays those sequences once per assignment; descending them together, one level at a time,
lets the partial IK compute the next level of every descent at once. A robot's
:class:`~grasp_ik_ros.core.robot.ContactIK` that can do that has ``prefetch(requests,
resolution)`` (the numeric IK of :mod:`grasp_ik_ros.robots.urdf`); for one without it the
descents are simply made level by level. Either way the nodes reached are those of descending
each alone: the same children, in the same order, picked by the same rule.
:func:`expand_together` does the same for the imitate search's descents, which follow every value
of a small finite domain (its frontier, level by level).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from grasp_ik_ros.core.domain import DomainKind
from grasp_ik_ros.core.tree import IKTree, Node


def descend_together(tree: IKTree, nodes: Sequence[Node], targets: Sequence[np.ndarray]) -> list[Node | None]:
    """Greedy descents of ``nodes``, each towards its target joint vector, one level at a time for all.

    At each joint level a descent takes the child whose value is closest to its target's value
    of that joint (the first such child on a tie: the one of lower value).

    Args:
        tree: the IK tree.
        nodes: nodes at or below the last assignment level.
        targets: one (m,) joint vector (``robot.joint_names`` order) per node.

    Returns:
        The leaf reached from each node (None for a dead end, which a valid partial IK never gives).
    """
    robot = tree.robot
    prefetch = getattr(tree.ctx, 'prefetch', None)
    ends: list[Node | None] = [None] * len(nodes)
    current = dict(enumerate(nodes))
    while current:
        if prefetch is not None:
            asked = [(n.assignment, n.prefix) for n in current.values() if n.children_ is None and not tree.is_leaf(n)]
            if asked:
                prefetch(asked, tree.resolution)
        for i, node in list(current.items()):
            if tree.is_leaf(node):
                ends[i] = current.pop(i)
                continue
            kids = tree.children(node)
            if not kids:
                current.pop(i)
                continue
            j = robot.index(tree.level_joint(node.level + 1))
            value = float(targets[i][j])
            current[i] = min(kids, key=lambda kid: abs(kid.value - value))
    return ends


def branch_level(tree: IKTree, frontier: list, targets: Sequence[np.ndarray], branching: int, beam: int | None,
                 weights: np.ndarray) -> tuple[list, list]:
    """One level of the imitate search's descents: ``(deeper, leaves)`` of a frontier of ``(node, i, cost)``.

    A node's children are every value of a finite domain of at most ``branching`` values, in a range
    (or a larger finite domain) the value closest to target ``i``'s (the first on a tie). ``cost`` is
    the path's weighted joint distance to its target (``weights`` per joint, ``robot.joint_names``
    order). With a ``beam``, each descent ``i`` keeps at most that many children per level, those of
    the least cost (the first on a tie), so a deep tree with many small finite domains (a many-finger
    hand on a numeric IK) is not followed into every combination of them.
    """
    robot = tree.robot
    made: dict[int, list] = {}
    joints: dict[int, int] = {}  # level -> its joint's index
    for node, i, cost in frontier:
        kids = tree.children(node)
        if not kids:
            continue
        level = node.level + 1
        j = joints.get(level)
        if j is None:
            j = joints[level] = robot.index(tree.level_joint(level))
        target = float(targets[i][j])
        if node.children_domain is DomainKind.RANGE or len(kids) > branching:
            gaps = [abs(k.value - target) for k in kids]
            kids = [kids[gaps.index(min(gaps))]]  # np.argmin's first least gap (finite values)
        made.setdefault(i, []).extend((kid, i, cost + float(weights[j]) * abs(kid.value - target)) for kid in kids)
    deeper, leaves = [], []
    for items in made.values():
        if beam is not None and len(items) > beam:
            order = sorted(range(len(items)), key=lambda k: items[k][2])[:beam]
            items = [items[k] for k in sorted(order)]
        for item in items:
            (leaves if tree.is_leaf(item[0]) else deeper).append(item)
    return deeper, leaves


def expand_together(tree: IKTree, nodes: Sequence[Node], targets: Sequence[np.ndarray], branching: int,
                    beam: int | None = None, weights: np.ndarray | None = None) -> None:
    """Make the children the imitate search's descents will visit, level by level for all nodes together.

    The descents follow :func:`branch_level`'s rule (``weights``: ones when not given), which is the
    rule of ``GraspSolver``'s imitate mode, which then finds every child it needs made. Before each
    level the partial IK is told every domain the frontier will ask for (``prefetch``, when it has it).

    Args:
        tree: the IK tree.
        nodes: nodes at or below the last assignment level.
        targets: one (m,) joint vector (``robot.joint_names`` order) per node.
        branching: the largest finite domain whose every value is followed.
        beam: the most children a descent keeps per level (None: every one).
        weights: (m,) per-joint weights of the beam's joint distance.
    """
    prefetch = getattr(tree.ctx, 'prefetch', None)
    weights = np.ones(len(tree.robot.joints)) if weights is None else weights
    frontier = [(node, i, 0.0) for i, node in enumerate(nodes) if not tree.is_leaf(node)]
    while frontier:
        if prefetch is not None:
            asked = [(n.assignment, n.prefix) for n, _i, _c in frontier if n.children_ is None]
            if asked:
                prefetch(asked, tree.resolution)
        frontier, _leaves = branch_level(tree, frontier, targets, branching, beam, weights)
