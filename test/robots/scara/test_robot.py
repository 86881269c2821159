"""The robot model read from the URDF: structure, forward kinematics against yourdfpy, arm IK, bad descriptions."""

import math

import numpy as np
import pytest
import yourdfpy

from grasp_ik_ros.errors import GraspIKError, RobotDescriptionError
from grasp_ik_ros.resources import default_robot_description, share_file
from grasp_ik_ros.robots.scara.model import RobotModel, wrap_angle

REFERENCE = default_robot_description()
VARIANTS = {
    'scara_gripper.urdf': 3000,  # configurations compared with yourdfpy
    'scara_gripper_4f.urdf': 1000,
    'scara_gripper_5f.urdf': 1000,
}
HALF_PI = math.pi / 2


def random_configurations(model: RobotModel, count: int, seed: int) -> np.ndarray:
    """Uniform joint vectors within the limits, plus the all-lower and all-upper corners."""
    rng = np.random.default_rng(seed)
    q = model.lower + rng.random((count, len(model.joints))) * (model.upper - model.lower)
    return np.vstack([q, model.lower, model.upper])


# ---------------------------------------------------------------------------- FK against an independent URDF library
@pytest.mark.parametrize('name', list(VARIANTS))
def test_fk_equals_yourdfpy(name):
    path = share_file(f'urdf/{name}')
    model = RobotModel.from_urdf(path)
    urdf = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    # yourdfpy resolves the mimic joints itself: its actuated joints are exactly ours
    assert sorted(urdf.actuated_joint_names) == sorted(model.joint_names)
    qs = random_configurations(model, VARIANTS[name], seed=7)
    k = model.fk(qs)
    worst_pos = worst_dir = worst_palm = 0.0
    for q, tips, dirs, palm in zip(qs, k.tips, k.directions, k.palm):
        urdf.update_cfg({n: q[model.index(n)] for n in urdf.actuated_joint_names})
        for i, finger in enumerate(model.fingers):
            t = urdf.get_transform(finger.tip_link, 'base_link')
            worst_pos = max(worst_pos, float(np.abs(t[:3, 3] - [tips[i, 0], tips[i, 1], 0.0]).max()))
            # the slide moves along the tip frame's x axis: the closing direction (turned by the mimic joints)
            worst_dir = max(worst_dir, float(np.abs(t[:3, 0] - [dirs[i, 0], dirs[i, 1], 0.0]).max()))
        t = urdf.get_transform(model.palm_link, 'base_link')
        yaw = math.atan2(t[1, 0], t[0, 0])
        worst_palm = max(worst_palm, float(np.abs(t[:3, 3] - [palm[0], palm[1], 0.0]).max()),
                         abs(float(wrap_angle(yaw - palm[2]))))
    assert worst_pos <= 1e-9, f'fingertip positions differ by {worst_pos:.3g} m'
    assert worst_dir <= 1e-9, f'closing directions differ by {worst_dir:.3g}'
    assert worst_palm <= 1e-9, f'palm poses differ by {worst_palm:.3g}'


def test_fk_of_mimic_finger_turns_opposite_to_abduction():
    model = RobotModel.from_urdf()
    q = np.zeros(7)
    q[model.index('abduction')] = 0.3
    k = model.fk(q)
    angles = np.arctan2(k.directions[:, 1], k.directions[:, 0])
    np.testing.assert_allclose(angles, [HALF_PI, -HALF_PI + 0.3, -HALF_PI - 0.3], atol=1e-12)


def test_fk_is_vectorized_over_leading_dimensions():
    model = RobotModel.from_urdf()
    qs = random_configurations(model, 6, seed=1)[:6].reshape(2, 3, 7)
    k = model.fk(qs)
    assert k.tips.shape == (2, 3, 3, 2) and k.palm.shape == (2, 3, 3) and k.bases.shape == (2, 3, 3, 2)
    single = model.fk(qs[1, 2])
    np.testing.assert_array_equal(single.tips, k.tips[1, 2])
    with pytest.raises(RobotDescriptionError, match='7 values'):
        model.fk(np.zeros(6))


# ---------------------------------------------------------------------------- the parsed model
def test_reference_model_has_the_documented_structure():
    model = RobotModel.from_urdf()
    assert model.name == 'scara_gripper'
    assert model.joint_names == ('shoulder', 'elbow', 'wrist', 'abduction', 'finger_1_slide', 'finger_2_slide',
                                 'finger_3_slide')
    assert [j.kind for j in model.joints] == ['revolute'] * 4 + ['prismatic'] * 3
    np.testing.assert_array_equal(model.lower, [-2.8, -2.6, -3.1416, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(model.upper, [2.8, 2.6, 3.1416, 0.5, 0.11, 0.11, 0.11])
    assert model.link_lengths == (0.30, 0.25)
    assert model.palm_offset == pytest.approx(0.06, abs=1e-15)
    assert model.palm_half_width == 0.07
    assert model.base_frame == 'base_link' and model.palm_link == 'palm'
    assert model.abduction_joint == 'abduction'
    assert model.finger_names == ('finger_1', 'finger_2', 'finger_3')
    assert model.arm_joint_names == ('shoulder', 'elbow', 'wrist')
    assert model.hierarchy == ('abduction', 'finger_2_slide', 'finger_3_slide', 'finger_1_slide', 'wrist', 'elbow',
                               'shoulder')
    expected = {  # name: (base in the palm frame, closing angle at abduction 0, abduction gain)
        'finger_1': ((0.08, -0.06), HALF_PI, 0.0),
        'finger_2': ((0.06, 0.06), -HALF_PI, 1.0),
        'finger_3': ((0.10, 0.06), -HALF_PI, -1.0),
    }
    for f in model.fingers:
        base, angle, gain = expected[f.name]
        assert f.slide_joint == f'{f.name}_slide' and f.tip_link == f'{f.name}_tip'
        np.testing.assert_allclose(f.pivot, base, atol=1e-15)
        np.testing.assert_allclose(f.offset, (0.0, 0.0), atol=1e-15)
        assert f.angle0 == pytest.approx(angle, abs=1e-15)
        assert f.abduction_gain == gain


def test_model_limits_agree_with_yourdfpy():
    model = RobotModel.from_urdf()
    urdf = yourdfpy.URDF.load(str(REFERENCE), build_scene_graph=False, load_meshes=False)
    for j in model.joints:
        lim = urdf.joint_map[j.name].limit
        assert (lim.lower, lim.upper) == (j.lower, j.upper)
        assert urdf.joint_map[j.name].type == j.kind


@pytest.mark.parametrize('name, fingers, extra', [
    ('scara_gripper_4f.urdf', 4, {'finger_4': ((0.12, -0.06), (0.0, 0.0), HALF_PI, 0.0)}),
    ('scara_gripper_5f.urdf', 5, {'finger_4': ((0.12, -0.06), (0.0, 0.0), HALF_PI, 0.0),
                                  'finger_5': ((0.14, 0.06), (0.01, 0.0), -HALF_PI, -1.0)}),
])
def test_variants_parse_with_their_extra_fingers(name, fingers, extra):
    model = RobotModel.from_urdf(share_file(f'urdf/{name}'))
    ref = RobotModel.from_urdf()
    assert model.n_fingers == fingers
    assert model.joint_names == ref.joint_names + tuple(f'finger_{i}_slide' for i in range(4, fingers + 1))
    assert model.link_lengths == ref.link_lengths and model.joints[:4] == ref.joints[:4]
    assert model.fingers[:3] == ref.fingers
    for f in model.fingers[3:]:
        pivot, offset, angle, gain = extra[f.name]
        np.testing.assert_allclose(f.pivot, pivot, atol=1e-15)
        np.testing.assert_allclose(f.offset, offset, atol=1e-15)
        assert f.angle0 == pytest.approx(angle, abs=1e-15) and f.abduction_gain == gain
    # default hierarchy: the abduction, the turning fingers' slides, the fixed fingers' slides, the arm
    turning = [f.slide_joint for f in model.fingers if f.abduction_gain]
    fixed = [f.slide_joint for f in model.fingers if not f.abduction_gain]
    assert model.hierarchy == tuple(['abduction'] + turning + fixed + ['wrist', 'elbow', 'shoulder'])


def test_custom_hierarchy_order():
    order = ['wrist', 'abduction', 'finger_1_slide', 'finger_2_slide', 'finger_3_slide', 'shoulder', 'elbow']
    model = RobotModel.from_urdf(hierarchy=order)
    assert model.hierarchy == tuple(order)
    again = RobotModel.from_urdf().with_hierarchy(order)
    assert again.hierarchy == tuple(order) and again.index('elbow') == 1
    assert again.joint_names == model.joint_names  # the joint vector order does not change


@pytest.mark.parametrize('order, words', [
    (['abduction', 'finger_2_slide', 'finger_3_slide', 'finger_1_slide', 'wrist', 'elbow'], ['missing', 'shoulder']),
    (['abduction', 'abduction', 'finger_2_slide', 'finger_3_slide', 'finger_1_slide', 'wrist', 'elbow', 'shoulder'],
     ['repeated', 'abduction']),
    (['abduction', 'finger_2_slide', 'finger_3_slide', 'finger_1_slide', 'wrist', 'elbow', 'finger_3_abduction'],
     ['unknown', 'finger_3_abduction', 'missing', 'shoulder']),
    ([3, 'finger_2_slide', 'finger_3_slide', 'finger_1_slide', 'wrist', 'elbow', 'shoulder'], ['unknown']),
])
def test_bad_hierarchy_is_refused(order, words):
    with pytest.raises(RobotDescriptionError) as info:
        RobotModel.from_urdf(hierarchy=order)
    for w in words:
        assert w in str(info.value)
    with pytest.raises(RobotDescriptionError):
        RobotModel.from_urdf().with_hierarchy(order)


def test_joint_vectors_and_dicts():
    model = RobotModel.from_urdf()
    q = random_configurations(model, 1, seed=3)[0]
    assert np.array_equal(model.vector(model.as_dict(q)), q)
    with pytest.raises(RobotDescriptionError, match='missing'):
        model.vector({'shoulder': 0.0})
    with pytest.raises(RobotDescriptionError, match='unknown joint'):
        model.index('finger_3_abduction')
    assert model.within_limits(q) and not model.within_limits(model.upper + 1e-6)


# ---------------------------------------------------------------------------- arm IK
def test_arm_ik_round_trip_both_postures():
    model = RobotModel.from_urdf()
    qs = random_configurations(model, 4000, seed=11)[:-2]
    k = model.fk(qs)
    ik = model.arm_ik(k.palm)
    assert ik.shoulder.shape == (len(qs), 2) and ik.reachable.all()
    # index 0 is elbow up (elbow < 0), index 1 elbow down (elbow >= 0)
    assert np.all(ik.elbow[:, 0] <= 0) and np.all(ik.elbow[:, 1] >= 0)
    posture = (qs[:, 1] >= 0).astype(int)
    rows = np.arange(len(qs))
    got = np.stack([ik.shoulder[rows, posture], ik.elbow[rows, posture], ik.wrist[rows, posture]], axis=1)
    err = np.abs(wrap_angle(got - qs[:, :3]))
    # the joint angles are ill-conditioned only for a nearly straight elbow (d elbow ~ d reach / |elbow|)
    well = np.abs(qs[:, 1]) > 1e-3
    assert err[well].max() <= 1e-9, err[well].max()
    assert err.max() <= 1e-6
    # both postures reach the same palm pose
    for p in (0, 1):
        q2 = qs.copy()
        q2[:, 0], q2[:, 1], q2[:, 2] = ik.shoulder[:, p], ik.elbow[:, p], ik.wrist[:, p]
        palm2 = model.fk(q2).palm
        assert np.abs(palm2[:, :2] - k.palm[:, :2]).max() <= 1e-12
        assert np.abs(wrap_angle(palm2[:, 2] - k.palm[:, 2])).max() <= 1e-12


def test_elbow_up_is_negative_elbow_with_the_elbow_left_of_the_shoulder_wrist_line():
    model = RobotModel.from_urdf()
    qs = random_configurations(model, 500, seed=5)[:-2]
    qs = qs[np.abs(qs[:, 1]) > 1e-3]
    k = model.fk(qs)
    # z of (wrist - shoulder) x (elbow - shoulder); the shoulder is at the origin
    side = k.wrist_point[:, 0] * k.elbow_point[:, 1] - k.wrist_point[:, 1] * k.elbow_point[:, 0]
    assert np.all((side > 0) == (qs[:, 1] < 0))


def test_arm_ik_flags_unreachable_poses():
    model = RobotModel.from_urdf()
    ik = model.arm_ik(np.array([[2.0, 0.0, 0.0], [0.3, 0.2, 1.0]]))
    assert ik.reachable.tolist() == [[False, False], [True, True]]


# ---------------------------------------------------------------------------- malformed descriptions
def _reference_text() -> str:
    return REFERENCE.read_text()


def _edit(old: str, new: str) -> str:
    text = _reference_text()
    assert old in text
    return text.replace(old, new, 1)


ELBOW_ORIGIN = '<origin xyz="0.30 0 0" rpy="0 0 0"/>'
SHOULDER_LIMIT = '<limit lower="-2.8" upper="2.8" effort="50" velocity="2.0"/>'


@pytest.mark.parametrize('text, words', [
    (_edit(ELBOW_ORIGIN, '<origin xyz="0.30 0 0.1" rpy="0 0 0"/>'), ['elbow', 'x-y plane']),
    (_edit(ELBOW_ORIGIN, '<origin xyz="0.30 0 0" rpy="0.2 0 0"/>'), ['elbow', 'roll and pitch']),
    (_edit('<axis xyz="0 0 1"/>\n    <limit lower="-2.6"', '<axis xyz="1 0 0"/>\n    <limit lower="-2.6"'),
     ['elbow', 'about +z']),
    (_edit(SHOULDER_LIMIT, ''), ['shoulder', '<limit']),
    (_edit(SHOULDER_LIMIT, '<limit lower="2.8" upper="-2.8"/>'), ['shoulder', 'lower limit']),
    (_edit(SHOULDER_LIMIT, '<limit lower="-2.8" upper="wide"/>'), ['shoulder', 'limit upper']),
    (_edit(ELBOW_ORIGIN, '<origin xyz="0.30 0" rpy="0 0 0"/>'), ['elbow', 'expected 3']),
    (_reference_text().replace('_tip"', '_end"'), ['no fingertip links']),
    (_reference_text()[:400], ['not valid XML']),
    ('this is not a robot description', ['not valid XML']),
    ('<sdf version="1.6"/>', ['<sdf>', 'expected <robot>']),
    (_edit('<joint name="elbow" type="revolute">', '<joint name="elbow" type="continuous">'),
     ['continuous', 'revolute, prismatic and fixed']),
    (_edit('<joint name="elbow" type="revolute">', '<joint name="shoulder" type="revolute">'),
     ['two joints', 'shoulder']),
    (_edit('<mimic joint="abduction"', '<mimic joint="spread"'), ['spread']),
    (_edit('<joint name="elbow" type="revolute">\n    <parent link="link_1"/>',
           '<joint name="elbow" type="revolute">\n    <parent link="link_1"/>\n    <mimic joint="shoulder"/>'),
     ['elbow', 'mimic']),
    (_edit('<axis xyz="1 0 0"/>\n    <limit lower="0" upper="0.11"',
           '<axis xyz="0 0 1"/>\n    <limit lower="0" upper="0.11"'), ['finger_1_slide', 'x-y plane']),
])
def test_malformed_urdf_is_refused_with_a_reason(text, words):
    with pytest.raises(RobotDescriptionError) as info:
        RobotModel.from_urdf(text=text)
    assert isinstance(info.value, GraspIKError)
    for w in words:
        assert w in str(info.value), str(info.value)


def test_missing_or_unreadable_description(tmp_path):
    with pytest.raises(RobotDescriptionError, match='does not exist'):
        RobotModel.from_urdf(tmp_path / 'nothing.urdf')
    with pytest.raises(RobotDescriptionError, match='is not a file'):
        RobotModel.from_urdf(tmp_path)
    bad = tmp_path / 'bad.urdf'
    bad.write_bytes(b'\xff\xfe\x00<robot')
    with pytest.raises(RobotDescriptionError):
        RobotModel.from_urdf(bad)


def test_urdf_text_and_file_give_the_same_model():
    assert RobotModel.from_urdf(text=_reference_text()).fingers == RobotModel.from_urdf().fingers
