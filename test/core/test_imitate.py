"""The default search mode (imitate): what its numbers rest on (docs/benchmarks.md)."""

import json
from pathlib import Path

import numpy as np
import pytest

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core.config import SearchMode, SolverParams
from grasp_ik_ros.core.contacts import ContactSet

GOLDEN = json.loads((Path(__file__).parent / 'data' / 'golden_answers.json').read_text())
QUERIES = [ContactSet.from_dict(e['contacts']) for e in GOLDEN['held_out'][:12]]


@pytest.fixture(scope='module')
def solver():
    return load_solver()[0]


def test_imitate_is_the_default_and_the_papers_modes_stay():
    assert SolverParams().mode is SearchMode.IMITATE
    assert {m.value for m in SearchMode} == {'imitate', 'heuristic', 'hybrid', 'full'}


def test_branch_and_bound_never_loses_the_best_leaf(solver):
    """k_best = 1 prunes assignments by their cost bound; searching them all gives the same answer."""
    for contacts in QUERIES:
        pruned = solver.solve(contacts)
        everything = solver.solve(contacts, k_best=6)
        assert pruned.success and everything.success
        assert pruned.assignment == everything.assignment
        np.testing.assert_allclose(pruned.positions, everything.positions, atol=1e-12)
        assert pruned.stats['assignments_checked'] <= everything.stats['assignments_checked'] == 6


def test_both_values_of_a_finite_level_are_followed(solver):
    """Both arm postures reach the leaves (the paper's hybrid follows one), so both can be compared."""
    both = 0
    for contacts in QUERIES:
        res = solver.solve(contacts, k_best=4)
        postures = {solver.robot.posture(res.positions)} | {a['posture'] for a in res.alternatives
                                                             if tuple(a['assignment']) == tuple(res.assignment)}
        both += len(postures) == 2
        hybrid = solver.solve(contacts, mode='hybrid')
        assert hybrid.stats['nodes_per_level'][-1] <= res.stats['nodes_per_level'][-1]
    assert both >= len(QUERIES) // 2


def test_the_posture_term_decides_some_answers_and_never_raises_the_cost_it_is_charged_with(solver):
    changed = 0
    for contacts in QUERIES:
        res = solver.solve(contacts, k_best=4)
        plain = solver.solve(contacts, posture_weight=0.0)
        changed += plain.positions != res.positions
        assert plain.cost <= res.cost + 1e-12 or plain.positions != res.positions
    assert changed >= 1  # the term decides some answers (7 of the bench's 30)


def test_imitate_is_the_full_searchs_optimum_with_the_posture_term(solver):
    """Every leaf the full search scores is scored the same way (all T examples), plus the discrete-choice terms.

    So the answer costs no more than the full search's answer charged with its posture's and assignment's terms.
    """
    w = solver.params.posture_weight
    for contacts in QUERIES:
        res = solver.solve(contacts)
        full = solver.solve(contacts, mode='full')
        prefs = solver.preferences(contacts)
        full_terms = w * (prefs.posture_costs([solver.robot.posture(full.positions)])[0]
                          + prefs.assignment_costs([full.assignment])[0])
        assert res.cost <= full.cost + full_terms + 1e-12


def test_a_forced_posture_is_kept_when_it_is_the_only_one(solver):
    """Leave out the one elbow_down circle: the model prefers elbow_up, but only elbow_down is feasible there."""
    from grasp_ik_ros.core.database import ExampleDatabase
    from grasp_ik_ros.core.solver import GraspSolver

    robot = solver.robot
    examples = list(solver.database.examples)
    forced = [i for i, ex in enumerate(examples) if ex.source.object_class == 'circle'
              and robot.posture(ex.joint_vector(robot.joint_names)) == 'elbow_down']
    assert len(forced) == 1
    i = forced[0]
    rest = ExampleDatabase(examples[:i] + examples[i + 1:], joint_names=robot.joint_names)
    res = GraspSolver(robot, rest, solver.params).solve(examples[i].contacts, k_best=4)
    assert res.success and robot.posture(res.positions) == 'elbow_down'
    assert res.cost_terms['posture'] > 0.0  # against the preferred posture: nothing else is feasible


def test_the_bounds_of_every_assignment_at_once_equal_one_by_one(solver):
    """The branch-and-bound order rests on every assignment's fixed terms, gathered in one go: the same numbers."""
    from grasp_ik_ros.core.robot import all_assignments
    from grasp_ik_ros.core.search import SearchContext
    from grasp_ik_ros.core.solver import _References
    from grasp_ik_ros.core.tree import IKTree

    for contacts in QUERIES[:4]:
        refs = _References.nearest(solver.database, contacts, solver.params.examples_count)
        ctx = SearchContext(solver, refs, solver.params, IKTree(solver.ik, contacts, solver.params.resolution),
                            solver.preferences(contacts))
        perms = all_assignments(solver.robot.n_fingers)
        every = ctx.every_fixed_terms(perms)
        assert every.shape == (len(perms), len(refs.joints))
        for row, assignment in zip(every, perms):
            assert np.array_equal(row, ctx.fixed_terms(assignment))  # bit for bit: the same sums


def test_the_first_levels_bound_is_below_every_leaf_and_prunes_without_changing_answers(solver, monkeypatch):
    """An assignment is skipped when its first level's values bound its leaves' costs above the best: a true bound.

    Without the discrete-choice terms (posture_weight 0), which otherwise bound most other assignments out before
    their first level is asked for.
    """
    solver = solver.with_params(posture_weight=0.0)
    from grasp_ik_ros.core.search import SearchContext
    from grasp_ik_ros.core.solver import _References
    from grasp_ik_ros.core.tree import IKTree

    queries = QUERIES + [ContactSet.from_dict(e['contacts']) for e in GOLDEN['leave_one_out']]
    checked = 0
    for contacts in queries:
        refs = _References.nearest(solver.database, contacts, solver.params.examples_count)
        tree = IKTree(solver.ik, contacts, solver.params.resolution)
        ctx = SearchContext(solver, refs, solver.params, tree, solver.preferences(contacts))
        ctx.search()  # the fixed terms of every assignment
        for assignment in tree.feasible_assignments:
            leaf = tree.assignment_leaf(assignment)
            values = [k.value for k in tree.children(leaf)]
            qs = np.concatenate(tree.assignment_ik(assignment).first_level_leaves(values, solver.params.resolution))
            costs = [c.cost for c in ctx._ranked(assignment, qs)]
            assert ctx._first_level_bound(leaf, values) <= min(costs) + 1e-12
            checked += 1
    assert checked > len(queries)  # some queries have several feasible assignments
    pruned = []
    leaves = SearchContext._first_level_leaves

    def counted(self, leaf, best=np.inf):
        out = leaves(self, leaf, best)
        pruned.append(out is not None and not len(out))
        return out

    monkeypatch.setattr(SearchContext, '_first_level_leaves', counted)
    answers = [solver.solve(c) for c in queries]
    monkeypatch.setattr(SearchContext, '_first_level_bound', lambda self, leaf, values: -np.inf)  # never prunes
    unpruned = [solver.solve(c) for c in queries]
    assert sum(pruned) > 0  # the bound pruned some assignment (counted in the first pass; none in the second)
    for a, b in zip(answers, unpruned):
        assert a.assignment == b.assignment and a.cost == b.cost
        np.testing.assert_array_equal(a.positions, b.positions)
