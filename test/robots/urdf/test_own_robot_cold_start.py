"""A user's own robot whose joints a shipped bag also names: the Allegro hand alone is not the UR5 + Allegro.

The shipped UR5 + Allegro bag names every joint of an Allegro hand, but its contacts are in the arm's
``world`` frame: it is no example bag of the hand alone (base frame ``palm_link``), which starts cold
(the README's "Your robot": no examples, it imitates the home posture) instead of refusing the bag.
"""

from __future__ import annotations

import numpy as np
import pytest

from grasp_ik_ros.bags.solver import load_solver, shipped_bag_for
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.urdf.examples import example_robot_data_dir
from grasp_ik_ros.robots.urdf.robot import UrdfRobot

HAND = """base_frame: palm_link
fingers:
  - {name: index, tip_link: link_3.0_tip, contact_offset: [0.012, 0, 0], pad_normal: [1, 0, 0]}
  - {name: middle, tip_link: link_7.0_tip, contact_offset: [0.012, 0, 0], pad_normal: [1, 0, 0]}
  - {name: thumb, tip_link: link_15.0_tip, contact_offset: [0.012, 0, 0], pad_normal: [1, 0, 0]}
"""


def hand_alone(tmp_path) -> UrdfRobot:
    hand = tmp_path / 'allegro.yaml'
    hand.write_text(HAND)
    return UrdfRobot.from_files(example_robot_data_dir() / 'allegro_hand_description' / 'urdf' /
                                'allegro_right_hand.urdf', hand)


def test_a_hand_alone_starts_cold_and_solves(tmp_path):
    robot = hand_alone(tmp_path)
    assert set(robot.joint_names) <= set(UrdfRobot.from_files(*_ur5_allegro()).joint_names)  # the bag names them
    assert shipped_bag_for(robot) is None
    solver, report = load_solver(robot=robot)
    assert any('cold start' in note for note in report.notes)
    q = np.array(robot.home(), dtype=float)
    for name, value in (('joint_1.0', 0.7), ('joint_2.0', 0.7), ('joint_5.0', 0.7), ('joint_6.0', 0.7),
                        ('joint_12.0', 1.2), ('joint_13.0', 0.7), ('joint_14.0', 0.7)):
        q[robot.index(name)] = value
    tips = robot.fingertips(q)
    contacts = ContactSet.create(tips.points, -tips.pressing, frame_id='palm_link', spatial=True)
    res = solver.solve(contacts)
    assert res.success, res.reason
    assert not robot.violations(np.array(res.positions), contacts, res.assignment)
    assert 'like the home posture (cold start' in res.summary()


def _ur5_allegro():
    from grasp_ik_ros.robots.urdf.examples import example_files

    return example_files('ur5_allegro')


def test_the_simulated_demonstrator_says_it_needs_an_arm(tmp_path):
    """grasp-ik record of a hand on a fixed base: one line saying why and what to do (was an IndexError)."""
    from grasp_ik_ros.sim.demonstrator3d import Demonstrator3D

    with pytest.raises(RobotDescriptionError, match='no joint that moves every finger.*record its examples by'):
        Demonstrator3D(hand_alone(tmp_path), seed=0)
