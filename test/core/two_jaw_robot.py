"""A second robot, defined only in the tests: a planar 3R arm with a two-jaw parallel gripper.

It proves that the core (tree, search, solver, database) needs nothing but the robot interface:
its partial IK is brute force (the redundancy, jaw 1's stroke, sampled densely; every sample
solved in closed form), about a hundred lines, nothing shared with the SCARA's.

The gripper frame sits at the end of the arm (links 0.30 and 0.25 m, then the wrist) and is
turned by ``phi = shoulder + elbow + wrist``. Jaw i's contact point is ``(reach, +s_1)`` and
``(reach, -s_2)`` in that frame; jaw 1 presses along -y, jaw 2 along +y.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from grasp_ik_ros.core.domain import JointDomain
from grasp_ik_ros.core.robot import FingerSpec, Fingertips, JointKind, JointSpec, Robot

L1, L2, REACH, STROKE = 0.30, 0.25, 0.08, 0.06
SAMPLES = 161


def _rot(phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


@dataclass(frozen=True)
class TwoJawRobot(Robot):
    name: str = 'two_jaw_arm'
    joints: tuple = (JointSpec('shoulder', JointKind.REVOLUTE, -2.8, 2.8),
                     JointSpec('elbow', JointKind.REVOLUTE, -2.6, 2.6),
                     JointSpec('wrist', JointKind.REVOLUTE, -3.1, 3.1),
                     JointSpec('jaw_1', JointKind.PRISMATIC, 0.0, STROKE),
                     JointSpec('jaw_2', JointKind.PRISMATIC, 0.0, STROKE))
    fingers: tuple = (FingerSpec('jaw_left', 'jaw_1_tip'), FingerSpec('jaw_right', 'jaw_2_tip'))
    hierarchy: tuple = ('jaw_1', 'elbow', 'wrist', 'shoulder', 'jaw_2')
    base_frame: str = 'base_link'
    source: str = 'test/core/two_jaw_robot.py'
    postures = ('elbow_left', 'elbow_right')
    _iks: dict = field(default_factory=dict, compare=False, repr=False)

    def fingertips(self, q) -> Fingertips:
        q = np.asarray(q, dtype=float)
        phi = q[..., 0] + q[..., 1] + q[..., 2]
        wrist = np.stack([L1 * np.cos(q[..., 0]) + L2 * np.cos(q[..., 0] + q[..., 1]),
                          L1 * np.sin(q[..., 0]) + L2 * np.sin(q[..., 0] + q[..., 1])], -1)
        local = np.stack([np.stack([np.full_like(phi, REACH), q[..., 3]], -1),
                          np.stack([np.full_like(phi, REACH), -q[..., 4]], -1)], -2)
        rot = _rot(phi)
        points = wrist[..., None, :] + np.einsum('...ij,...nj->...ni', rot, local)
        pressing = np.einsum('...ij,nj->...ni', rot, np.array([[0.0, -1.0], [0.0, 1.0]]))
        return Fingertips(points, pressing)

    def partial_ik(self, friction: float):
        return self._iks.setdefault(float(friction), BruteForceIK(self, float(friction)))

    def posture(self, q) -> str:
        return self.postures[0] if float(np.asarray(q)[1]) >= 0 else self.postures[1]

    def with_hierarchy(self, hierarchy):
        return TwoJawRobot(hierarchy=tuple(hierarchy))


@dataclass
class BruteForceIK:
    robot: TwoJawRobot
    friction: float

    def for_contacts(self, contacts, seeds=None):
        return BruteForceContacts(self, contacts)


class BruteForceContacts:
    def __init__(self, ik: BruteForceIK, contacts):
        self.ik, self.contacts, self.evaluations = ik, contacts, 0

    def assignments(self, assignments):
        return [BruteForceAssignment(self, tuple(a)) for a in assignments]

    def infeasible_reason(self) -> str:
        return 'no jaw assignment reaches the contacts within the limits and friction cones'


class BruteForceAssignment:
    """Every solution of one assignment: jaw 1's stroke sampled, the rest in closed form."""

    def __init__(self, ctx: BruteForceContacts, assignment):
        self.assignment, self.calls = assignment, 0
        self.robot = robot = ctx.ik.robot
        contacts = ctx.contacts
        c1, c2 = contacts.points[assignment[0]], contacts.points[assignment[1]]
        gap = c2 - c1
        phi = math.atan2(gap[0], -gap[1])  # the gripper's -y axis along c1 -> c2
        width = float(np.linalg.norm(gap))
        s1 = np.linspace(max(0.0, width - STROKE), min(STROKE, width), SAMPLES) if width <= 2 * STROKE else []
        rows = []
        for s in s1:
            wrist = c1 - _rot(phi) @ np.array([REACH, s])
            r2 = float(wrist @ wrist)
            ce = (r2 - L1 * L1 - L2 * L2) / (2 * L1 * L2)
            if abs(ce) > 1:
                continue
            for elbow in (math.acos(ce), -math.acos(ce)):
                shoulder = math.atan2(wrist[1], wrist[0]) - math.atan2(L2 * math.sin(elbow), L1 + L2 * math.cos(elbow))
                shoulder = (shoulder + math.pi) % (2 * math.pi) - math.pi
                wr = (phi - shoulder - elbow + math.pi) % (2 * math.pi) - math.pi
                q = np.array([shoulder, elbow, wr, s, width - s])
                if not robot.violations(q, contacts, assignment, ctx.ik.friction, tol=1e-9):
                    rows.append(q)
        ctx.evaluations += 2 * len(s1)
        self.solutions = np.array(rows).reshape(-1, 5)
        self.order = [robot.index(j) for j in robot.hierarchy]

    def feasible(self) -> bool:
        return len(self.solutions) > 0

    def _matching(self, prefix):
        keep = np.ones(len(self.solutions), dtype=bool)
        for j, v in zip(self.order, prefix):
            keep &= np.abs(self.solutions[:, j] - v) <= 1e-12
        return self.solutions[keep]

    def domain(self, prefix=()):
        self.calls += 1
        j = self.order[len(prefix)]
        values = np.unique(self._matching(tuple(prefix))[:, j])
        return JointDomain(self.robot.hierarchy[len(prefix)], values, np.zeros((0, 2)))

    def solution(self, prefix):
        return self._matching(tuple(prefix))[0].copy()
