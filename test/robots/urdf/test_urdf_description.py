"""URDF parsing: every joint kind read, every bad description refused with the file and the element named."""

import math

import numpy as np
import pytest
from urdf_helpers import ALL_KINDS, joint, link, write

from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.urdf.description import UrdfJointType, load_urdf, parse_urdf, read_description, rpy_matrix
from grasp_ik_ros.robots.urdf.kinematics import ContactPoint, KinematicModel


def model_of(path, base='base', tips=('tip1', 'tip2')):
    return KinematicModel(load_urdf(path), base, [ContactPoint(t) for t in tips])


def test_every_joint_kind_is_read(tmp_path):
    d = load_urdf(write(tmp_path, ALL_KINDS))
    kinds = {j.name: j.type for j in d.joints}
    assert kinds['j1'] is UrdfJointType.REVOLUTE and kinds['j2'] is UrdfJointType.CONTINUOUS
    assert kinds['j3'] is UrdfJointType.PRISMATIC and kinds['mount'] is UrdfJointType.FIXED
    j2 = d.joint_by_name['j2']
    assert (j2.lower, j2.upper) == (-math.pi, math.pi)  # continuous joints get one turn
    np.testing.assert_allclose(j2.axis, [0, 1 / math.sqrt(2), 1 / math.sqrt(2)])  # axes are normalized
    f2 = d.joint_by_name['f2_joint']
    assert (f2.mimic.joint, f2.mimic.multiplier, f2.mimic.offset) == ('f1_joint', -0.5, 0.1)
    np.testing.assert_allclose(d.joint_by_name['j1'].origin[:3, :3], rpy_matrix(0.1, -0.2, 0.3))


def test_actuated_joints_leave_out_fixed_and_mimic_joints(tmp_path):
    m = model_of(write(tmp_path, ALL_KINDS))
    assert m.joint_names == ('j1', 'j2', 'j3', 'f1_joint')
    # the mimic's limits [-2, 2] on -0.5 q + 0.1 leave f1_joint its own range [-1, 1.2]
    np.testing.assert_allclose(m.lower, [-2.5, -math.pi, 0.0, -1.0])
    np.testing.assert_allclose(m.upper, [2.5, math.pi, 0.2, 1.2])


def test_mimic_limits_narrow_their_leader(tmp_path):
    body = ALL_KINDS.replace('limit lower="-2.0" upper="2.0"', 'limit lower="-0.2" upper="2.0"')
    m = model_of(write(tmp_path, body))
    # -0.5 q + 0.1 >= -0.2  <=>  q <= 0.6
    assert m.upper[m.joint_names.index('f1_joint')] == pytest.approx(0.6)


def test_a_mimic_chain_composes_gains_and_offsets(tmp_path):
    body = '\n'.join([link('base'), link('a'), link('b'), link('c'),
                      joint('ja', 'revolute', 'base', 'a'),
                      joint('jb', 'revolute', 'base', 'b', mimic='<mimic joint="ja" multiplier="2" offset="0.1"/>'),
                      joint('jc', 'revolute', 'b', 'c', mimic='<mimic joint="jb" multiplier="3" offset="0.2"/>',
                            limit=(-100, 100))])
    m = KinematicModel(load_urdf(write(tmp_path, body)), 'base', [ContactPoint('c')])
    assert m.joint_names == ('ja',)
    values = m.frame_values(np.array([[0.25]]))[0]
    np.testing.assert_allclose(values[list(m.frame_names).index('jc')], 3 * (2 * 0.25 + 0.1) + 0.2)


def test_a_floating_joint_off_the_contact_paths_is_accepted(tmp_path):
    model_of(write(tmp_path, ALL_KINDS))  # float_joint moves floating_thing, which holds no contact


@pytest.mark.parametrize('kind', ['floating', 'planar'])
def test_a_floating_or_planar_joint_on_a_path_is_refused(tmp_path, kind):
    body = ALL_KINDS.replace('name="mount" type="fixed"', f'name="mount" type="{kind}"')
    path = write(tmp_path, body)
    with pytest.raises(RobotDescriptionError, match=f'{path}.*<joint name="mount"> is {kind}'):
        model_of(path)


@pytest.mark.parametrize('text, words', [
    ('<robot name="x"><link name="a"></robot>', ['not valid XML']),
    ('<model/>', ['root element is <model>']),
    ('<robot><link name="a"/><link name="a"/></robot>', ['two <link name="a">']),
    ('<robot><link name="a"/><link name="b"/>' + joint('j', 'revolute', 'a', 'b', limit=None) + '</robot>',
     ['<joint name="j">', 'no <limit']),
    ('<robot><link name="a"/><link name="b"/>' + joint('j', 'prismatic', 'a', 'b', limit=None) + '</robot>',
     ['<joint name="j">', 'no <limit']),
    ('<robot><link name="a"/><link name="b"/>' + joint('j', 'revolute', 'a', 'b', limit=(1, -1)) + '</robot>',
     ['<joint name="j">', 'above upper']),
    ('<robot><link name="a"/><link name="b"/>' + joint('j', 'revolute', 'a', 'b', axis='0 0 0') + '</robot>',
     ['<joint name="j">', 'zero-length <axis>']),
    ('<robot><link name="a"/><link name="b"/>' + joint('j', 'revolute', 'a', 'b', xyz='0 x 0') + '</robot>',
     ['<joint name="j"> <origin xyz>', 'expected 3 numbers']),
    ('<robot><link name="a"/><link name="b"/>' + joint('j', 'screw', 'a', 'b') + '</robot>',
     ['<joint name="j">', "type 'screw'"]),
    ('<robot><link name="a"/>' + joint('j', 'revolute', 'a', 'nowhere') + '</robot>',
     ['<joint name="j">', "child link 'nowhere'"]),
    ('<robot><link name="a"/><link name="b"/>' + joint('j', 'revolute', 'a', 'b')
     + joint('k', 'revolute', 'a', 'b') + '</robot>', ['<joint name="k">', 'already has parent joint']),
    ('<robot><link name="a"/><link name="b"/>' + joint('j', 'revolute', 'a', 'b',
     mimic='<mimic joint="ghost"/>') + '</robot>', ['<mimic joint="ghost">', 'not in the URDF']),
    ('<robot><link name="a"/><link name="b"/><link name="c"/>'
     + joint('j', 'revolute', 'a', 'b', mimic='<mimic joint="k"/>')
     + joint('k', 'revolute', 'b', 'c', mimic='<mimic joint="j"/>') + '</robot>', ['mimic cycle', 'j -> k -> j']),
])
def test_bad_urdfs_are_refused_naming_file_and_element(tmp_path, text, words):
    path = tmp_path / 'bad.urdf'
    path.write_text(text)
    with pytest.raises(RobotDescriptionError) as info:
        load_urdf(path)
    message = str(info.value)
    assert str(path) in message
    for w in words:
        assert w in message, message


def test_tip_links_must_exist_and_lie_below_the_base(tmp_path):
    path = write(tmp_path, ALL_KINDS)
    with pytest.raises(RobotDescriptionError, match="tip link 'nowhere' is not a <link>"):
        model_of(path, tips=('nowhere',))
    with pytest.raises(RobotDescriptionError, match="tip link 'tip1' is not below the base frame 'f2'"):
        model_of(path, base='f2', tips=('tip1',))
    with pytest.raises(RobotDescriptionError, match="base frame 'world' is not a <link>"):
        model_of(path, base='world')


def test_a_base_frame_inside_the_tree_keeps_only_the_joints_below_it(tmp_path):
    m = model_of(write(tmp_path, ALL_KINDS), base='palm')
    assert m.joint_names == ('f1_joint',)


def test_missing_file_and_xml_text_sources(tmp_path):
    with pytest.raises(RobotDescriptionError, match='does not exist'):
        load_urdf(tmp_path / 'absent.urdf')
    d = read_description('<robot name="inline"><link name="a"/></robot>')
    assert d.name == 'inline' and d.source == '<urdf text>'
    assert parse_urdf('<robot name="r"><link name="a"/></robot>', 'mine').roots == ['a']
