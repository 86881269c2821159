"""The imitate mode's joint weights, chosen on the examples (core/joint_weights.py)."""

import numpy as np
import pytest

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core.config import SearchMode
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.joint_weights import MIN_EXAMPLES, JointWeights, spread_relevance
from grasp_ik_ros.core.search import SearchContext
from grasp_ik_ros.core.solver import _References
from grasp_ik_ros.core.tree import IKTree


@pytest.fixture(scope='module')
def panda():
    from grasp_ik_ros.robots.urdf.examples import example_robot

    return load_solver(robot=example_robot('panda'))[0]


@pytest.fixture(scope='module')
def scara():
    return load_solver()[0]


def _context(solver, contacts, mode):
    s = solver.with_params(mode=mode)
    refs = _References.nearest(s.database, contacts, s.params.examples_count)
    return SearchContext(s, refs, s.params, IKTree(s.ik, contacts, s.params.resolution), s.preferences(contacts))


def test_the_choice_is_the_weighting_whose_demonstrations_are_nearest_optimal(panda, scara):
    for solver, expected in ((panda, 'spread'), (scara, 'hierarchy')):
        w = solver.joint_weights()
        assert set(w.scores) == {'hierarchy', 'spread'} and w.chosen_on == len(solver.database)
        assert w.choice == min(w.scores, key=w.scores.get) == expected, w.describe()
        hierarchy = solver.params.decay ** solver._rank
        want = hierarchy if expected == 'hierarchy' else spread_relevance(solver.database.joints, solver._spans,
                                                                          float(np.sum(hierarchy)))
        np.testing.assert_allclose(w.relevance, want, rtol=1e-12)
        # the joint term weighs as much in all as the hierarchy's: the examples share it among the joints
        np.testing.assert_allclose(np.sum(w.relevance), np.sum(hierarchy), rtol=1e-12)
    # the Panda's arm joints weigh a hundredth of its finger by the hierarchy; its examples hold them far more alike
    rel = panda.joint_weights().relevance
    assert rel.min() > 0.3 * rel.max()


def test_the_imitate_search_uses_them_and_the_papers_modes_keep_the_hierarchy(panda):
    contacts = panda.database.examples[5].contacts
    rel = panda.joint_weights().relevance
    imitate = _context(panda, contacts, SearchMode.IMITATE)
    np.testing.assert_allclose(imitate.w_j, panda.params.joint_weight * rel / panda._spans, rtol=1e-12)
    for mode in (SearchMode.HYBRID, SearchMode.HEURISTIC, SearchMode.FULL):
        ctx = _context(panda, contacts, mode)
        np.testing.assert_allclose(ctx.w_j, panda.params.decay ** panda._rank / panda._spans, rtol=1e-12)
    result = panda.solve(contacts)
    assert result.success and result.stats['joint_weights'] == 'spread'


def test_few_examples_keep_the_hierarchy_and_a_grown_database_keeps_the_choice(panda):
    db = panda.database
    hierarchy = panda.params.decay ** panda._rank
    few = ExampleDatabase(db.examples[:MIN_EXAMPLES - 1], joint_names=db.joint_names)
    w = JointWeights.fit(panda.robot, few, hierarchy, panda._spans, 5)
    assert w.choice == 'hierarchy' and w.chosen_on == 0 and np.array_equal(w.relevance, hierarchy)
    first = JointWeights.fit(panda.robot, ExampleDatabase(db.examples[:39], joint_names=db.joint_names), hierarchy,
                             panda._spans, 5)
    grown = ExampleDatabase(db.examples[:48], joint_names=db.joint_names)
    kept = JointWeights.fit(panda.robot, grown, hierarchy, panda._spans, 5, previous=first)
    assert kept.choice == first.choice and kept.chosen_on == 39 and kept.database is grown
    if kept.choice == 'spread':  # the spread itself follows the new examples
        want = spread_relevance(grown.joints, panda._spans, float(np.sum(hierarchy)))
        np.testing.assert_allclose(kept.relevance, want, rtol=1e-12)
    again = JointWeights.fit(panda.robot, db, hierarchy, panda._spans, 5, previous=first)  # 50 > 1.25 x 39
    assert again.chosen_on == len(db)


def test_a_solver_with_another_decay_does_not_share_them(panda):
    other = panda.with_params(decay=0.7)
    assert other._weights is None
    w = other.joint_weights()
    if w.choice == 'hierarchy':
        np.testing.assert_allclose(w.relevance, 0.7 ** other._rank, rtol=1e-12)
    assert panda.with_params(refine=1)._weights is panda._weights
