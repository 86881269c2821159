"""The default search mode (imitate): what its numbers rest on (docs/benchmarks.md)."""

import json
from pathlib import Path

import numpy as np
import pytest

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core.config import SearchMode, SolverParams
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.solver import _consensus_posture

GOLDEN = json.loads((Path(__file__).parent / 'data' / 'golden_answers.json').read_text())
QUERIES = [ContactSet.from_dict(e['contacts']) for e in GOLDEN['held_out'][:12]]


@pytest.fixture(scope='module')
def solver():
    return load_solver()[0]


def test_imitate_is_the_default_and_the_papers_modes_stay():
    assert SolverParams().mode is SearchMode.IMITATE
    assert {m.value for m in SearchMode} == {'imitate', 'heuristic', 'hybrid', 'full'}


def test_the_consensus_is_the_closest_references_vote():
    assert _consensus_posture(['up', 'down', 'down'], np.array([0.1, 0.5, 0.6])) == 'up'  # far ones weigh little
    assert _consensus_posture(['up', 'down', 'down'], np.array([0.1, 0.11, 0.12])) == 'down'  # close ones add up
    assert _consensus_posture(['a', 'b'], np.array([0.2, 0.2])) == 'a'  # a tie goes to the nearer (first)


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


def test_the_posture_term_picks_the_consensus_posture_when_it_is_feasible(solver):
    changed = 0
    for contacts in QUERIES:
        res = solver.solve(contacts, k_best=4)
        plain = solver.solve(contacts, posture_weight=0.0)
        feasible = {solver.robot.posture(res.positions)} | {
            a['posture'] for a in res.alternatives if tuple(a['assignment']) == tuple(res.assignment)}
        if res.cost_terms.get('posture', 0.0) > 0.0:  # the answer breaks the consensus: only if it must
            assert len(feasible) == 1
        changed += plain.positions != res.positions
        assert plain.cost <= res.cost + 1e-12 or plain.positions != res.positions
    assert changed >= 1  # the term decides some answers (7 of the bench's 30)
