"""The unchanged core solves a second robot (test/core/two_jaw_robot.py) through the robot interface only."""

import numpy as np
import pytest
from two_jaw_robot import TwoJawRobot

from grasp_ik_ros.core.config import SearchMode, SolverParams
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.solver import GraspSolver

ROBOT = TwoJawRobot()


def _grasps(count: int, seed: int, elbow_sign: float):
    """Reachable contact sets from FK of random in-limit configurations with the given elbow sign."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        q = rng.uniform(ROBOT.lower, ROBOT.upper)
        q[1] = elbow_sign * abs(q[1]) if abs(q[1]) > 0.3 else elbow_sign * 0.3
        q[3:] = rng.uniform(0.01, 0.05, 2)
        tips = ROBOT.fingertips(q)
        order = rng.permutation(2)  # contacts listed in any order: assignment[i] = contact of jaw i
        assignment = tuple(int(np.nonzero(order == i)[0][0]) for i in range(2))
        contacts = ContactSet.create(tips.points[order], -tips.pressing[order])
        if ROBOT.violations(q, contacts, assignment, tol=1e-9):
            continue
        out.append((contacts, assignment, q))
    return out


@pytest.mark.parametrize('mode', list(SearchMode))
def test_cold_start_solves_reachable_sets_with_fk_verified_answers(mode):
    solver = GraspSolver(ROBOT, None, SolverParams(mode=mode))
    grasps = _grasps(12, seed=1, elbow_sign=1.0)
    solved = 0
    for contacts, _assignment, _q in grasps:
        res = solver.solve(contacts)
        if res.success:
            solved += 1
            assert res.stats['cold_start'] and res.max_error < 1e-9
            assert not ROBOT.violations(res.positions, contacts, res.assignment, tol=1e-9)
    assert solved == len(grasps)


def test_levels_are_the_robots_fingers_and_hierarchy():
    contacts, _, _ = _grasps(1, seed=2, elbow_sign=1.0)[0]
    res = GraspSolver(ROBOT, None).solve(contacts)
    assert res.stats['level_names'] == ['assign jaw_left', *ROBOT.hierarchy]
    assert 'jaw_left->contact' in res.summary()


def _taught_solver(elbow_sign: float) -> GraspSolver:
    taught = [Example(c, a, ROBOT.as_dict(q), ExampleSource(f'two_jaw:{i}'))
              for i, (c, a, q) in enumerate(_grasps(20, seed=3, elbow_sign=elbow_sign))]
    return GraspSolver(ROBOT, ExampleDatabase(taught, joint_names=ROBOT.joint_names))


@pytest.mark.parametrize('elbow_sign', [1.0, -1.0])
def test_examples_make_it_imitate_the_demonstrated_posture_and_assignment(elbow_sign):
    """The same contact sets are answered elbow left or elbow right, as the examples were taught.

    (The jaw assignment is not asserted: without an object shape the two contacts' features are
    symmetric, so nothing in the query tells which one the demonstrator gave the left jaw.)
    """
    solver = _taught_solver(elbow_sign)
    taught_posture = ROBOT.posture(np.array([0.0, elbow_sign, 0.0, 0.0, 0.0]))
    queries = _grasps(15, seed=4, elbow_sign=1.0)  # both postures reach most of these
    posture = 0
    for contacts, _assignment, _q in queries:
        res = solver.solve(contacts)
        assert res.success and not res.stats['cold_start']
        assert not ROBOT.violations(res.positions, contacts, res.assignment, tol=1e-9)
        posture += ROBOT.posture(res.positions) == taught_posture
    assert posture >= 13, posture
