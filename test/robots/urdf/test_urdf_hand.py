"""Hand descriptions: the shipped ones load, every bad one is refused naming the file and the field."""

import math

import pytest
import yaml
from urdf_helpers import ALL_KINDS, write

from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.resources import share_file
from grasp_ik_ros.robots.urdf.hand import HandDescriptionError, PartialIKKind, hand_from_mapping, load_hand
from grasp_ik_ros.robots.urdf.robot import UrdfRobot

GOOD = {
    'base_frame': 'base',
    'fingers': [{'name': 'a', 'tip_link': 'tip1', 'contact_offset': [0, 0, 0.01], 'pad_normal': [0, 2, 0]},
                {'name': 'b', 'tip_link': 'tip2'}],
    'friction': 0.4,
    'hierarchy': ['f1_joint'],
    'home': {'j3': 0.1},
    'posture_joints': ['j1'],
    'partial_ik': 'numeric',
}


def dump(tmp_path, data, name='hand.yaml'):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize('name', ['panda', 'ur5_allegro', 'scara_gripper'])
def test_the_shipped_hand_descriptions_load(name):
    hand = load_hand(share_file(f'config/hands/{name}.yaml'))
    assert hand.fingers and hand.friction == 0.5
    assert hand.partial_ik is (PartialIKKind.CLOSED_FORM if name == 'scara_gripper' else PartialIKKind.NUMERIC)


def test_every_key_is_read(tmp_path):
    hand = load_hand(dump(tmp_path, GOOD))
    assert hand.base_frame == 'base' and [f.name for f in hand.fingers] == ['a', 'b']
    assert hand.fingers[0].pad_normal == (0.0, 1.0, 0.0)  # normalized
    assert hand.fingers[1].contact_offset == (0.0, 0.0, 0.0) and hand.fingers[1].pad_normal is None
    assert (hand.friction, hand.hierarchy, dict(hand.home), hand.posture_joints) == (0.4, ('f1_joint',), {'j3': 0.1},
                                                                                      ('j1',))


def changed(path: str, value):
    data = yaml.safe_load(yaml.safe_dump(GOOD))
    *parents, last = path.split('.')
    node = data
    for p in parents:
        node = node[int(p)] if p.isdigit() else node[p]
    if value is KeyError:
        del node[int(last) if last.isdigit() else last]
    elif last.isdigit():
        node[int(last)] = value
    else:
        node[last] = value
    return data


@pytest.mark.parametrize('path, value, words', [
    ('colour', 'red', ['colour: unknown key "colour"', 'valid in the top level: base_frame, fingers']),
    ('fingers.0.nail', 1, ['fingers[0].nail: unknown key "nail"', 'valid in "fingers[0]": name, tip_link']),
    ('base_frame', KeyError, ['base_frame', 'is missing']),
    ('fingers', KeyError, ['fingers', 'is missing']),
    ('fingers', [], ['fingers', 'non-empty list']),
    ('fingers.1.tip_link', KeyError, ['fingers[1].tip_link', 'is missing']),
    ('fingers.1.name', 'a', ['fingers[1].name', "'a' is also fingers[0]"]),
    ('fingers.0.contact_offset', [0, 0], ['fingers[0].contact_offset', 'list of 3 numbers']),
    ('fingers.0.contact_offset', [0, 'x', 0], ['fingers[0].contact_offset[1]', 'finite number']),
    ('fingers.0.pad_normal', [0, 0, 0], ['fingers[0].pad_normal', 'non-zero direction']),
    ('fingers.0.name', 3, ['fingers[0].name', 'non-empty string']),
    ('friction', 'high', ['friction', 'finite number']),
    ('friction', -0.1, ['friction', '>= 0']),
    ('friction', math.inf, ['friction', 'finite number']),
    ('hierarchy', 'j1', ['hierarchy', 'list of joint names']),
    ('hierarchy', ['j1', 'j1'], ['hierarchy', 'more than once']),
    ('home', [1, 2], ['home', 'mapping of joint name']),
    ('home.j3', True, ['home.j3', 'finite number']),
    ('partial_ik', 'magic', ['partial_ik', "['numeric', 'closed_form']"]),
])
def test_bad_hand_descriptions_are_refused_naming_the_field(tmp_path, path, value, words):
    file = dump(tmp_path, changed(path, value))
    with pytest.raises(HandDescriptionError) as info:
        load_hand(file)
    message = str(info.value)
    assert message.startswith(f'{file}: '), message
    for w in words:
        assert w in message, message


def test_a_duplicate_finger_is_refused():
    data = changed('fingers.1', dict(GOOD['fingers'][0], name='c'))
    with pytest.raises(HandDescriptionError, match=r'fingers\[1\]: same tip_link and contact_offset as fingers\[0\]'):
        hand_from_mapping(data, 'h.yaml')


@pytest.mark.parametrize('path, value, words', [
    ('base_frame', 'world', ['base_frame', "'world' is not a link"]),
    ('fingers.1.tip_link', 'ghost', ['fingers[1].tip_link', "'ghost' is not a link"]),
    ('hierarchy', ['f2_joint'], ['hierarchy[0]', "<mimic> of 'f1_joint'"]),
    ('hierarchy', ['nothing'], ['hierarchy[0]', 'not a joint of']),
    ('posture_joints', ['mount'], ['posture_joints[0]', 'fixed joint that moves no contact']),
    ('home', {'j3': 0.5}, ['home.j3', 'outside the limits [0, 0.2]']),
])
def test_names_are_checked_against_the_urdf(tmp_path, path, value, words):
    urdf_path = write(tmp_path, ALL_KINDS)
    hand_path = dump(tmp_path, changed(path, value))
    with pytest.raises(RobotDescriptionError) as info:
        UrdfRobot.from_files(urdf_path, hand_path)
    message = str(info.value)
    assert str(hand_path) in message
    for w in words:
        assert w in message, message


def test_a_tip_not_below_the_base_names_the_field(tmp_path):
    urdf_path = write(tmp_path, ALL_KINDS)
    hand_path = dump(tmp_path, changed('base_frame', 'f2'))
    with pytest.raises(RobotDescriptionError, match=r'fingers\[0\].tip_link.*not below the base frame'):
        UrdfRobot.from_files(urdf_path, hand_path)


def test_missing_and_unparsable_files(tmp_path):
    with pytest.raises(HandDescriptionError, match='does not exist'):
        load_hand(tmp_path / 'absent.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('fingers: [unclosed')
    with pytest.raises(HandDescriptionError, match='not valid YAML'):
        load_hand(bad)
    bad.write_text('- a list')
    with pytest.raises(HandDescriptionError, match='a mapping with base_frame and fingers'):
        load_hand(bad)
