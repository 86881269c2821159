"""The baselines (issue 6): the stacked-Jacobian DLS route and the nearest-copy baseline."""

import numpy as np
import pytest

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.robot import Robot
from grasp_ik_ros.errors import InvalidParameterError
from grasp_ik_ros.evaluation.baselines import (
    JacobianBaseline,
    NearestCopyBaseline,
    dls,
    joint_distance,
)
from grasp_ik_ros.evaluation.imitation import SyntheticSource
from grasp_ik_ros.robots.scara.model import RobotModel

ROBOT = RobotModel.from_urdf()
SOURCE = SyntheticSource(ROBOT)
EXAMPLES = SOURCE.examples(30, seed=0)
DB = ExampleDatabase(EXAMPLES, joint_names=ROBOT.joint_names)
QUERIES = SOURCE.queries(6, seed=50)


def test_jacobian_matches_central_differences():
    rng = np.random.default_rng(1)
    q = rng.uniform(ROBOT.lower, ROBOT.upper, (5, len(ROBOT.joints)))
    tips, jac = ROBOT.fingertip_jacobian(q)
    assert tips.shape == (5, 3, 2) and jac.shape == (5, 6, 7)
    assert np.allclose(tips, ROBOT.fk(q).tips)
    h = 1e-6
    num = np.zeros_like(jac)
    for j in range(len(ROBOT.joints)):
        dq = np.zeros(len(ROBOT.joints))
        dq[j] = h
        num[..., j] = ((ROBOT.fk(q + dq).tips - ROBOT.fk(q - dq).tips) / (2 * h)).reshape(5, -1)
    assert np.max(np.abs(jac - num)) < 1e-8
    # the robot interface's default (central differences of fingertips) agrees with the analytic one
    tips_default, jac_default = Robot.fingertip_jacobian(ROBOT, q)
    assert np.allclose(tips_default, tips) and np.max(np.abs(jac_default - jac)) < 1e-8


def test_dls_converges_on_a_reachable_query_and_passes_violations():
    query = QUERIES[0]
    rng = np.random.default_rng(2)
    seed = query.q + rng.normal(0.0, 0.05, query.q.shape)
    targets = query.contacts.points[list(query.assignment)][None]
    run = dls(ROBOT, targets, seed[None], tol=1e-6)
    assert run.converged[0] and run.error[0] <= 1e-6
    q = run.q[0]
    assert np.all(q >= ROBOT.lower) and np.all(q <= ROBOT.upper)
    assert not ROBOT.violations(q, query.contacts, query.assignment, tol=1e-6)


def test_dls_clamps_to_the_limits_and_reports_non_convergence():
    far = np.array([[[5.0, 0.0], [5.1, 0.0], [5.0, 0.1]]])  # out of reach
    seed = ROBOT.upper[None] + 1.0  # outside the limits: clamped first
    run = dls(ROBOT, far, seed, max_iters=30)
    assert not run.converged[0] and run.error[0] > 1.0
    assert np.all(run.q >= ROBOT.lower) and np.all(run.q <= ROBOT.upper)
    assert run.iterations[0] <= 30


def test_dls_already_at_the_target_takes_no_step():
    ex = EXAMPLES[0]
    q = ex.joint_vector(ROBOT.joint_names)
    targets = ex.contacts.points[list(ex.assignment)][None]
    run = dls(ROBOT, targets, q[None])
    assert run.converged[0] and run.iterations[0] == 0 and np.array_equal(run.q[0], q)


def test_jacobian_baseline_random_seeds_finds_a_valid_grasp():
    base = JacobianBaseline(ROBOT, None, seeds=6, use_example=False, pick='first', rng_seed=3)
    solved = 0
    for query in QUERIES[:3]:
        res = base.solve(query.contacts)
        assert res.stats['runs'] == 6 * 6  # 3! assignments x 6 seeds
        assert res.stats['time_ms'] > 0
        if res.success:
            solved += 1
            assert not ROBOT.violations(res.positions, query.contacts, res.assignment, tol=1e-6)
            assert res.max_error <= 1e-6
            assert res.stats['valid'] >= 1 and res.stats['valid_from_random'] >= 1
        else:
            assert res.reason
    assert solved >= 2


def test_jacobian_baseline_example_seed_returns_the_example_for_its_own_contacts():
    ex = EXAMPLES[4]
    base = JacobianBaseline(ROBOT, DB, seeds=2, use_example=True, pick='closest', rng_seed=0)
    res = base.solve(ex.contacts)
    assert res.success and res.assignment == ex.assignment
    assert np.allclose(res.positions, ex.joint_vector(ROBOT.joint_names), atol=1e-12)
    assert res.stats['valid_from_example'] >= 1


def test_nearest_copy_returns_the_example_itself():
    for ex in EXAMPLES[:5]:
        res = NearestCopyBaseline(ROBOT, DB).solve(ex.contacts)
        assert res.success, res.reason
        assert res.assignment == ex.assignment
        assert res.stats['stage'] == 'dls' and res.stats['dls_iterations'] == 0
        assert res.stats['copied_assignment'] and res.stats['d_F'] == 0.0
        assert np.array_equal(np.array(res.positions), ex.joint_vector(ROBOT.joint_names))


def test_nearest_copy_on_held_out_queries_is_valid():
    base = NearestCopyBaseline(ROBOT, DB, resolution=10)
    for query in QUERIES[:3]:
        res = base.solve(query.contacts)
        assert res.success, res.reason
        assert res.stats['stage'] in ('dls', 'tree_same_assignment', 'tree_any_assignment')
        assert not ROBOT.violations(res.positions, query.contacts, res.assignment, tol=1e-6)


def test_baselines_fail_with_a_reason_out_of_reach():
    far = ContactSet.create([[2.0, 0, 0], [2.05, 0.0, 0], [2.0, 0.05, 0]], [[1, 0, 0], [0, 1, 0], [-1, 0, 0]])
    res = JacobianBaseline(ROBOT, DB, seeds=1, max_iters=20).solve(far)
    assert not res.success and 'converged' in res.reason
    res = NearestCopyBaseline(ROBOT, DB, max_iters=20).solve(far)
    assert not res.success and res.reason and res.stats['stage'] == 'none'


def test_bad_parameters():
    with pytest.raises(InvalidParameterError):
        JacobianBaseline(ROBOT, DB, pick='best')
    with pytest.raises(InvalidParameterError):
        JacobianBaseline(ROBOT, None, seeds=0, use_example=True)
    with pytest.raises(InvalidParameterError):
        JacobianBaseline(ROBOT, None, seeds=3, pick='closest')
    with pytest.raises(InvalidParameterError):
        NearestCopyBaseline(ROBOT, None)


def test_joint_distance():
    lo, hi = ROBOT.lower, ROBOT.upper
    assert joint_distance(ROBOT, lo, lo) == 0.0
    assert joint_distance(ROBOT, lo, hi) == pytest.approx(1.0)
    mid = (lo + hi) / 2
    assert joint_distance(ROBOT, np.stack([lo, mid]), hi) == pytest.approx([1.0, 0.5])
