"""Answers are unchanged by refactors: the stored held-out and leave-one-out answers are reproduced.

The golden file (test/core/make_golden.py) holds the inputs as contact dictionaries and, per search
mode, the assignment, the joints and the cost that the solver gave before the robot-interface
refactor. Joints must agree to 1e-12 rad / m, costs to 1e-12.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from grasp_ik_ros.bags import reader as bags
from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.resources import default_examples_bag
from grasp_ik_ros.robots.scara.model import RobotModel

GOLDEN = json.loads((Path(__file__).parent / 'data' / 'golden_answers.json').read_text())
ROBOT = RobotModel.from_urdf()
EXAMPLES = list(bags.load_examples(default_examples_bag(), ROBOT).examples)
DB = ExampleDatabase(EXAMPLES, joint_names=ROBOT.joint_names)


def _check(res, expected, label):
    assert res.success == expected['success'], label
    assert res.reason == expected['reason'], label
    if not expected['success']:
        return
    assert list(res.assignment) == expected['assignment'], label
    np.testing.assert_allclose(res.positions, expected['positions'], rtol=0, atol=1e-12, err_msg=label)
    assert abs(res.cost - expected['cost']) <= 1e-12, label


@pytest.mark.parametrize('mode', ['heuristic', 'hybrid', 'full'])
def test_held_out_answers_unchanged(mode):
    solver = GraspSolver(ROBOT, DB, SolverParams(mode=mode))
    for i, entry in enumerate(GOLDEN['held_out']):
        res = solver.solve(ContactSet.from_dict(entry['contacts']))
        _check(res, entry['answers'][mode], f'held-out query {i}, {mode}')


def test_leave_one_out_answers_unchanged():
    assert len(GOLDEN['leave_one_out']) == len(EXAMPLES) == 50
    for entry in GOLDEN['leave_one_out']:
        i = entry['index']
        rest = EXAMPLES[:i] + EXAMPLES[i + 1:]
        solver = GraspSolver(ROBOT, ExampleDatabase(rest, joint_names=ROBOT.joint_names), SolverParams(mode='hybrid'))
        res = solver.solve(ContactSet.from_dict(entry['contacts']))
        _check(res, entry['answers']['hybrid'], f'leave-one-out example {i}')
