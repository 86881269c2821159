"""The core is plain Python + numpy and knows robots only through the robot interface."""

import re
import subprocess
import sys
from pathlib import Path

from grasp_ik_ros.robots.scara.model import RobotModel

CORE = Path(__file__).resolve().parents[2] / 'grasp_ik_ros' / 'core'
CORE_MODULES = sorted(f'grasp_ik_ros.core.{p.stem}' for p in CORE.glob('*.py') if p.stem != '__init__')

BLOCKER = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        top = name.split('.')[0]
        if top in ('rclpy', 'rosbags', 'rosidl_runtime_py', 'matplotlib') or top.endswith('_msgs'):
            raise ImportError(f'blocked: {name}')
        return None
sys.meta_path.insert(0, Block())
"""


def test_every_core_module_imports_with_ros_blocked():
    assert len(CORE_MODULES) >= 10
    code = BLOCKER + ''.join(f'import {m}\n' for m in CORE_MODULES) + (
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy' or m.endswith('_msgs')))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == '[]'


def test_the_blocker_blocks():
    code = BLOCKER + 'import std_msgs.msg\n'
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and 'blocked: std_msgs' in out.stderr


def _scara_words() -> list[str]:
    robot = RobotModel.from_urdf()
    words = list(robot.joint_names) + list(robot.finger_names) + [robot.palm_link, robot.abduction_joint]
    words += [f.slide_joint for f in robot.fingers] + ['scara', 'RobotModel', 'PlanarHandIK', 'link_lengths',
                                                       'palm_offset', 'palm_half_width', 'elbow']
    return sorted(set(words))


def test_no_scara_name_number_or_joint_index_in_the_core():
    robot = RobotModel.from_urdf()
    numbers = {repr(float(v)) for v in (*robot.link_lengths, robot.palm_offset, robot.palm_half_width)}
    word = re.compile(r'\b(' + '|'.join(map(re.escape, _scara_words())) + r')\b', re.IGNORECASE)
    number = re.compile(r'(?<![\d.])(' + '|'.join(map(re.escape, numbers)) + r')(?![\d])')
    # joint vectors indexed or sliced with a literal: q[1], lower[4:], positions[:3], joints[..., 2]
    index = re.compile(r'\b(q|lower|upper|positions|joints|ex_q)\[[^\]]*\d[^\]]*\]')
    found = []
    for path in sorted(CORE.glob('*.py')):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for pattern in (word, number, index):
                m = pattern.search(line)
                if m:
                    found.append(f'{path.name}:{n}: {m.group(0)!r} in {line.strip()}')
    assert not found, '\n'.join(found)


def test_the_grep_finds_what_it_looks_for():
    word = re.compile(r'\b(' + '|'.join(map(re.escape, _scara_words())) + r')\b', re.IGNORECASE)
    assert word.search('q = robot.index("elbow")') and word.search('finger_2_slide') and not word.search('jaw_1')
