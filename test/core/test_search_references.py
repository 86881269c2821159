"""The imitate search's leaves started from the references' own joints (SearchContext._from_references)."""

import numpy as np
import pytest

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core.search import SearchContext
from grasp_ik_ros.core.solver import _References
from grasp_ik_ros.core.tree import IKTree
from grasp_ik_ros.sim.random_grasps import random_grasp


@pytest.fixture(scope='module')
def panda():
    from grasp_ik_ros.robots.urdf.examples import example_robot

    return load_solver(robot=example_robot('panda'))[0]


def context(solver, contacts):
    refs = _References.nearest(solver.database, contacts, solver.params.examples_count)
    return SearchContext(solver, refs, solver.params, IKTree(solver.ik, contacts, solver.params.resolution,
                                                             seeds=refs.joints), solver.preferences(contacts))


def test_the_references_completed_onto_the_contacts_are_leaves_and_the_same_each_time(panda):
    robot = panda.robot
    _q, c = random_grasp(robot, np.random.default_rng(0))
    runs = []
    for _ in range(2):
        ctx = context(panda, c)
        cands = ctx.search()
        runs.append(ctx._from_references(cands))
    assert runs[0], 'the references complete onto a reachable set'
    for leaf in runs[0]:
        tips = robot.fingertips(leaf.q).points
        err = np.max(np.linalg.norm(tips - c.points[list(leaf.assignment)], axis=1))
        assert err <= panda.params.tolerance
    assert [(a.assignment, a.cost) for a in runs[0]] == [(b.assignment, b.cost) for b in runs[1]]
    assert all(np.array_equal(a.q, b.q) for a, b in zip(*runs))


def test_the_leaves_from_the_references_make_no_answer_dearer(panda, monkeypatch):
    robot = panda.robot
    rng = np.random.default_rng(3)
    sets = [random_grasp(robot, rng)[1] for _ in range(4)]
    with_refs = [panda.solve(c) for c in sets]
    monkeypatch.setattr(SearchContext, '_from_references', lambda self, cands: [])
    without = [panda.solve(c) for c in sets]
    for c, a, b in zip(sets, with_refs, without):
        assert a.success == b.success
        if a.success:
            # (within 0.1 %: the winner is refined after it is chosen, so a cheaper unrefined leaf can refine to a
            # little less far than another would have: 0.35180 against 0.35161 on one set with the examples' weights)
            assert a.cost <= b.cost + 1e-3 * max(1.0, abs(b.cost))
            assert not robot.violations(np.array(a.positions), c, a.assignment, panda.params.friction,
                                        panda.params.tolerance)


def test_the_posture_retry_of_a_widened_search_goes_towards_the_nearest_references(panda, monkeypatch):
    """With T = 25 (a search widened after collisions) the retry descends towards RETRY_TARGETS references at most."""
    from grasp_ik_ros.core import search

    seen = []
    retry, descend = SearchContext._posture_retry, SearchContext._descend_batch

    def spy_retry(self, cands):
        seen.append([sum(p == self.posture for p in self._ref_postures) or len(self.ex_q), None])
        return retry(self, cands)

    def spy_descend(self, batch, spread):
        if spread == search.RETRY_SPREAD and seen and seen[-1][1] is None:
            seen[-1][1] = list(batch[0][2])
        return descend(self, batch, spread)

    monkeypatch.setattr(SearchContext, '_posture_retry', spy_retry)
    monkeypatch.setattr(SearchContext, '_descend_batch', spy_descend)
    rng = np.random.default_rng(0)
    for _ in range(60):
        res = panda.solve(random_grasp(panda.robot, rng)[1], examples_count=25)
        if any(targets is not None and n > search.RETRY_TARGETS for n, targets in seen):
            break
    fired = [(n, targets) for n, targets in seen if targets is not None]
    assert any(n > search.RETRY_TARGETS for n, _t in fired), f'no retry with more references to go to: {fired}'
    for n, targets in fired:
        assert len(targets) == min(n, search.RETRY_TARGETS) and targets == sorted(targets)
    assert res.success
