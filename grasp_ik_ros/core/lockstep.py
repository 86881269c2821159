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


def expand_together(tree: IKTree, nodes: Sequence[Node], targets: Sequence[np.ndarray], branching: int) -> None:
    """Make the children the imitate search's descents will visit, level by level for all nodes together.

    A descent follows every value of a finite domain of at most ``branching`` values and, in a
    range (or a larger finite domain), the value closest to its target (the first on a tie): the
    rule of ``GraspSolver``'s imitate mode, which then finds every child it needs made. Before each
    level the partial IK is told every domain the frontier will ask for (``prefetch``, when it has it).

    Args:
        tree: the IK tree.
        nodes: nodes at or below the last assignment level.
        targets: one (m,) joint vector (``robot.joint_names`` order) per node.
        branching: the largest finite domain whose every value is followed.
    """
    robot = tree.robot
    prefetch = getattr(tree.ctx, 'prefetch', None)
    frontier = [(node, i) for i, node in enumerate(nodes) if not tree.is_leaf(node)]
    while frontier:
        if prefetch is not None:
            asked = [(n.assignment, n.prefix) for n, _i in frontier if n.children_ is None]
            if asked:
                prefetch(asked, tree.resolution)
        deeper = []
        for node, i in frontier:
            kids = tree.children(node)
            if node.children_domain is DomainKind.RANGE or len(kids) > branching:
                j = robot.index(tree.level_joint(node.level + 1))
                kids = [kids[int(np.argmin([abs(k.value - targets[i][j]) for k in kids]))]] if kids else []
            deeper.extend((kid, i) for kid in kids if not tree.is_leaf(kid))
        frontier = deeper
