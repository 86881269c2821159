"""The robot interface: everything the core (tree, search, solver, database, evaluation, node) needs.

A robot plugs in by subclassing :class:`Robot` and providing a :class:`PartialIK`. The core
calls nothing else of a robot, so this module is the whole contract:

* **Description** -- :attr:`Robot.joints` (actuated joints only, mimic joints resolved: the
  order of every joint vector ``q``), :attr:`Robot.fingers` (finger order: the order of every
  assignment), :attr:`Robot.hierarchy` (joints, most relevant first: the joint levels of the
  tree), :attr:`Robot.base_frame` (the frame contacts are given in), :attr:`Robot.postures`.
* **Forward kinematics** -- :meth:`Robot.fingertips`: contact points and pressing directions of
  every finger, batched over configurations.
* **Partial IK** -- :meth:`Robot.partial_ik` gives, for a friction coefficient, a
  :class:`PartialIK`; per contact set a :class:`ContactIK`; per finger assignment an
  :class:`AssignmentIK` whose :meth:`~AssignmentIK.domain` is one level of the tree.
* **Validity** -- :meth:`Robot.violations`: the independent check of a full answer (fingertips
  on their contacts, limits, friction cones, plus :meth:`Robot.extra_violations`).
* **Postures** -- :meth:`Robot.posture`: the discrete posture class of a configuration (for
  a planar arm: its two arm configurations), used for "distinct alternatives", the evaluation and the
  node's messages.
* **Drawing** -- :meth:`Robot.skeleton`: links as polylines (RViz markers, pictures).
* **Diagnosis** -- :meth:`ContactIK.infeasible_reason`: why no assignment is feasible.

Conventions: assignment ``a[i]`` = index of the contact finger i holds; contact normals point
out of the object; a finger holds contact c when its pressing direction d satisfies
``d . (-n_c) >= 1 / sqrt(1 + mu^2)`` (Coulomb friction cone).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from itertools import permutations
from typing import Protocol

import numpy as np

from grasp_ik_ros.core.config import DEFAULT_FRICTION
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.domain import JointDomain
from grasp_ik_ros.errors import RobotDescriptionError

#: Joint-limit slack (rad or m) of the validity check.
LIMIT_TOL = 1e-9


class JointKind(str, Enum):
    """Kinds of actuated joints (a ``str`` enum: ``JointKind.PRISMATIC == 'prismatic'``)."""

    REVOLUTE = 'revolute'
    CONTINUOUS = 'continuous'
    PRISMATIC = 'prismatic'


@dataclass(frozen=True)
class JointSpec:
    """An actuated joint.

    Attributes:
        name: URDF joint name.
        kind: revolute / continuous (rad) or prismatic (m).
        lower: lower limit.
        upper: upper limit.
    """

    name: str
    kind: JointKind
    lower: float
    upper: float

    @property
    def angular(self) -> bool:
        """True for revolute and continuous joints."""
        return self.kind is not JointKind.PRISMATIC


@dataclass(frozen=True)
class FingerSpec:
    """A finger as the core sees it.

    Attributes:
        name: finger name (the answers' finger order follows :attr:`Robot.fingers`).
        tip_link: the link that carries the contact point.
    """

    name: str
    tip_link: str


@dataclass(frozen=True)
class Fingertips:
    """Forward kinematics of the contact points (leading dimensions ``...`` of the configurations).

    Attributes:
        points: (..., n, d) contact points of the fingers, base frame (d = 2 planar, 3 spatial).
        pressing: (..., n, d) unit directions in which the fingers press, base frame; a zero row
            for a finger without a known pad (its friction cone is not checked).
    """

    points: np.ndarray
    pressing: np.ndarray


class AssignmentIK(Protocol):
    """The partial IK of one contact set and one finger assignment: the joint levels of the tree.

    Attributes:
        assignment: ``assignment[i]`` = contact held by finger i.
        calls: how many times :meth:`domain` was called (statistics).
    """

    assignment: tuple[int, ...]
    calls: int

    def feasible(self) -> bool:
        """True when the assignment has at least one solution."""

    def domain(self, prefix: Sequence[float] = ()) -> JointDomain:
        """Valid values of ``robot.hierarchy[len(prefix)]`` given the values of the prefix.

        Every returned value has a completion (the joints below can complete the grasp).
        """

    def solution(self, prefix: Sequence[float]) -> np.ndarray:
        """The joint vector (``robot.joint_names`` order) of a prefix fixing every joint."""


class ContactIK(Protocol):
    """The partial IK of one contact set, for all its assignments.

    Optional: ``prefetch(requests, resolution)``, requests ``[(assignment, prefix), ...]``: compute
    those domains together (and complete their range values at the resolution) before the tree
    asks for them one by one; the answers must be the same. The core looks it up with ``getattr``
    (:func:`grasp_ik_ros.core.lockstep.descend_together`); a numeric IK batches there.

    Attributes:
        evaluations: IK evaluations made so far (statistics; robots count what they compute).
    """

    evaluations: int

    def assignments(self, assignments: Sequence[tuple[int, ...]]) -> list[AssignmentIK]:
        """The partial IKs of several assignments (robots may batch their first scans)."""

    def infeasible_reason(self) -> str:
        """A sentence a person can act on, saying why no assignment is feasible."""


class PartialIK(Protocol):
    """A robot's partial IK at one friction coefficient (per-robot precomputation lives here).

    Attributes:
        robot: the robot.
        friction: Coulomb friction coefficient.
    """

    robot: Robot
    friction: float

    def for_contacts(self, contacts: ContactSet, seeds: np.ndarray | None = None) -> ContactIK:
        """Prepare the partial IK of one contact set (one contact per finger, base frame).

        Args:
            contacts: the contact set.
            seeds: (k, m) joint vectors (``robot.joint_names`` order) a numeric IK may start its
                completions from: the examples the search imitates, or the home posture. A
                closed-form IK ignores them.
        """


class Robot(ABC):
    """Base class of every robot (see the module docstring for the contract).

    Subclasses provide the attributes :attr:`name`, :attr:`joints`, :attr:`fingers`,
    :attr:`hierarchy`, :attr:`base_frame`, :attr:`source` (dataclass fields or properties) and
    the abstract methods. The accessors below derive from them.
    """

    name: str
    joints: tuple[JointSpec, ...]
    fingers: tuple[FingerSpec, ...]
    hierarchy: tuple[str, ...]
    base_frame: str
    source: str
    #: The posture classes :meth:`posture` returns, in a fixed order.
    postures: tuple[str, ...] = ()
    #: True when contacts are 3-D (``ContactSet.create(..., spatial=True)``), False for planar robots.
    spatial: bool = False

    # ------------------------------------------------------------------ abstract
    @abstractmethod
    def fingertips(self, q) -> Fingertips:
        """Contact points and pressing directions for joint vectors ``q`` (..., m)."""

    @abstractmethod
    def partial_ik(self, friction: float) -> PartialIK:
        """The robot's partial IK at a friction coefficient (may be cached by the robot)."""

    @abstractmethod
    def posture(self, q) -> str:
        """The posture class (one of :attr:`postures`) of one joint vector."""

    def postures_of(self, qs) -> list[str]:
        """:meth:`posture` of each row of ``qs`` (N, m); robots may answer a batch at once (the same classes)."""
        return [self.posture(q) for q in qs]

    @abstractmethod
    def with_hierarchy(self, hierarchy: Sequence[str]) -> Robot:
        """The same robot with another joint hierarchy (relevance order)."""

    def fingertip_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Contact points and their Jacobian with respect to the joints (numeric iterations, baselines).

        The default differentiates :meth:`fingertips` by central differences; robots with an
        analytic Jacobian override it.

        Args:
            q: (..., m) joint vectors.

        Returns:
            ``(points (..., n, d), J (..., n d, m))``, rows ``(x_1, y_1[, z_1], x_2, ...)``.
        """
        q = np.asarray(q, dtype=float)
        flat = q.shape[:-1] + (-1,)
        return self.fingertips(q).points, central_differences(lambda x: self.fingertips(x).points.reshape(flat), q)

    def pressing_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Pressing directions and their Jacobian (a refinement that keeps the friction cones needs them).

        The default differentiates :meth:`fingertips` by central differences; robots with an
        analytic Jacobian override it.

        Args:
            q: (..., m) joint vectors.

        Returns:
            ``(pressing (..., n, d), J (..., n, d, m))``; zero rows for the fingers without a pad.
        """
        q = np.asarray(q, dtype=float)
        return self.fingertips(q).pressing, central_differences(lambda x: self.fingertips(x).pressing, q)

    def skeleton(self, q) -> list[tuple[str, np.ndarray]]:
        """The robot drawn as named polylines ``(name, (k, d) points)`` in the base frame (markers, plots).

        Names of fingers are their :attr:`FingerSpec.name`; other parts name themselves. None by default.
        """
        return []

    def home(self) -> np.ndarray:
        """(m,) the posture imitated when there are no examples (cold start); default: mid-range."""
        return 0.5 * (self.lower + self.upper)

    def extra_violations(self, q: np.ndarray, contacts: ContactSet, assignment: tuple[int, ...]) -> list[str]:
        """Robot-specific reasons why a grasp is invalid (e.g. collisions); none by default."""
        return []

    def check_report(self, q: np.ndarray, contacts: ContactSet, assignment: tuple[int, ...]) -> dict:
        """What the check of an answer found besides violations, merged into its ``stats``; none by default.

        URDF robots with collision geometry: the smallest clearance and its pair.
        """
        return {}

    # ------------------------------------------------------------------ derived accessors
    @property
    def joint_names(self) -> tuple[str, ...]:
        """Actuated joint names, the order of every joint vector."""
        return tuple(j.name for j in self.joints)

    @property
    def finger_names(self) -> tuple[str, ...]:
        """Finger names in finger order."""
        return tuple(f.name for f in self.fingers)

    @property
    def n_fingers(self) -> int:
        """Number of fingers (= contacts of a contact set)."""
        return len(self.fingers)

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits, joint_names order."""
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits, joint_names order."""
        return np.array([j.upper for j in self.joints])

    @property
    def angular(self) -> np.ndarray:
        """(m,) True for the revolute and continuous joints."""
        return np.array([j.angular for j in self.joints], dtype=bool)

    def index(self, joint: str) -> int:
        """Position of a joint in the joint vector."""
        for i, j in enumerate(self.joints):
            if j.name == joint:
                return i
        raise RobotDescriptionError(f'unknown joint {joint!r}; the robot has {list(self.joint_names)}')

    def vector(self, joints: dict) -> np.ndarray:
        """Joint vector from a name-to-value mapping (every actuated joint required)."""
        missing = [n for n in self.joint_names if n not in joints]
        if missing:
            raise RobotDescriptionError(f'joint values missing for {missing}')
        return np.array([float(joints[n]) for n in self.joint_names])

    def as_dict(self, q) -> dict[str, float]:
        """Name-to-value mapping of a joint vector."""
        return {n: float(v) for n, v in zip(self.joint_names, np.asarray(q, dtype=float))}

    def within_limits(self, q, tol: float = LIMIT_TOL) -> np.ndarray:
        """True where every joint of ``q`` (..., m) is within its limits (+- tol)."""
        q = np.asarray(q, dtype=float)
        return np.all((q >= self.lower - tol) & (q <= self.upper + tol), axis=-1)

    # ------------------------------------------------------------------ validity
    def violations(self, q, contacts: ContactSet, assignment, friction: float = DEFAULT_FRICTION,
                   tol: float = 1e-6) -> list[str]:
        """Independent check of a grasp by forward kinematics; an empty list means valid.

        Checks every fingertip within ``tol`` of its assigned contact, the joint limits
        (:data:`LIMIT_TOL`), the friction cones (of the fingers with a pressing direction: a zero
        row of ``fingertips().pressing`` means no pad, no cone), then :meth:`extra_violations`.
        """
        q = np.asarray(q, dtype=float)
        if q.shape != (len(self.joints),) or not np.all(np.isfinite(q)):
            return [f'joint vector must be {len(self.joints)} finite values, got {q.tolist()}']
        out: list[str] = []
        tips = self.fingertips(q)
        assignment = tuple(int(i) for i in assignment)
        # plain floats: a few fingers' numbers, where numpy's per-call cost would be most of the check's time
        tip_pts, pressing = tips.points.tolist(), tips.pressing.tolist()
        points, normals = contacts.points.tolist(), contacts.normals.tolist()
        for i, f in enumerate(self.fingers):
            err = math.dist(tip_pts[i], points[assignment[i]])
            if not err <= tol:
                out.append(f'{f.name} tip is {err:.3g} m from contact {assignment[i]}')
        for j, v in zip(self.joints, q.tolist()):
            if v < j.lower - LIMIT_TOL or v > j.upper + LIMIT_TOL:
                out.append(f'{j.name} = {v:.6g} outside [{j.lower:g}, {j.upper:g}]')
        cos_mu = 1.0 / math.sqrt(1.0 + friction * friction)
        for i, f in enumerate(self.fingers):
            press, normal = pressing[i], normals[assignment[i]]
            if math.hypot(*press) <= 1e-12:
                continue  # a zero row: no pad, no friction check
            dot = -sum(a * b for a, b in zip(press, normal))
            if dot < cos_mu - 1e-9:
                ang = math.degrees(math.acos(max(-1.0, min(1.0, dot))))
                out.append(f'{f.name} closes {ang:.1f} deg off the inward normal (cone half-angle '
                           f'{math.degrees(math.atan(friction)):.1f} deg)')
        out.extend(self.extra_violations(q, contacts, assignment))
        return out

    def joint_differences(self, a, b) -> np.ndarray:
        """``|a - b|`` per joint, angular joints measured on the circle when their range exceeds a turn."""
        d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
        wrap = self.angular & ((self.upper - self.lower) > 2.0 * math.pi)
        if np.any(wrap):
            d = np.where(wrap, (d + math.pi) % (2.0 * math.pi) - math.pi, d)
        return np.abs(d)


def all_assignments(n: int) -> list[tuple[int, ...]]:
    """All n! finger assignments in the tree's order (finger 1's contact varies slowest)."""
    return list(permutations(range(n)))


#: The step of :func:`central_differences` (rad or m).
DIFFERENCE_STEP = 1e-6


def central_differences(f, q: np.ndarray) -> np.ndarray:
    """``(..., *shape, m)``: the derivatives of ``f(q)`` ``(..., *shape)`` by each joint, by central differences."""
    m = q.shape[-1]
    cols = []
    for j in range(m):
        dq = np.zeros(m)
        dq[j] = DIFFERENCE_STEP
        cols.append((f(q + dq) - f(q - dq)) / (2.0 * DIFFERENCE_STEP))
    return np.stack(cols, axis=-1)
