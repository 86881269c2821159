"""refine_leaves with the contacts' friction cones: the pads stay in them (they left them without)."""

import numpy as np

from grasp_ik_ros.core.refine import friction_cones, refine_leaves
from grasp_ik_ros.robots.urdf.examples import example_robot


def _leaves(robot, count: int, seed: int):
    """Leaves on contacts their own fingertips make, pads at their cones' axes, and references far from them."""
    rng = np.random.default_rng(seed)
    span = robot.upper - robot.lower
    q0 = robot.lower + span * (0.25 + 0.5 * rng.random((count, len(span))))
    refs = robot.lower + span * rng.random((count, len(span)))
    tips = robot.fingertips(q0)
    return q0, refs, tips.points, tips.pressing


def test_refined_leaves_keep_their_pads_in_the_friction_cones():
    robot = example_robot('ur5_allegro')
    q0, refs, points, pressing = _leaves(robot, 12, seed=3)
    weights = np.linspace(1.0, 0.1, len(robot.joints))
    mu = 0.5
    cos_mu = 1.0 / np.sqrt(1.0 + mu * mu)

    def alignment(q, rows):
        return np.sum(robot.fingertips(q[rows]).pressing * pressing[rows], axis=-1)  # (K, n) cosines to the axes

    def joint_term(q, rows):
        return np.abs(q[rows] - refs[rows]) @ weights

    free, free_err = refine_leaves(robot, q0, refs, points, weights, iterations=12, with_error=True)
    # the inward normals: each pad presses along its cone's axis at the start
    held, held_err = refine_leaves(robot, q0, refs, points, weights, iterations=12, with_error=True,
                                   cones=(pressing, cos_mu))
    on = (free_err <= 1e-9) & (held_err <= 1e-9)  # (leaves put back onto their contacts)
    assert on.sum() >= 6
    assert np.any(alignment(free, on) < cos_mu - 1e-3)  # without the cones the joint term pulls pads out
    assert np.all(alignment(held, on) >= cos_mu - 1e-6 * cos_mu)
    assert np.all(joint_term(held, on) < joint_term(q0, on))  # and they still moved down the joint term


def test_friction_cones_are_the_assigned_contacts_inward_normals():
    normals = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    inward, cos_mu = friction_cones(normals, [(2, 0, 1), (0, 1, 2)], 0.75)
    np.testing.assert_array_equal(inward[0], -normals[[2, 0, 1]])
    np.testing.assert_array_equal(inward[1], -normals)
    assert abs(cos_mu - 0.8) <= 1e-12
