"""The inverse-kinematics tree (paper Sec. IV-B1), built lazily while it is searched.

Levels, below the root:

* ``1 .. n-1``: finger assignments. A node at level k says which contact finger k holds; its
  children are the contacts not yet taken. The last finger takes the remaining contact, so it
  has no level (n! leaves in this upper subtree).
* ``n .. n+m-1``: one joint each, in the robot's hierarchy order. A node holds a value of its
  joint; its children are the valid values of the next joint given every value above it (the
  partial IK: one value, a finite set, or ranges discretized at resolution R).

A node exists only when it has a completion: an assignment node only when some assignment
below it is kinematically feasible, a joint node only for values the partial IK returns (each of
which has a completion). So a descent never dead-ends.

Children exist only for the nodes that the search expands (:meth:`IKTree.children`); the
feasibility of the n! assignments is decided once, when the root is expanded, with one batched
scan of their first joint (it is needed to know which assignment nodes exist at all).
:meth:`IKTree.build_full` expands everything, for reference and statistics.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.domain import DomainKind
from grasp_ik_ros.core.robot import PartialIK, all_assignments
from grasp_ik_ros.errors import InvalidParameterError


@dataclass(eq=False)
class Node:
    """A tree node.

    Attributes:
        level: 0 for the root, 1..n-1 assignment levels, n..n+m-1 joint levels.
        value: the contact index (assignment levels) or the joint value (joint levels).
        parent: the parent node (None for the root).
        assignment: contacts taken by fingers 1..k so far (the full assignment from level n-1 on).
        prefix: joint values fixed so far, in hierarchy order.
    """

    level: int
    value: float | int | None
    parent: Node | None
    assignment: tuple[int, ...]
    prefix: tuple[float, ...]
    children_: list[Node] | None = field(default=None, repr=False)
    kind: str = ''
    children_domain: DomainKind | None = field(default=None, repr=False)


@dataclass
class TreeStats:
    """Counts of what a search (or a full build) generated.

    Attributes:
        level_names: the name of each level below the root.
        nodes_per_level: nodes generated at each level below the root.
        ik_calls: partial-IK domain calls.
        ik_evaluations: closed-form evaluations (batched) made by the partial IK.
        feasible_assignments: assignments with at least one solution.
        seconds: wall time spent expanding nodes.
    """

    level_names: list[str]
    nodes_per_level: list[int]
    ik_calls: int = 0
    ik_evaluations: int = 0
    feasible_assignments: int = 0
    seconds: float = 0.0

    @property
    def nodes(self) -> int:
        """Total nodes generated."""
        return int(sum(self.nodes_per_level))

    @property
    def leaves(self) -> int:
        """Nodes generated at the last level (IK solutions, after a full build)."""
        return int(self.nodes_per_level[-1])

    def to_dict(self) -> dict:
        """JSON-friendly form."""
        return {
            'level_names': list(self.level_names),
            'nodes_per_level': [int(v) for v in self.nodes_per_level],
            'nodes': self.nodes,
            'ik_calls': int(self.ik_calls),
            'ik_evaluations': int(self.ik_evaluations),
            'feasible_assignments': int(self.feasible_assignments),
        }


class IKTree:
    """The IK tree of one contact set (lazy; see the module docstring).

    Args:
        ik: the robot's partial IK (:meth:`grasp_ik_ros.core.robot.Robot.partial_ik`).
        contacts: the contact set (one contact per finger).
        resolution: R, the number of values a range is discretized into (>= 2).
        seeds: (k, m) joint vectors the partial IK may start numeric completions from (the
            references the search imitates); None for none.
    """

    def __init__(self, ik: PartialIK, contacts: ContactSet, resolution: int = 20, seeds: np.ndarray | None = None):
        """Prepare the tree; nothing below the root is generated yet."""
        if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or resolution < 2:
            raise InvalidParameterError(f'resolution R must be an integer >= 2, got {resolution!r}')
        self.ik = ik
        self.robot = ik.robot
        self.contacts = contacts
        self.resolution = int(resolution)
        self.n = self.robot.n_fingers
        self.m = len(self.robot.hierarchy)
        self.ctx = ik.for_contacts(contacts, seeds=seeds)
        self._aik: dict[tuple[int, ...], object] = {}
        self._feasible: set[tuple[int, ...]] | None = None
        names = [f'assign {f}' for f in self.robot.finger_names[: self.n - 1]] + list(self.robot.hierarchy)
        self.stats = TreeStats(names, [0] * len(names))
        self.root = Node(0, None, None, (), (), kind='root')

    # ------------------------------------------------------------------ structure
    @property
    def depth(self) -> int:
        """Levels below the root: n - 1 assignment levels plus m joint levels."""
        return self.n - 1 + self.m

    def level_joint(self, level: int) -> str | None:
        """The joint of a joint level, None for the root and assignment levels."""
        k = level - self.n
        return self.robot.hierarchy[k] if 0 <= k < self.m else None

    def is_leaf(self, node: Node) -> bool:
        """True at the last joint level."""
        return node.level == self.depth

    def _ensure_assignments(self):
        if self._feasible is None:
            t0 = time.perf_counter()
            perms = all_assignments(self.n)
            aiks = self.ctx.assignments(perms)
            self._aik = dict(zip(perms, aiks))
            self._feasible = {p for p, a in self._aik.items() if a.feasible()}
            self.stats.feasible_assignments = len(self._feasible)
            self.stats.seconds += time.perf_counter() - t0
        return self._feasible

    @property
    def feasible_assignments(self) -> list[tuple[int, ...]]:
        """Assignments with at least one solution, in the tree's order."""
        feas = self._ensure_assignments()
        return [p for p in all_assignments(self.n) if p in feas]

    def assignment_ik(self, assignment: tuple[int, ...]):
        """The partial IK of a full assignment."""
        self._ensure_assignments()
        return self._aik[tuple(assignment)]

    def children(self, node: Node) -> list[Node]:
        """The node's children, generated on first request (counted in :attr:`stats`)."""
        if node.children_ is not None:
            return node.children_
        if self.is_leaf(node):
            node.children_ = []
            return node.children_
        t0 = time.perf_counter()
        level = node.level + 1
        out: list[Node] = []
        if level <= self.n - 1:  # an assignment level: finger `level` takes a free contact
            feas = self._ensure_assignments()
            taken = node.assignment
            for c in range(self.n):
                if c in taken:
                    continue
                partial = taken + (c,)
                if any(p[: len(partial)] == partial for p in feas):
                    full = partial if level < self.n - 1 else partial + tuple(
                        x for x in range(self.n) if x not in partial)
                    out.append(Node(level, c, node, full, (), kind='assign'))
        else:  # a joint level
            assignment = node.assignment
            aik = self.assignment_ik(assignment)
            calls0 = aik.calls
            dom = aik.domain(node.prefix)
            node.children_domain = dom.kind
            self.stats.ik_calls += aik.calls - calls0
            values = dom.discretize(self.resolution)
            for v in values:
                out.append(Node(level, float(v), node, assignment, node.prefix + (float(v),), kind='joint'))
        self.stats.nodes_per_level[level - 1] += len(out)
        self.stats.ik_evaluations = self.ctx.evaluations
        self.stats.seconds += time.perf_counter() - t0
        node.children_ = out
        return out

    def solution(self, leaf: Node) -> np.ndarray:
        """Joint vector (``robot.joint_names`` order) of a leaf."""
        if not self.is_leaf(leaf):
            raise InvalidParameterError(f'node at level {leaf.level} is not a leaf (depth {self.depth})')
        return self.assignment_ik(leaf.assignment).solution(leaf.prefix)

    def leaves(self, node: Node | None = None):
        """Iterate over every leaf below ``node`` (expanding as needed)."""
        stack = [node or self.root]
        while stack:
            cur = stack.pop()
            if self.is_leaf(cur):
                yield cur
                continue
            stack.extend(reversed(self.children(cur)))

    def build_full(self) -> TreeStats:
        """Expand the whole tree; returns the statistics (leaves = IK solutions at resolution R)."""
        for _ in self.leaves():
            pass
        return self.stats
