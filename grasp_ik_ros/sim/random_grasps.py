"""Random reachable grasps of any robot: contacts made by forward kinematics of random configurations.

The one generator the synthetic examples, the tests and the benchmarks share. A grasp is a
random configuration inside the joint limits (kept a margin away from them), its fingertips as
the contacts and the opposite of the pressing directions as the outward normals, so the
friction cones hold by construction.
"""

from __future__ import annotations

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.errors import InvalidParameterError


def random_configuration(robot: Robot, rng: np.random.Generator, margin: float = 0.08,
                         fixed: dict[str, float] | None = None) -> np.ndarray:
    """A configuration drawn uniformly inside the limits shrunk by ``margin`` of each joint's range.

    Args:
        robot: the robot.
        rng: the random generator.
        margin: fraction of each joint's range kept free at both ends, in [0, 0.5).
        fixed: joint values to impose (name to value).
    """
    if not 0.0 <= margin < 0.5:
        raise InvalidParameterError(f'margin must be in [0, 0.5), got {margin!r}')
    span = robot.upper - robot.lower
    q = rng.uniform(robot.lower + margin * span, robot.upper - margin * span)
    for name, value in (fixed or {}).items():
        q[robot.index(name)] = float(value)
    return q


def random_grasp(robot: Robot, rng: np.random.Generator, min_gap: float = 0.01, margin: float = 0.08,
                 fixed: dict[str, float] | None = None, attempts: int = 10_000) -> tuple[np.ndarray, ContactSet]:
    """A random configuration whose fingertips are at least ``min_gap`` apart, and its contact set.

    Args:
        robot: the robot.
        rng: the random generator.
        min_gap: smallest distance between two fingertips (m).
        margin: see :func:`random_configuration`.
        fixed: joint values to impose (name to value).
        attempts: configurations tried before giving up.

    Returns:
        ``(q, contacts)``, the contacts in finger order (contact i held by finger i) with the
        centre of mass at their mean.

    Raises:
        InvalidParameterError: when no configuration within ``attempts`` has its fingertips apart.
    """
    n = robot.n_fingers
    for _ in range(attempts):
        q = random_configuration(robot, rng, margin, fixed)
        tips = robot.fingertips(q)
        gaps = np.linalg.norm(tips.points[:, None] - tips.points[None], axis=2) + np.eye(n)
        if gaps.min() >= min_gap:
            points = tips.points
            contacts = ContactSet.create(points, -tips.pressing, com=points.mean(axis=0), frame_id=robot.base_frame,
                                         spatial=robot.spatial)
            return q, contacts
    raise InvalidParameterError(f'no configuration of {robot.name} in {attempts} draws has its fingertips '
                                f'{min_gap:g} m apart')
