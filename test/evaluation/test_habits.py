"""The demonstrator's assignment consistency seen from the robot (evaluation.habits) against the contact-order one."""

import math

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.evaluation.habits import finger_sides, side_consistency
from grasp_ik_ros.sim.demonstrator3d import self_consistency


def grasp(azimuth, thumb_left=True, cls='box'):
    """A two-finger grasp across an object at ``azimuth`` about the base; finger 0 left of it (seen from the robot).

    The contacts are sorted by azimuth about the object's centre, as the 3-D demonstrator stores them.
    """
    centre = np.array([0.5 * math.cos(azimuth), 0.5 * math.sin(azimuth), 0.2])
    left = np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])
    tips = np.array([centre + 0.03 * left, centre - 0.03 * left]) if thumb_left else \
        np.array([centre - 0.03 * left, centre + 0.03 * left])
    order = np.argsort(np.arctan2(tips[:, 1] - centre[1], tips[:, 0] - centre[0]), kind='stable')
    inv = np.argsort(order)
    cs = ContactSet.create(tips[order], -(tips[order] - centre) / 0.03, spatial=True)
    return Example(cs, tuple(int(inv[i]) for i in range(2)), {'j': 0.0}, ExampleSource(f'{cls}:{azimuth}', '', cls))


def test_the_side_habit_is_consistent_wherever_the_objects_lie():
    examples = [grasp(a) for a in np.linspace(-2.5, 2.5, 8)]
    assert self_consistency(examples)['assignment'] < 1.0  # the contact order turns with the object's azimuth
    assert side_consistency(examples) == {'classes': {'box': 1.0}, 'assignment': 1.0, 'assignment_mean': 1.0,
                                          'assignment_sign': 1.0, 'assignment_axis': 1.0}
    np.testing.assert_allclose(finger_sides(examples[0]), [[0, 1, 0], [0, -1, 0]], atol=1e-12)


def test_a_demonstrator_that_changes_sides_is_measured_so():
    examples = [grasp(a, thumb_left=k % 4 != 0) for k, a in enumerate(np.linspace(-2.5, 2.5, 8))]
    result = side_consistency(examples)
    assert result['assignment'] == result['assignment_mean'] == result['assignment_sign'] == \
        result['assignment_axis'] == 6 / 8  # the two
    # on the other side, mispredicted by either rule
    # classes are judged apart; a class of one example predicts nothing and is left out
    mixed = [grasp(a, cls='box') for a in (0.1, 0.5, 0.9)] + [grasp(a, False, 'sphere') for a in (0.2, 0.6)] + \
        [grasp(0.3, cls='prism')]
    assert side_consistency(mixed) == {'classes': {'box': 1.0, 'sphere': 1.0}, 'assignment': 1.0,
                                       'assignment_mean': 1.0, 'assignment_sign': 1.0, 'assignment_axis': 1.0}
