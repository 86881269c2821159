"""The numeric partial IK: verified answers, completions for every value, seeds, cheap tests and their reasons."""

import numpy as np
import pytest
from urdf_helpers import example_robot, random_contact_sets

from grasp_ik_ros.bench.spatial import hybrid_search
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.domain import DomainKind
from grasp_ik_ros.errors import InvalidContactsError, InvalidParameterError
from grasp_ik_ros.robots.urdf.partial_ik import NumericPartialIK

MU = 0.5


@pytest.mark.parametrize('name, count', [('panda', 4), ('scara', 4), ('ur5_allegro', 1)])
def test_every_answer_of_a_hybrid_search_is_verified_by_fk(name, count):
    robot = example_robot(name)
    if hasattr(robot, 'without_collision'):  # the partial IK knows no collision geometry: the solver checks that
        robot = robot.without_collision()
    for contacts, q_true in random_contact_sets(robot, count, seed=11, friction=MU):
        assert robot.violations(q_true, contacts, tuple(range(robot.n_fingers)), MU) == []
        answers, dead_ends, feasible = hybrid_search(robot, contacts, MU, 20, robot.home_vector)
        assert dead_ends == 0 and feasible >= 1 and answers
        for assignment, q in answers:
            assert robot.violations(q, contacts, assignment, MU, tol=1e-6) == []


def test_every_value_of_every_level_has_a_completion():
    """Walk whole subtrees at R = 4 (the SCARA, two contact sets): no value without a verified completion."""
    robot = example_robot('scara')
    ik = robot.partial_ik(MU)
    m = len(robot.joints)
    for contacts, _q in random_contact_sets(robot, 2, seed=12, friction=MU):
        aik = ik.for_contacts(contacts).assignments([(0, 1, 2)])[0]
        assert aik.feasible()
        stack, leaves = [()], 0
        while stack:
            prefix = stack.pop()
            if len(prefix) == m:
                q = aik.solution(prefix)
                assert robot.violations(q, contacts, (0, 1, 2), MU, tol=1e-9) == []
                leaves += 1
                continue
            values = aik.domain(prefix).discretize(4)
            assert len(values), f'dead end below {prefix}'
            for v in values:
                done = aik.completions(prefix + (float(v),))
                assert len(done), f'no completion for {prefix + (float(v),)}'
                at = done[:, ik_order(robot)[:len(prefix) + 1]]
                np.testing.assert_allclose(at, np.broadcast_to(prefix + (float(v),), at.shape), atol=1e-5)
                stack.append(prefix + (float(v),))
        assert leaves >= 4


def ik_order(robot):
    return [robot.index(n) for n in robot.hierarchy]


def test_panda_levels_are_single_range_range_then_finite():
    """Two redundant degrees of freedom: joint 7 ranges, joint 6 ranges (or a window thinner than a scan step)."""
    robot = example_robot('panda')
    ik = robot.partial_ik(MU)
    ranged = 0
    # open grippers (a nearly closed one makes the direction of the grasp ill-defined)
    for contacts, q_true in [(c, q) for c, q in random_contact_sets(robot, 8, seed=13, friction=MU) if q[-1] > 0.01]:
        aik = ik.for_contacts(contacts).assignments([(0, 1)])[0]
        finger = aik.domain(())
        assert finger.kind is DomainKind.SINGLE  # the opening is fixed by the contacts' distance
        assert finger.values[0] == pytest.approx(q_true[robot.index('panda_finger_joint1')], abs=1e-8)
        prefix = (float(finger.values[0]),)
        kinds = []
        for _ in range(len(robot.joints) - 1):
            dom = aik.domain(prefix)
            kinds.append(dom.kind)
            if len(dom.intervals):  # the middle of the widest range
                lo, hi = max(dom.intervals, key=lambda iv: iv[1] - iv[0])
                prefix += (float(0.5 * (lo + hi)),)
            else:
                prefix += (float(dom.values[0]),)
        assert kinds[0] is DomainKind.RANGE
        ranged += kinds[1] is DomainKind.RANGE
        assert all(k in (DomainKind.SINGLE, DomainKind.FINITE) for k in kinds[2:])  # the other five are fixed
        assert robot.violations(aik.solution(prefix), contacts, (0, 1), MU) == []
    assert ranged >= 3


def test_seeds_start_the_searches():
    robot = example_robot('ur5_allegro')
    contacts, q_true = random_contact_sets(robot, 1, seed=14, friction=MU)[0]
    ik = robot.partial_ik(MU)
    seeded = ik.seeded(q_true[None])
    assert seeded.bounds is ik.bounds and seeded.seeds.shape == (1, 22)
    for ctx in (seeded.for_contacts(contacts), ik.for_contacts(contacts, seeds=q_true)):
        root = ctx.assignments([(0, 1, 2, 3)])[0].completions(())
        assert np.min(np.abs(root - q_true).max(axis=1)) < 1e-9  # the seed itself is a completion
    with pytest.raises(InvalidParameterError, match='seeds must be finite joint vectors of 22 values'):
        ik.for_contacts(contacts, seeds=np.zeros((2, 5)))


def test_far_contacts_are_ruled_out_by_reach():
    robot = example_robot('panda')
    contacts, _q = random_contact_sets(robot, 1, seed=15, friction=MU)[0]
    far = ContactSet.create(contacts.points + [3.0, 0.0, 0.0], contacts.normals, spatial=True)
    ctx = robot.partial_ik(MU).for_contacts(far)
    aiks = ctx.assignments([(0, 1), (1, 0)])
    assert not any(a.feasible() for a in aiks) and all(a.refusal.test == 'reach' for a in aiks)
    reason = ctx.infeasible_reason()
    assert 'no finger assignment of the 2 is feasible' in reason and '2 by reach' in reason
    assert ctx.evaluations == 0  # no numeric work at all


def test_a_too_wide_grasp_is_ruled_out_by_the_workspace_and_a_bad_one_by_friction():
    robot = example_robot('panda')
    ik = robot.partial_ik(MU)
    centre = np.array([0.5, 0.0, 0.4])
    wide = ContactSet.create([centre - [0, 0.1, 0], centre + [0, 0.1, 0]], [[0, -1, 0], [0, 1, 0]], spatial=True)
    assert 'by finger workspace' in ik.for_contacts(wide).infeasible_reason()
    slanted = ContactSet.create([centre - [0, 0.02, 0], centre + [0, 0.02, 0]], [[0, -1, 0], [1, 0, 0]], spatial=True)
    reason = ik.for_contacts(slanted).infeasible_reason()
    assert 'by friction cones' in reason, reason


def test_a_planar_contact_set_is_taken_at_z_zero():
    robot = example_robot('scara')
    contacts, _q = random_contact_sets(robot, 1, seed=16, friction=MU)[0]
    in_plane = contacts.normals[:, :2]
    planar = ContactSet.create(contacts.points[:, :2], in_plane)
    spatial = ContactSet.create(contacts.points, np.pad(in_plane, ((0, 0), (0, 1))), spatial=True)
    ik = robot.partial_ik(MU)
    a = ik.for_contacts(spatial).assignments([(0, 1, 2)])[0].domain(())
    b = ik.for_contacts(planar).assignments([(0, 1, 2)])[0].domain(())
    np.testing.assert_allclose(a.intervals, b.intervals, atol=1e-12)


def test_bad_requests_are_refused():
    robot = example_robot('scara')
    contacts, _q = random_contact_sets(robot, 1, seed=17, friction=MU)[0]
    ik = robot.partial_ik(MU)
    with pytest.raises(InvalidContactsError, match='give exactly 3 contact points'):
        ik.for_contacts(ContactSet.create(contacts.points[:2], contacts.normals[:2], spatial=True))
    ctx = ik.for_contacts(contacts)
    with pytest.raises(InvalidContactsError, match='permutation of 0..2'):
        ctx.assignment((0, 0, 1))
    aik = ctx.assignments([(0, 1, 2)])[0]
    with pytest.raises(InvalidParameterError, match='already fixes every joint'):
        aik.domain(tuple(range(7)))
    with pytest.raises(InvalidParameterError, match='needs all 7'):
        aik.solution((0.1,))
    with pytest.raises(InvalidParameterError, match='friction coefficient'):
        NumericPartialIK(robot, -1.0)
    assert robot.partial_ik(MU) is ik  # made once per friction
