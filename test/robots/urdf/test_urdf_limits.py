"""Bounded descriptions (issue 24 item 3): over the stated limits, refused in one line naming the limit.

A URDF (joints, links, bytes) or a hand description (fingers, posture joints, bytes) is refused before
anything large is allocated; a big but legal one loads in bounded memory.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from description_limits import chain_urdf, hand_yaml

from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.resources import default_robot_description
from grasp_ik_ros.robots.loading import load_robot
from grasp_ik_ros.robots.urdf.description import MAX_URDF_BYTES, MAX_URDF_JOINTS, MAX_URDF_LINKS, parse_urdf
from grasp_ik_ros.robots.urdf.hand import MAX_FINGERS, MAX_HAND_BYTES, MAX_POSTURE_JOINTS, load_hand


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def one_line(exc: BaseException) -> str:
    message = str(exc)
    assert '\n' not in message, message
    return message


def test_the_limits_are_far_above_real_robots():
    # the largest of example-robot-data's URDFs (TIAGo dual) has 129 joints, 130 links, 211 kB
    assert MAX_URDF_JOINTS >= 1000 and MAX_URDF_LINKS >= 1000 and MAX_URDF_BYTES >= 8 * 211_000
    assert MAX_FINGERS >= 5 and MAX_POSTURE_JOINTS >= 3


@pytest.mark.parametrize('as_text', [False, True])
def test_a_urdf_over_the_joint_limit_is_refused_in_one_line(tmp_path, as_text):
    text = chain_urdf(MAX_URDF_JOINTS + 1)
    urdf = text if as_text else write(tmp_path, 'big.urdf', text)
    hand = write(tmp_path, 'hand.yaml', hand_yaml([f'l{MAX_URDF_JOINTS + 1}']))
    with pytest.raises(RobotDescriptionError) as info:
        load_robot(urdf, hand)
    assert f'{MAX_URDF_JOINTS + 1} <joint> elements, more than the {MAX_URDF_JOINTS} accepted (MAX_URDF_JOINTS' \
        in one_line(info.value)


def test_a_urdf_over_the_link_limit_is_refused_in_one_line():
    with pytest.raises(RobotDescriptionError) as info:
        parse_urdf(chain_urdf(10, links=MAX_URDF_LINKS + 1))
    assert f'{MAX_URDF_LINKS + 1} <link> elements, more than the {MAX_URDF_LINKS} accepted (MAX_URDF_LINKS' \
        in one_line(info.value)


@pytest.mark.parametrize('as_text', [False, True])
def test_a_urdf_over_the_byte_limit_is_refused_in_one_line(tmp_path, as_text):
    text = chain_urdf(3, padding=MAX_URDF_BYTES)
    urdf = text if as_text else write(tmp_path, 'padded.urdf', text)
    hand = write(tmp_path, 'hand.yaml', hand_yaml(['l3']))
    with pytest.raises(RobotDescriptionError) as info:
        load_robot(urdf, hand)
    assert f'more than the {MAX_URDF_BYTES} read (MAX_URDF_BYTES' in one_line(info.value)
    load_robot(chain_urdf(3, padding=1000), hand)  # the same robot, a little padding: loads


def test_the_scara_familys_reader_is_held_to_the_limits_too(tmp_path):
    """No hand description: the SCARA family's own reader; the limit is named, not 'not a planar SCARA'."""
    with pytest.raises(RobotDescriptionError) as info:
        load_robot(write(tmp_path, 'big.urdf', chain_urdf(MAX_URDF_JOINTS + 1)))
    message = one_line(info.value)
    assert 'MAX_URDF_JOINTS' in message and 'planar SCARA' not in message
    with pytest.raises(RobotDescriptionError, match='MAX_URDF_BYTES'):
        load_robot(chain_urdf(3, padding=MAX_URDF_BYTES))


def _scara_with_fingers(count: int) -> str:
    """The shipped SCARA with fixed-base fingers added (copies of finger_1, one beside the other)."""
    text = default_robot_description().read_text()
    extra = []
    for i in range(4, count + 1):
        extra.append(f"""
  <joint name="finger_{i}_mount" type="fixed"><parent link="palm"/><child link="finger_{i}_base"/>
    <origin xyz="{0.08 + 0.001 * i} -0.06 0" rpy="0 0 1.5707963267948966"/></joint>
  <link name="finger_{i}_base"/>
  <joint name="finger_{i}_slide" type="prismatic"><parent link="finger_{i}_base"/><child link="finger_{i}_tip"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.11" effort="20" velocity="0.1"/>
  </joint>
  <link name="finger_{i}_tip"/>""")
    return text.replace('</robot>', ''.join(extra) + '\n</robot>')


def test_a_scara_family_hand_over_the_finger_limit_is_refused(tmp_path):
    with pytest.raises(RobotDescriptionError) as info:
        load_robot(write(tmp_path, 'many.urdf', _scara_with_fingers(MAX_FINGERS + 1)))
    assert f'{MAX_FINGERS + 1} fingers, more than the {MAX_FINGERS} accepted (MAX_FINGERS' in one_line(info.value)


def test_a_hand_description_over_the_finger_limit_is_refused(tmp_path):
    urdf = write(tmp_path, 'chain.urdf', chain_urdf(12))
    hand = write(tmp_path, 'hand.yaml', hand_yaml([f'l{i}' for i in range(1, MAX_FINGERS + 2)]))
    with pytest.raises(RobotDescriptionError) as info:
        load_robot(urdf, hand)
    message = one_line(info.value)
    assert message.startswith(f'{hand}: fingers: has {MAX_FINGERS + 1} fingers, more than the {MAX_FINGERS}')
    assert 'MAX_FINGERS' in message
    load_robot(urdf, write(tmp_path, 'ok.yaml', hand_yaml([f'l{i}' for i in range(5, MAX_FINGERS + 5)])))


def test_a_hand_description_over_the_posture_joint_and_byte_limits_is_refused(tmp_path):
    names = ', '.join(f'j{i}' for i in range(1, MAX_POSTURE_JOINTS + 2))
    hand = write(tmp_path, 'postures.yaml', hand_yaml(['l3'], extra=f'posture_joints: [{names}]\n'))
    with pytest.raises(RobotDescriptionError) as info:
        load_hand(hand)
    assert f'lists {MAX_POSTURE_JOINTS + 1} joints, more than the {MAX_POSTURE_JOINTS} accepted' \
        in one_line(info.value)
    big = write(tmp_path, 'big.yaml', hand_yaml(['l3']) + '#' * MAX_HAND_BYTES + '\n')
    with pytest.raises(RobotDescriptionError) as info:
        load_hand(big)
    assert f'more than the {MAX_HAND_BYTES} read (MAX_HAND_BYTES' in one_line(info.value)


@pytest.mark.parametrize('text, needle', [
    ('friction: 0.5\n', 'fingers[0].friction: "friction" belongs at the top level, not in "fingers[0]"'),
    ('', 'tip_link: "tip_link" belongs inside an entry of "fingers", not in the top level'),
    ('frction: 0.4\n', 'frction: unknown key "frction" (did you mean "friction"?); valid in the top level: '
                       'base_frame, fingers, friction'),
])
def test_a_hand_descriptions_misplaced_or_unknown_key_says_where_it_belongs(tmp_path, text, needle):
    if text.startswith('friction'):
        body = 'base_frame: l0\nfingers:\n  - name: a\n    tip_link: l3\n    friction: 0.5\n'
    elif not text:
        body = 'base_frame: l0\ntip_link: l3\nfingers:\n  - name: a\n    tip_link: l3\n'
    else:
        body = hand_yaml(['l3'], extra=text)
    with pytest.raises(RobotDescriptionError) as info:
        load_hand(write(tmp_path, 'hand.yaml', body))
    assert needle in one_line(info.value)


MEMORY_SCRIPT = """
import json, sys
from pathlib import Path
sys.path.insert(0, {here!r})
from description_limits import chain_urdf, hand_yaml, peak_kb
import grasp_ik_ros.robots.urdf.compiled  # numba loaded before the baseline
from grasp_ik_ros.robots.loading import load_robot
folder, joints = Path(sys.argv[1]), int(sys.argv[2])
(folder / 'r.urdf').write_text(chain_urdf(joints))
(folder / 'h.yaml').write_text(hand_yaml([f'l{{joints}}', f'l{{joints - 1}}']))
before = peak_kb()
robot = load_robot(folder / 'r.urdf', folder / 'h.yaml')
robot.partial_ik(0.5)  # its pruning bounds sample 4 098 configurations; the compiled completion warmed up
print(json.dumps({{'joints': len(robot.joints), 'before_kb': before,
                   'peak_kb': peak_kb()}}))
"""


def _peak(tmp_path, joints: int) -> dict:
    folder = tmp_path / str(joints)
    folder.mkdir()
    code = MEMORY_SCRIPT.format(here=str(Path(__file__).resolve().parents[2]))  # test/: the helpers
    out = subprocess.run([sys.executable, '-c', code, str(folder), str(joints)], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_big_but_legal_urdf_loads_in_bounded_memory(tmp_path):
    """A chain of MAX_URDF_JOINTS joints (every joint moves both contacts: the worst case) and its partial IK.

    Before the fix its kinematics held a (P, n m) scatter and an (F, m) mimic matrix and the pruning's
    FK 0.5 GB of poses: 1.47 GB peak against 0.2 GB for 20 joints (7x); now about 1.7x.
    """
    small, big = _peak(tmp_path, 20), _peak(tmp_path, MAX_URDF_JOINTS)
    assert big['joints'] == MAX_URDF_JOINTS
    grown = (big['peak_kb'] - big['before_kb']) / max(small['peak_kb'] - small['before_kb'], 1)
    assert big['peak_kb'] < 3 * small['peak_kb'], (small, big, grown)


def _parallel_chain(joints: int) -> str:
    """A planar arm of ``joints`` parallel revolute joints (every one elbow-like) with a two-finger gripper."""
    out = ['<?xml version="1.0"?>', '<robot name="parallel">', '<link name="l0"/>']
    for i in range(1, joints + 1):
        out.append(f'<link name="l{i}"/><joint name="j{i}" type="revolute"><parent link="l{i - 1}"/>'
                   f'<child link="l{i}"/><origin xyz="0.05 0 0"/><axis xyz="0 0 1"/>'
                   '<limit lower="-1" upper="1"/></joint>')
    for side, y in (('a', 1), ('b', -1)):
        out.append(f'<link name="tip_{side}"/><joint name="slide_{side}" type="prismatic"><parent link="l{joints}"/>'
                   f'<child link="tip_{side}"/><origin xyz="0.03 0 0"/><axis xyz="0 {y} 0"/>'
                   '<limit lower="0" upper="0.05"/></joint>')
    return '\n'.join(out + ['</robot>'])


def test_a_long_chain_of_parallel_joints_gets_at_most_2_to_the_max_posture_classes(tmp_path):
    # every joint of the chain is elbow-like: the default posture joints are capped, or 2^30 classes
    robot = load_robot(_parallel_chain(30), write(tmp_path, 'hand.yaml', hand_yaml(['tip_a', 'tip_b'])))
    assert len(robot.posture_joints) == MAX_POSTURE_JOINTS
    assert len(robot.postures) == 2 ** MAX_POSTURE_JOINTS
