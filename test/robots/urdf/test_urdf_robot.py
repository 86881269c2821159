"""UrdfRobot: the robot interface from a URDF and a hand description (joints, hierarchy, postures, checks)."""

import numpy as np
import pytest
from urdf_helpers import example_robot, in_limits, random_contact_sets

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.robots.urdf.examples import example_files
from grasp_ik_ros.robots.urdf.hand import hand_from_mapping, load_hand
from grasp_ik_ros.robots.urdf.robot import UrdfRobot, elbow_like_joints


def test_panda_joints_leave_out_the_mimic_finger_and_follow_the_default_hierarchy():
    r = example_robot('panda')
    assert r.spatial and r.n_fingers == 2 and r.finger_names == ('left', 'right')
    assert r.joint_names == tuple(f'panda_joint{i}' for i in range(1, 8)) + ('panda_finger_joint1',)
    # the joints nearest the contacts first: the gripper, then the arm from the wrist down
    assert r.hierarchy == ('panda_finger_joint1',) + tuple(f'panda_joint{i}' for i in range(7, 0, -1))
    # the 7-DOF arm's posture class is its redundancy side (the hand description's posture_joints)
    assert r.postures == ('panda_joint3+', 'panda_joint3-')
    q = r.home_vector.copy()
    assert r.posture(q) == 'panda_joint3+'  # home: panda_joint3 = 0
    q[r.index('panda_joint3')] = -0.4
    assert r.posture(q) == 'panda_joint3-'
    assert r.home_vector[r.index('panda_finger_joint1')] == 0.02


def test_ur5_allegro_hierarchy_goes_from_the_fingertips_to_the_base():
    r = example_robot('ur5_allegro')
    assert len(r.joints) == 22 and r.n_fingers == 4
    assert r.hierarchy[:4] == ('joint_3.0', 'joint_7.0', 'joint_11.0', 'joint_15.0')
    assert r.hierarchy[-6:] == ('wrist_3_joint', 'wrist_2_joint', 'wrist_1_joint', 'elbow_joint',
                                'shoulder_lift_joint', 'shoulder_pan_joint')
    assert elbow_like_joints(r.kinematics) == ('elbow_joint', 'wrist_1_joint')
    assert len(r.postures) == 8 and r.posture(r.home_vector) in r.postures


def test_the_scara_hand_description_gives_the_closed_form_robots_levels():
    numeric, closed = example_robot('scara'), RobotModel.from_urdf()
    assert numeric.hierarchy == closed.hierarchy
    assert sorted(numeric.joint_names) == sorted(closed.joint_names)
    assert numeric.postures == ('elbow+', 'elbow-')
    q = numeric.home_vector.copy()
    q[numeric.index('elbow')] = -0.5
    assert numeric.posture(q) == 'elbow-'


@pytest.mark.parametrize('name, joint', [('scara', 'elbow'), ('ur5_allegro', 'elbow_joint')])
def test_an_elbow_flip_keeps_the_contacts(name, joint):
    r = example_robot(name)
    q = in_limits(r, 40, seed=2)[:40]
    flipped = r.flip_posture(q, joint)
    j = r.index(joint)
    inside = np.all((flipped > r.lower + 1e-9) & (flipped < r.upper - 1e-9), axis=1)  # not clipped by a limit
    assert inside.sum() >= 10
    assert np.all(np.sign(flipped[inside, j]) != np.sign(q[inside, j]))
    moved = np.abs(r.fingertips(flipped).points - r.fingertips(q).points).max(axis=(1, 2))
    assert moved[inside].max() < 1e-9


def test_fingertips_are_batched_over_leading_dimensions():
    r = example_robot('panda')
    qs = in_limits(r, 6, seed=1)[:6].reshape(2, 3, 8)
    tips = r.fingertips(qs)
    assert tips.points.shape == (2, 3, 2, 3) and tips.pressing.shape == (2, 3, 2, 3)
    np.testing.assert_array_equal(r.fingertips(qs[1, 2]).points, tips.points[1, 2])
    with pytest.raises(RobotDescriptionError, match='8 values'):
        r.fingertips(np.zeros(7))


@pytest.mark.parametrize('name', ['panda', 'ur5_allegro'])
def test_fingertip_jacobian_is_analytic_and_agrees_with_central_differences(name):
    r = example_robot(name)
    m = len(r.joints)
    qs = in_limits(r, 6, seed=2)[:6].reshape(2, 3, m)
    points, jac = r.fingertip_jacobian(qs)
    assert points.shape == (2, 3, r.n_fingers, 3) and jac.shape == (2, 3, 3 * r.n_fingers, m)
    numeric_points, numeric_jac = super(UrdfRobot, r).fingertip_jacobian(qs)  # the base class's differences
    # the compiled kinematics (fingertip_jacobian's) and numpy's (fingertips') differ by rounding only
    np.testing.assert_allclose(points, numeric_points, rtol=0, atol=1e-12 * float(np.max(np.abs(numeric_points))))
    np.testing.assert_allclose(jac, numeric_jac, atol=1e-7)
    with pytest.raises(RobotDescriptionError, match=f'{m} values'):
        r.fingertip_jacobian(np.zeros(m - 1))


@pytest.mark.parametrize('name', ['panda', 'ur5_allegro'])
def test_pressing_jacobian_is_the_pads_directions_and_their_derivative(name):
    r = example_robot(name)
    m = len(r.joints)
    qs = in_limits(r, 6, seed=4)[:6].reshape(2, 3, m)
    pressing, jac = r.pressing_jacobian(qs)
    assert pressing.shape == (2, 3, r.n_fingers, 3) and jac.shape == (2, 3, r.n_fingers, 3, m)
    np.testing.assert_allclose(pressing, r.fingertips(qs).pressing, rtol=0, atol=1e-12)
    step = 1e-6
    numeric = np.stack([(r.fingertips(qs + step * e).pressing - r.fingertips(qs - step * e).pressing) / (2 * step)
                        for e in np.eye(m)], axis=-1)
    assert np.max(np.abs(numeric)) > 0.1  # the directions turn with the joints
    np.testing.assert_allclose(jac, numeric, rtol=0, atol=1e-6 * float(np.max(np.abs(numeric))))
    with pytest.raises(RobotDescriptionError, match=f'{m} values'):
        r.pressing_jacobian(np.zeros(m - 1))


def test_panda_pads_face_each_other():
    r = example_robot('panda')
    tips = r.fingertips(in_limits(r, 20, seed=3))
    np.testing.assert_allclose(np.sum(tips.pressing[:, 0] * tips.pressing[:, 1], axis=1), -1.0, atol=1e-12)
    gap = tips.points[:, 1] - tips.points[:, 0]
    open_ = np.linalg.norm(gap, axis=1) > 1e-6
    np.testing.assert_allclose(gap[open_] / np.linalg.norm(gap[open_], axis=1)[:, None], tips.pressing[open_, 0],
                               atol=1e-9)


def test_skeleton_joins_the_base_to_every_contact():
    r = example_robot('ur5_allegro')
    q = r.home_vector
    parts = dict(r.skeleton(q))
    assert list(parts) == ['arm'] + list(r.finger_names)
    np.testing.assert_allclose(parts['arm'][0], 0.0)
    for k, f in enumerate(r.finger_names):
        np.testing.assert_allclose(parts[f][0], parts['arm'][-1])
        np.testing.assert_allclose(parts[f][-1], r.fingertips(q).points[k], atol=1e-12)


def test_violations_check_friction_only_for_fingers_with_a_pad_normal():
    padded = example_robot('panda')
    urdf, hand_path = example_files('panda')
    raw = load_hand(hand_path)
    bare = hand_from_mapping({'base_frame': raw.base_frame,
                              'fingers': [{'name': f.name, 'tip_link': f.tip_link,
                                           'contact_offset': list(f.contact_offset)} for f in raw.fingers]}, 'bare')
    unpadded = UrdfRobot.from_files(urdf, bare)
    contacts, q = random_contact_sets(padded, 1, seed=4, friction=0.5)[0]
    assert padded.violations(q, contacts, (0, 1)) == [] and unpadded.violations(q, contacts, (0, 1)) == []
    sideways = ContactSet.create(contacts.points, np.cross(contacts.normals, [0.0, 0.0, 1.0]) + [0.0, 0.0, 1e-3],
                                 spatial=True)
    found = padded.violations(q, sideways, (0, 1))
    assert len(found) == 2 and all('off the inward normal' in v for v in found)
    assert unpadded.violations(q, sideways, (0, 1)) == []
    q_out = q.copy()
    q_out[0] = 3.5
    assert any('panda_joint1 = 3.5 outside' in v for v in padded.violations(q_out, contacts, (0, 1)))


def test_with_hierarchy_needs_every_joint_once():
    r = example_robot('scara')
    other = r.with_hierarchy(reversed(r.hierarchy))
    assert other.hierarchy == tuple(reversed(r.hierarchy)) and other.joint_names == r.joint_names
    with pytest.raises(RobotDescriptionError, match='every actuated joint exactly once'):
        r.with_hierarchy(r.hierarchy[:-1])
