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
        ik_evaluations: evaluations (batched) made by the partial IK.
        feasible_assignments: assignments found to have a solution (among those checked).
        assignments_checked: assignments whose feasibility was decided (all n! unless a search pruned).
        seconds: wall time spent expanding nodes.
    """

    level_names: list[str]
    nodes_per_level: list[int]
    ik_calls: int = 0
    ik_evaluations: int = 0
    feasible_assignments: int = 0
    assignments_checked: int = 0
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
            'assignments_checked': int(self.assignments_checked),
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
        self._checked: dict[tuple[int, ...], bool] = {}
        self._assign_nodes: dict[tuple[int, ...], Node] = {}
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

    def _check(self, assignments: list[tuple[int, ...]]) -> None:
        """Decide the feasibility of the given assignments not decided yet.

        Their partial IKs are made in one call (a robot may batch its first scans there, as a
        closed form can); each feasibility is then asked of its own partial IK, so a
        robot that decides lazily (a numeric IK) works only for the assignments asked about.
        """
        todo = [a for a in assignments if a not in self._checked]
        if not todo:
            return
        t0 = time.perf_counter()
        self.prepare(todo)
        for a in todo:
            self._checked[a] = bool(self._aik[a].feasible())
        self.stats.feasible_assignments = sum(self._checked.values())
        self.stats.assignments_checked = len(self._checked)
        self.stats.ik_evaluations = self.ctx.evaluations
        self.stats.seconds += time.perf_counter() - t0

    def prepare(self, assignments: list[tuple[int, ...]] | None = None) -> None:
        """Make the partial IKs of these assignments (default: all n!) in one call, deciding nothing yet."""
        todo = [a for a in (assignments or all_assignments(self.n)) if a not in self._aik]
        if todo:
            t0 = time.perf_counter()
            self._aik.update(zip(todo, self.ctx.assignments(todo)))
            self.stats.seconds += time.perf_counter() - t0

    def _ensure_assignments(self) -> set[tuple[int, ...]]:
        self._check(all_assignments(self.n))
        return {a for a, ok in self._checked.items() if ok}

    @property
    def feasible_assignments(self) -> list[tuple[int, ...]]:
        """Assignments with at least one solution, in the tree's order (decides every assignment)."""
        feas = self._ensure_assignments()
        return [p for p in all_assignments(self.n) if p in feas]

    def assignment_feasible(self, assignment: tuple[int, ...]) -> bool:
        """Whether one assignment has a solution, deciding only that one (for searches that prune)."""
        assignment = tuple(int(c) for c in assignment)
        self._check([assignment])
        return self._checked[assignment]

    def assignment_leaf(self, assignment: tuple[int, ...]) -> Node | None:
        """The node at the last assignment level for a full assignment, or None when it is infeasible.

        Only this assignment's feasibility is decided; the nodes on its path are made (and
        counted) once and shared with :meth:`children`.
        """
        assignment = tuple(int(c) for c in assignment)
        if not self.assignment_feasible(assignment):
            return None
        node = self.root
        for level in range(1, self.n):
            node = self._assign_node(node, level, assignment[level - 1])
        return node

    def _assign_node(self, parent: Node, level: int, contact: int) -> Node:
        partial = parent.assignment + (contact,)
        node = self._assign_nodes.get(partial)
        if node is None:
            full = partial if level < self.n - 1 else partial + tuple(x for x in range(self.n) if x not in partial)
            node = self._assign_nodes[partial] = Node(level, contact, parent, full, (), kind='assign')
            self.stats.nodes_per_level[level - 1] += 1
        return node

    def assignment_ik(self, assignment: tuple[int, ...]):
        """The partial IK of a full assignment."""
        assignment = tuple(assignment)
        self.prepare([assignment])
        return self._aik[assignment]

    def children(self, node: Node) -> list[Node]:
        """The node's children, generated on first request (counted in :attr:`stats`)."""
        if node.children_ is not None:
            return node.children_
        if self.is_leaf(node):
            node.children_ = []
            return node.children_
        level = node.level + 1
        if level <= self.n - 1:  # an assignment level: finger `level` takes a free contact
            feas = self._ensure_assignments()
            taken = node.assignment
            node.children_ = [self._assign_node(node, level, c) for c in range(self.n) if c not in taken
                              and any(p[: len(taken) + 1] == taken + (c,) for p in feas)]
            return node.children_
        t0 = time.perf_counter()  # a joint level: the partial IK's domain of the level's joint
        assignment = node.assignment
        aik = self.assignment_ik(assignment)
        calls0 = aik.calls
        dom = aik.domain(node.prefix)
        node.children_domain = dom.kind
        self.stats.ik_calls += aik.calls - calls0
        out = [Node(level, float(v), node, assignment, node.prefix + (float(v),), kind='joint')
               for v in dom.discretize(self.resolution)]
        self.stats.nodes_per_level[level - 1] += len(out)
        self.stats.ik_evaluations = self.ctx.evaluations
        self.stats.seconds += time.perf_counter() - t0
        node.children_ = out
        return out

    def count_batch_leaves(self, count: int) -> None:
        """Count ``count`` leaves that a partial IK gave in one batch below a node (:attr:`stats`).

        A search may ask the assignment's partial IK for every completion below the values of
        the first joint level at once (``first_level_leaves``) instead of expanding the levels between;
        those leaves are counted here, the levels between are not generated.
        """
        self.stats.nodes_per_level[-1] += int(count)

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
