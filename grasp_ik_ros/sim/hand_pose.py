"""The hand of a spatial robot as the 3-D demonstrator sees it: palm frame, grasp axes, pose IK of the arm.

Everything is read from the robot (a :class:`~grasp_ik_ros.robots.urdf.robot.UrdfRobot`):

* the **palm frame** is the frame of the last joint that moves every finger (the Panda's
  ``panda_joint7``, the UR5's ``wrist_3_joint``); the **arm** are the joints that move every finger
  (:func:`~grasp_ik_ros.robots.urdf.placement.arm_joints`), the **hand** the others;
* the **thumb** is the finger named ``thumb``, else the one built unlike the others (the first
  finger of a gripper: the Panda's ``left``; see :meth:`HandModel._thumb`); the hand's **closing axis** in the palm
  frame points from the thumb's tip to the centroid of the other tips, its **approach axis** from
  the palm origin to the tips' centroid (made perpendicular to the closing axis), at a preshape;
* the **redundancy joint** of an arm with more than 6 joints is its third arm joint (the Panda's
  ``panda_joint3``, the upper arm's turn: it swings the elbow about the shoulder-wrist line).

:meth:`HandModel.solve_pose` is the demonstrator's own arm IK: damped least squares on the palm
frame's position and rotation matrix (a residual that vanishes only at the target: the usual
cross-product orientation error also vanishes half a turn away), the arm joints only
(finite-difference Jacobian, batched), with a null-space pull towards a seed (the style's posture),
inside the limits; the best configuration measured is returned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.urdf.placement import arm_joints


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


@dataclass
class PoseSolution:
    """An arm IK answer: the joint vector, and its position (m) and orientation (rad) errors."""

    q: np.ndarray
    position_error: float
    angle_error: float

    @property
    def ok(self) -> bool:
        """Within 1 mm and 0.01 rad of the target pose."""
        return self.position_error < 1e-3 and self.angle_error < 1e-2


class HandModel:
    """The palm, the arm and hand joints, and the thumb of a spatial robot (see the module docstring)."""

    def __init__(self, robot):
        """Read the robot."""
        self.robot = robot
        km = robot.kinematics
        self.arm = arm_joints(km)
        self.hand = ~self.arm
        shared = np.nonzero(np.all(km.ancestors, axis=0))[0]
        if not len(shared) or not self.arm.any():
            raise RobotDescriptionError(
                f'the simulated demonstrator places a hand with an arm: {robot.name} has no joint that moves every '
                "finger (a hand on a fixed base); record its examples by teaching (the node's ~/record_example) "
                'or from a bag of your demonstrations')
        self.palm_frame = int(shared[-1])
        arm_index = np.nonzero(self.arm)[0]
        #: Index of the redundancy joint (None for an arm of 6 joints or fewer).
        self.redundancy = int(arm_index[2]) if len(arm_index) > 6 else None
        self.thumb = self._thumb()

    def _thumb(self) -> int:
        """The finger named ``thumb``; else the one whose joint axes agree least with the others' (0 for a gripper).

        The other fingers of a hand are copies of one design (their axes parallel at home); the
        thumb is built differently.
        """
        r = self.robot
        names = [f.name.lower() for f in r.fingers]
        if 'thumb' in names:
            return names.index('thumb')
        n = r.n_fingers
        if n <= 2:
            return 0
        km = r.kinematics
        rot, _pos = km.frames(r.home_vector[None])
        axes = km.axes(rot)[0]
        shared = np.all(km.ancestors, axis=0)
        own = [axes[km.ancestors[k] & ~shared] for k in range(n)]

        def agreement(i: int, j: int) -> float:
            m = min(len(own[i]), len(own[j]))
            return float(np.mean(np.abs(np.sum(own[i][:m] * own[j][:m], axis=1)))) if m else 0.0

        scores = [np.mean([agreement(k, j) for j in range(n) if j != k]) for k in range(n)]
        return int(np.argmin(scores))

    @property
    def others(self) -> list[int]:
        """The fingers other than the thumb, in finger order."""
        return [k for k in range(self.robot.n_fingers) if k != self.thumb]

    def palm_pose(self, q) -> np.ndarray:
        """(4, 4) the palm frame in the base frame at joint vector q."""
        return self.robot.kinematics.poses(np.asarray(q, dtype=float)[None])[0, self.palm_frame]

    def grasp_axes(self, q) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(closing axis, approach axis, row axis, tips) in the palm frame at q.

        The row axis (approach x closing) is where the non-thumb fingers line up; tips (n, 3) are
        the fingertips in the palm frame.
        """
        pose = self.palm_pose(q)
        tips_base = self.robot.fingertips(np.asarray(q, dtype=float)).points
        tips = (tips_base - pose[:3, 3]) @ pose[:3, :3]
        closing = _unit(tips[self.others].mean(axis=0) - tips[self.thumb])
        approach = tips.mean(axis=0)
        approach = _unit(approach - np.dot(approach, closing) * closing)
        return closing, approach, np.cross(approach, closing), tips

    def solve_pose(self, target: np.ndarray, seed: np.ndarray, iterations: int = 120,
                   nullspace_gain: float = 0.1, rest: np.ndarray | None = None) -> PoseSolution:
        """Arm joints putting the palm frame at ``target`` (4x4), from ``seed`` (the hand joints kept).

        Damped least squares with a finite-difference Jacobian; the null-space step pulls towards
        ``rest``'s arm joints (default ``seed``'s: a redundant arm keeps the seed's elbow swing).
        """
        r = self.robot
        km = r.kinematics
        arm = np.nonzero(self.arm)[0]
        q = np.clip(np.array(seed, dtype=float), r.lower, r.upper)
        rest = (q if rest is None else np.asarray(rest, dtype=float))[arm].copy()
        lo, hi = r.lower[arm], r.upper[arm]
        h = 1e-6
        best = (np.inf, q.copy(), np.inf, np.inf)
        for _ in range(iterations):
            batch = np.tile(q, (len(arm) + 1, 1))
            batch[np.arange(1, len(arm) + 1), arm] += h
            poses = km.poses(batch)[:, self.palm_frame]
            # position and rotation-matrix differences: zero only at the target (a cross-product error
            # vector also vanishes half a turn away)
            e = np.concatenate([poses[:, :3, 3] - target[:3, 3],
                                0.1 * (poses[:, :3, :3] - target[None, :3, :3]).reshape(len(batch), 9)], axis=1)
            err_p = float(np.linalg.norm(e[0, :3]))
            cos = 0.5 * (float(np.trace(poses[0, :3, :3].T @ target[:3, :3])) - 1.0)
            err_a = float(np.arccos(np.clip(cos, -1.0, 1.0)))
            if err_p + 0.1 * err_a < best[0]:  # the best vector measured (a last step is never returned unmeasured)
                best = (err_p + 0.1 * err_a, q.copy(), err_p, err_a)
            if err_p < 1e-9 and float(np.linalg.norm(e[0, 3:])) < 1e-10:
                break
            jac = ((e[1:] - e[0]) / h).T  # (12, a)
            lam = 1e-4 + 0.5 * (err_p ** 2 + 0.01 * err_a ** 2)
            inv = np.linalg.solve(jac.T @ jac + lam * np.eye(len(arm)), jac.T)  # (a, 12)
            step = inv @ e[0]
            null = (np.eye(len(arm)) - inv @ jac) @ (nullspace_gain * (rest - q[arm]))
            q[arm] = np.clip(q[arm] - step + null, lo, hi)
        return PoseSolution(best[1], best[2], best[3])
