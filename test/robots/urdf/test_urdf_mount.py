"""Mounting a hand on an arm: one URDF whose kinematics are the arm's flange times the hand's."""

import numpy as np
import pytest
from urdf_helpers import joint, link, urdf

from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.urdf.description import parse_urdf, rpy_matrix
from grasp_ik_ros.robots.urdf.examples import example_urdf, ur5_allegro_urdf
from grasp_ik_ros.robots.urdf.kinematics import ContactPoint, KinematicModel
from grasp_ik_ros.robots.urdf.mount import mount_hand

ARM = urdf('\n'.join([link('base'), link('upper'), link('flange'), '<material name="grey"><color rgba="0.5 0.5 0.5 1"/>'
                      '</material>', joint('shoulder', 'revolute', 'base', 'upper', xyz='0 0 0.3'),
                      joint('wrist', 'revolute', 'upper', 'flange', xyz='0.4 0 0', axis='0 1 0')]), 'arm')
HAND = urdf('\n'.join([link('palm'), link('finger'), '<material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>',
                       joint('knuckle', 'prismatic', 'palm', 'finger', xyz='0 0.02 0.05', axis='0 1 0',
                             limit=(0, 0.04))]), 'hand')


def test_the_mounted_hand_moves_with_the_flange():
    xyz, rpy = (0.01, 0.0, 0.02), (0.0, 0.3, 1.0)
    robot = parse_urdf(mount_hand(ARM, HAND, 'flange', xyz, rpy))
    assert robot.name == 'arm_hand'
    model = KinematicModel(robot, 'base', [ContactPoint('finger', (0.0, 0.0, 0.01))])
    arm = KinematicModel(parse_urdf(ARM), 'base', [ContactPoint('flange')])
    assert model.joint_names == ('shoulder', 'wrist', 'knuckle')
    rng = np.random.default_rng(0)
    q = model.lower + rng.random((50, 3)) * (model.upper - model.lower)
    rot, pos = arm.frames(q[:, :2])
    flange_rot, flange_pos = rot[:, 1], pos[:, 1]  # the wrist frame is the flange (no offset after it)
    mount = rpy_matrix(*rpy)
    in_palm = np.stack([np.zeros(50), 0.02 + q[:, 2], np.full(50, 0.06)], axis=1)
    expected = flange_pos + (flange_rot @ (mount @ in_palm[..., None] + np.array(xyz)[:, None]))[..., 0]
    np.testing.assert_allclose(model.points(q)[:, 0], expected, atol=1e-12)


def test_equal_materials_are_kept_once_and_names_are_not_changed():
    text = mount_hand(ARM, HAND, 'flange')
    assert text.count('<material name="grey">') == 1
    names = {j.name for j in parse_urdf(text).joints}
    assert names == {'shoulder', 'wrist', 'knuckle', 'flange_to_palm'}


def test_collisions_and_a_missing_flange_are_refused():
    with pytest.raises(RobotDescriptionError, match="flange 'tool0' is not a <link> of the arm"):
        mount_hand(ARM, HAND, 'tool0')
    with pytest.raises(RobotDescriptionError, match="both have <link> named 'base'"):
        mount_hand(ARM, HAND.replace('"palm"', '"base"'), 'flange')
    with pytest.raises(RobotDescriptionError, match="both have <joint> named 'wrist'"):
        mount_hand(ARM, HAND.replace('"knuckle"', '"wrist"'), 'flange')
    with pytest.raises(RobotDescriptionError, match='define <material name="grey"> differently'):
        mount_hand(ARM, HAND.replace('0.5 0.5 0.5 1', '1 0 0 1'), 'flange')
    with pytest.raises(RobotDescriptionError, match='not valid XML'):
        mount_hand(ARM, '<robot><link name="x"></robot>', 'flange')


def test_the_allegro_on_the_ur5_has_22_joints_and_its_palm_at_tool0():
    text = ur5_allegro_urdf()
    robot = parse_urdf(text)
    assert robot.joint_by_name['tool0_to_palm_link'].parent == 'tool0'
    tips = ['link_3.0_tip', 'link_7.0_tip', 'link_11.0_tip', 'link_15.0_tip']
    model = KinematicModel(robot, 'world', [ContactPoint(t) for t in tips])
    assert len(model.joints) == 22
    assert sum(1 for j in robot.joints if j.type.moving) == 22
    assert example_urdf('ur_description/urdf/ur5_joint_limited_robot.urdf').is_file()
