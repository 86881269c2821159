"""Hand placement: starting configurations that carry the hand, as it is, to the contacts.

A numeric completion from a far start (the home posture with the hand somewhere else) often fails.
A better start for an assignment: keep the hand's joints as they are (home or a seed), find the
rigid motion that best carries its contact points onto the assigned contacts (Kabsch), and move
only the *arm* (the joints that move every contact) to realize it. From there the completion only
has to close the fingers. This module computes those arm targets; the partial IK solves them.
"""

from __future__ import annotations

import numpy as np

from grasp_ik_ros.robots.urdf.kinematics import KinematicModel


def arm_joints(model: KinematicModel) -> np.ndarray:
    """(m,) True for the actuated joints that move every contact point (the arm)."""
    shared = np.all(model.ancestors, axis=0)
    out = np.zeros(len(model.joints), dtype=bool)
    out[model.frame_leader[shared]] = True
    # a joint that also drives a hand joint through a mimic is not only an arm joint
    out[model.frame_leader[~shared]] = False
    return out


def best_fit(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The proper rigid motion (R, t) minimizing ``sum |R source_i + t - target_i|^2`` (Kabsch).

    Args:
        source: (B, n, 3) points.
        target: (B, n, 3) points.

    Returns:
        (R (B, 3, 3), t (B, 3)).
    """
    cs, ct = source.mean(axis=1, keepdims=True), target.mean(axis=1, keepdims=True)
    h = np.swapaxes(source - cs, 1, 2) @ (target - ct)
    u, _s, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)))
    fix = np.ones((len(source), 3))
    fix[:, 2] = np.where(d == 0, 1.0, d)
    rot = np.swapaxes(vt, 1, 2) @ (fix[:, :, None] * np.swapaxes(u, 1, 2))
    return rot, ct[:, 0] - (rot @ cs[:, 0, :, None])[..., 0]


def placed_points(model: KinematicModel, q: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Where the contact points of configurations ``q`` go when the hand is carried onto ``targets``.

    Args:
        model: the kinematics.
        q: (B, m) configurations (their hand joints are kept).
        targets: (B, n, 3) the contacts each row should reach.

    Returns:
        (B, n, 3) the contact points moved by the best-fitting rigid motion: reachable by moving the
        arm alone when the arm can put the hand there.
    """
    points = model.points(q)
    rot, trans = best_fit(points, targets)
    return (rot[:, None] @ points[..., None])[..., 0] + trans[:, None, :]
