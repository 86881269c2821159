"""The analytic Jacobian of the SCARA's fingertips (the paper's eq. 4)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from grasp_ik_ros.robots.scara.model import RobotModel


def _perp(v: np.ndarray) -> np.ndarray:
    """Rotate 2-vectors (last axis) by +90 degrees: the velocity of a point turning about z."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def fingertip_jacobian(robot: RobotModel, q) -> tuple[np.ndarray, np.ndarray]:
    """Fingertip positions and their Jacobian (eq. 4) for the planar arm-and-hand family.

    Column by column (``perp`` turns a vector by +90 degrees): shoulder ``perp(tip)``, elbow
    ``perp(tip - elbow point)``, wrist ``perp(tip - wrist point)``, abduction
    ``gain_i * perp(tip_i - pivot_i)`` (the finger turns about its pivot), slide j the closing
    direction of finger j for its own tip only.

    Args:
        robot: the robot model (joint positions from its :attr:`~RobotModel.layout`).
        q: ``(..., m)`` joint vectors.

    Returns:
        ``(tips (..., n, 2), J (..., 2n, m))``, rows ``(x_1, y_1, x_2, y_2, ...)``.
    """
    q = np.asarray(q, dtype=float)
    k = robot.fk(q)
    n = robot.n_fingers
    m = len(robot.joints)
    lead = q.shape[:-1]
    tips = k.tips
    shoulder, elbow, wrist = robot.layout.arm
    jac = np.zeros(lead + (n, 2, m))
    jac[..., shoulder] = _perp(tips)
    jac[..., elbow] = _perp(tips - k.elbow_point[..., None, :])
    jac[..., wrist] = _perp(tips - k.wrist_point[..., None, :])
    phi = k.palm[..., 2]
    c, s = np.cos(phi)[..., None], np.sin(phi)[..., None]
    piv = np.array([f.pivot for f in robot.fingers])  # (n, 2), palm frame
    pivot_w = np.stack([c * piv[:, 0] - s * piv[:, 1], s * piv[:, 0] + c * piv[:, 1]], axis=-1)
    pivot_w = pivot_w + k.palm[..., None, :2]
    gains = np.array([f.abduction_gain for f in robot.fingers])
    jac[..., robot.layout.abduction] = gains[:, None] * _perp(tips - pivot_w)
    for i, slide in enumerate(robot.layout.slides):
        jac[..., i, :, slide] = k.directions[..., i, :]
    return tips, jac.reshape(lead + (2 * n, m))
