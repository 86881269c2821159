"""Coherence for a stream of contact sets (core/coherence.py) and the continuous refinement (core/refine.py)."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core.coherence import CONFIRM_SETS, Coherence, Previous, close_to
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.sim.random_grasps import random_grasp


@pytest.fixture(scope='module')
def solver():
    s, _ = load_solver()
    s.prepare()
    return s


def noisy(c: ContactSet, rng, d=0.0005, deg=1.0) -> ContactSet:
    """Every point moved by ``d`` (m) in a random direction, every normal turned by ``deg`` degrees."""
    v = rng.normal(size=c.points.shape)
    pts = c.points + d * v / np.linalg.norm(v, axis=1, keepdims=True)
    a = np.radians(deg) * rng.choice([-1.0, 1.0], size=len(pts))
    n = c.normals
    turned = np.stack([np.cos(a) * n[:, 0] - np.sin(a) * n[:, 1], np.sin(a) * n[:, 0] + np.cos(a) * n[:, 1]], axis=1)
    return ContactSet.create(pts, turned, com=pts.mean(axis=0), frame_id=c.frame_id)


def grasp(solver, seed):
    return random_grasp(solver.robot, np.random.default_rng(seed))[1]


def test_close_to_compares_frame_count_points_and_normals(solver):
    c = grasp(solver, 1)
    prev = Previous(c, (0, 1, 2), 'elbow_up', np.zeros(7))
    assert close_to(prev, c, 0.005)
    assert not close_to(prev, c, 0.0), 'tolerance 0 turns coherence off'
    assert not close_to(None, c, 0.005)
    moved = ContactSet.create(c.points + [[0.006, 0.0], [0, 0], [0, 0]], c.normals, frame_id=c.frame_id)
    assert not close_to(prev, moved, 0.005) and close_to(prev, moved, 0.007)
    assert not close_to(prev, noisy(c, np.random.default_rng(0), d=0.0, deg=6.0), 0.005)
    assert close_to(prev, noisy(c, np.random.default_rng(0), d=0.0, deg=4.0), 0.005)
    other_frame = ContactSet.create(c.points, c.normals, frame_id='elsewhere')
    assert not close_to(prev, other_frame, 0.005)


def test_a_noisy_stream_keeps_one_choice_and_every_answer_is_verified(solver):
    rng = np.random.default_rng(7)
    base = grasp(solver, 3)
    coherence = Coherence(solver)
    results = [coherence.solve(noisy(base, rng)) for _ in range(40)]
    assert all(r.success for r in results)
    assert all(r.max_error <= solver.params.tolerance for r in results)
    assert {(r.assignment, solver.robot.posture(r.positions)) for r in results} == {
        (results[0].assignment, solver.robot.posture(results[0].positions))}
    assert results[0].coherence == '' and all(r.coherence == 'kept' for r in results[1:])
    assert 'kept the previous choice' in results[1].summary() and results[1].to_dict()['coherence'] == 'kept'
    # the joints move with the contacts, a little: within 0.05 rad / 5 mm of the first answer
    q0 = np.array(results[0].positions)
    assert max(float(np.max(np.abs(np.array(r.positions) - q0))) for r in results) < 0.05


def test_the_margin_keeps_another_choice_and_a_zero_margin_lets_the_cheaper_win(solver):
    c = grasp(solver, 5)
    fresh = solver.solve(c, k_best=2)
    assert fresh.success and fresh.alternatives, 'the set needs a second distinct choice'
    alt = fresh.alternatives[0]
    q = np.array([alt['joints'][n] for n in solver.robot.joint_names])
    prev = Previous(c, tuple(alt['assignment']), alt['posture'], q)
    held = solver.solve(c, previous=prev, coherence_margin=1000.0)
    assert held.success and held.coherence == 'kept'
    assert (held.assignment, solver.robot.posture(held.positions)) == (prev.assignment, prev.posture)
    free = solver.solve(c, previous=prev, coherence_margin=0.0)
    assert free.success and free.coherence == 'switched'
    assert free.assignment == fresh.assignment and np.allclose(free.positions, fresh.positions, atol=1e-9)


def test_coherence_off_is_a_plain_solve(solver):
    c = grasp(solver, 9)
    plain = solver.solve(c)
    prev = Previous(c, plain.assignment, solver.robot.posture(plain.positions), np.array(plain.positions))
    off = solver.solve(c, previous=prev, coherence_tolerance=0.0)
    assert off.coherence == '' and off.positions == plain.positions and off.assignment == plain.assignment
    tracker = Coherence(solver.with_params(coherence_tolerance=0.0))
    assert [tracker.solve(c).coherence for _ in range(2)] == ['', ''] and tracker.last is None


def test_refined_answers_cost_no_more_and_are_verified(solver):
    for seed in (11, 12, 13):
        c = grasp(solver, seed)
        grid = solver.solve(c)
        refined = solver.solve(c, refine=1)
        assert grid.success and refined.success
        assert refined.cost <= grid.cost * (1 + 1e-12)
        assert refined.max_error <= solver.params.tolerance


def test_an_answer_of_another_robot_is_never_close(solver):
    c = grasp(solver, 2)
    prev = Previous(c, (0, 1, 2), 'elbow_up', np.zeros(7), ('a', 'b'))
    assert close_to(prev, c, 0.005) and not close_to(prev, c, 0.005, joint_names=solver.robot.joint_names)
    tracker = Coherence()
    tracker.last = prev
    assert tracker.solve(c, solver=solver).coherence == ''


def test_the_last_choice_keeps_the_margin_when_its_warm_leaf_fails(solver, monkeypatch):
    # no warm leaf (its projection fails): the searched leaves of the last choice in its branch still count the margin
    from grasp_ik_ros.core.search import SearchContext

    monkeypatch.setattr(SearchContext, '_projected', lambda self, assignment, starts: None)
    c = grasp(solver, 5)
    fresh = solver.solve(c, k_best=2)
    assert fresh.success and fresh.alternatives, 'the set needs a second distinct choice'
    alt = fresh.alternatives[0]
    prev = Previous(c, tuple(alt['assignment']), alt['posture'], solver.robot.vector(alt['joints']))
    held = solver.solve(c, previous=prev, coherence_margin=1000.0)
    assert held.success and held.coherence == 'kept'
    assert (held.assignment, solver.robot.posture(held.positions)) == (prev.assignment, prev.posture)
    assert not solver.robot.violations(np.array(held.positions), c, held.assignment, solver.params.friction,
                                       solver.params.tolerance)


def test_a_leaf_of_the_last_choice_in_another_branch_is_a_switch(solver, monkeypatch):
    # the warm leaf fails: the search finds the last assignment and posture again, in the last joints' branch or not
    from grasp_ik_ros.core.coherence import BRANCH_SPAN, same_branch
    from grasp_ik_ros.core.search import SearchContext

    monkeypatch.setattr(SearchContext, '_projected', lambda self, assignment, starts: None)
    c = grasp(solver, 5)
    fresh = solver.solve(c)
    q = np.array(fresh.positions)
    spans = solver.robot.upper - solver.robot.lower
    far = q.copy()
    far[0] += 2 * BRANCH_SPAN * spans[0]  # (the last joints of another branch: its first joint a fifth of its span off)
    assert same_branch(q, q, spans) and not same_branch(far, q, spans)
    for joints, expected in ((q, 'kept'), (far, 'switched')):
        prev = Previous(c, tuple(fresh.assignment), solver.robot.posture(q), joints)
        again = solver.solve(c, previous=prev)
        assert again.success and np.allclose(again.positions, q, rtol=0, atol=1e-9 * float(np.max(spans)))
        assert again.coherence == expected


def test_the_bound_is_the_cheapest_leaf_that_passes_the_check(solver):
    from grasp_ik_ros.core.result import Candidate
    from grasp_ik_ros.core.search import SearchContext
    from grasp_ik_ros.core.solver import _References
    from grasp_ik_ros.core.tree import IKTree

    c = grasp(solver, 4)
    good = solver.solve(c)
    refs = _References.nearest(solver.database, c, solver.params.examples_count)
    ctx = SearchContext(solver, refs, solver.params, IKTree(solver.ik, c, solver.params.resolution,
                                                            seeds=refs.joints), solver.preferences(c))
    q = np.array(good.positions)
    off = q + 0.3  # its fingertips are off the contacts: it fails the check
    assert solver.robot.violations(off, c, good.assignment, solver.params.friction, solver.params.tolerance)
    cheap_bad = Candidate(good.assignment, off, 0, good.cost / 2, {})
    ok = Candidate(good.assignment, q, 0, good.cost, {})
    assert ctx._verified_bar([ok, cheap_bad]) == good.cost
    assert ctx._verified_bar([cheap_bad]) == float('inf')


def test_a_last_choice_that_no_longer_fits_falls_back_to_the_choice_before_it(solver):
    from grasp_ik_ros.core.search import SearchContext
    from grasp_ik_ros.core.solver import _References
    from grasp_ik_ros.core.tree import IKTree

    c = grasp(solver, 5)
    fresh = solver.solve(c, k_best=2)
    assert fresh.success and fresh.alternatives, 'the set needs a second distinct choice'
    alt = fresh.alternatives[0]
    q_alt = np.array([alt['joints'][n] for n in solver.robot.joint_names])
    before = Previous(c, tuple(alt['assignment']), alt['posture'], q_alt)
    nowhere = np.full(len(solver.robot.joints), np.nan)  # the last choice's joints reach nothing
    prev = Previous(c, tuple(fresh.assignment), solver.robot.posture(fresh.positions), nowhere, before=before)
    refs = _References.nearest(solver.database, c, solver.params.examples_count)
    made = []
    for p in (prev, Previous(c, prev.assignment, prev.posture, nowhere)):
        ctx = SearchContext(solver, refs, solver.params, IKTree(solver.ik, c, solver.params.resolution,
                                                                seeds=refs.joints), solver.preferences(c), p)
        ctx.tree.prepare()
        made.append(ctx._warm_start())
    assert made[1] == [], 'without a choice before, nothing'
    (leaf,) = made[0]
    assert leaf.assignment == before.assignment and not leaf.warm
    assert solver.robot.posture(leaf.q) == before.posture
    assert not solver.robot.violations(leaf.q, c, leaf.assignment, solver.params.friction, solver.params.tolerance)


def test_a_switch_waits_for_the_next_set_to_find_the_other_choice_again(solver):
    c = grasp(solver, 5)
    fresh = solver.solve(c, k_best=2)
    assert fresh.success and fresh.alternatives, 'the set needs a second distinct choice'
    alt = fresh.alternatives[0]
    q_alt = np.array([alt['joints'][n] for n in solver.robot.joint_names])
    tracker = Coherence(solver)
    tracker.last = Previous(c, tuple(alt['assignment']), alt['posture'], q_alt, tuple(solver.robot.joint_names))
    *held, second = (tracker.solve(c, coherence_margin=0.0) for _ in range(CONFIRM_SETS))
    for first in held:
        assert first.coherence == 'kept' and any('confirms' in n for n in first.stats.get('notes', []))
        assert (first.assignment, solver.robot.posture(first.positions)) == (tuple(alt['assignment']), alt['posture'])
    assert len(held) == CONFIRM_SETS - 1 >= 1 and second.coherence == 'switched'
    assert (second.assignment, solver.robot.posture(second.positions)) == (
        fresh.assignment, solver.robot.posture(fresh.positions))
    assert np.allclose(second.positions, fresh.positions, atol=1e-6)


def test_a_stream_does_not_switch_back_by_cost_to_a_choice_it_left(solver):
    c = grasp(solver, 5)
    fresh = solver.solve(c, k_best=2)
    assert fresh.success and fresh.alternatives, 'the set needs a second distinct choice'
    alt = fresh.alternatives[0]
    q_alt = np.array([alt['joints'][n] for n in solver.robot.joint_names])
    left = ((tuple(fresh.assignment), solver.robot.posture(fresh.positions)),)
    tracker = Coherence(solver)
    tracker.last = Previous(c, tuple(alt['assignment']), alt['posture'], q_alt, tuple(solver.robot.joint_names),
                            anchor=q_alt, anchor_contacts=c, database=solver.database, left=left)
    answers = [tracker.solve(c, coherence_margin=0.0) for _ in range(3)]
    assert [a.coherence for a in answers] == ['kept'] * 3
    assert {(a.assignment, solver.robot.posture(a.positions)) for a in answers} == {
        (tuple(alt['assignment']), alt['posture'])}
    assert tracker.last.seen is None and tracker.last.left == left
