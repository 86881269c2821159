"""The selections the benchmark's leave-one-out and multi-assignment numbers rest on, and head-to-head counts."""

from dataclasses import dataclass, field

import numpy as np
import pytest

from grasp_ik_ros.core.config import DEFAULT_FRICTION, SolverParams
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.core.tree import IKTree
from grasp_ik_ros.evaluation.comparison import (
    answered_the_same,
    evaluate_folds,
    head_to_head,
    leave_one_out,
    multi_assignment,
)
from grasp_ik_ros.evaluation.imitation import Evaluation, SyntheticSource, evaluate
from grasp_ik_ros.robots.scara.model import RobotModel

ROBOT = RobotModel.from_urdf()
SOURCE = SyntheticSource(ROBOT)
EXAMPLES = SOURCE.examples(8, seed=3)


@dataclass
class Stats:
    feasible: int
    stats: dict = field(init=False)

    def __post_init__(self):
        self.stats = {'feasible_assignments': self.feasible}


def test_leave_one_out_never_holds_the_query_in_its_database():
    folds = leave_one_out(ROBOT, EXAMPLES, seed=0)
    assert [f.index for f in folds] == list(range(len(EXAMPLES)))
    for fold, example in zip(folds, EXAMPLES):
        ids = {ex.source.id for ex in fold.database.examples}
        assert example.source.id not in ids
        assert ids == {ex.source.id for ex in EXAMPLES} - {example.source.id}
        assert fold.query.truth is example and fold.query.exists
        # the same contacts, shuffled: the query's contact order says nothing of the answer
        assert sorted(map(tuple, fold.query.contacts.points)) == sorted(map(tuple, example.contacts.points))
    assert any(not np.array_equal(f.query.contacts.points, ex.contacts.points) for f, ex in zip(folds, EXAMPLES))


def test_leave_one_out_of_a_few_examples_keeps_all_others_in_the_database():
    folds = leave_one_out(ROBOT, EXAMPLES, count=2)
    assert [f.index for f in folds] == [0, 1] and all(len(f.database) == len(EXAMPLES) - 1 for f in folds)


def test_leave_one_out_needs_two_examples():
    with pytest.raises(ValueError, match='at least two'):
        leave_one_out(ROBOT, EXAMPLES[:1])


def test_evaluate_folds_makes_the_method_from_each_folds_database():
    folds = leave_one_out(ROBOT, EXAMPLES[:4], seed=1)
    seen = []

    def factory(database):
        seen.append(database)
        return GraspSolver(ROBOT, database, SolverParams()).solve

    ev = evaluate_folds(ROBOT, factory, folds, 'imitate', warm_up=False)
    assert [id(db) for db in seen] == [id(f.database) for f in folds]
    assert [r['query_id'] for r in ev.records] == [f.query.truth.source.id for f in folds]
    assert ev.summary['queries'] == 4 and ev.summary['success_rate'] == 1.0


def test_multi_assignment_keeps_exactly_the_queries_with_a_choice():
    queries = SOURCE.queries(5, seed=4)
    counts = iter([1, 2, 1, 3, 0])
    answers = {id(q.contacts): Stats(next(counts)) for q in queries}
    picked = multi_assignment(queries, lambda contacts: answers[id(contacts)])
    assert picked.queries == (queries[1], queries[3]) and picked.feasible == (2, 3)
    assert picked.considered == 5 and picked.minimum == 2


def test_multi_assignment_queries_really_have_two_feasible_assignments():
    """Checked against the tree itself, apart from the solver that selected them."""
    queries = SOURCE.queries(60, seed=5000)
    picked = multi_assignment(queries, GraspSolver(ROBOT, None, SolverParams(mode='hybrid')).solve)
    ik = ROBOT.partial_ik(DEFAULT_FRICTION)
    selected = {id(q) for q in picked.queries}
    assert selected, 'this seed should give at least one multi-assignment query'
    for query in queries:
        feasible = len(IKTree(ik, query.contacts, 20).feasible_assignments)
        assert (feasible >= 2) == (id(query) in selected)


def test_multi_assignment_refuses_a_search_that_prunes_assignments():
    queries = SOURCE.queries(2, seed=4)
    pruned = Stats(1)
    pruned.stats['assignments_checked'] = 2
    with pytest.raises(ValueError, match='decided 2 of the 6 assignments'):
        multi_assignment(queries, lambda contacts: pruned)


def _records(ids, **columns):
    out = []
    for i, qid in enumerate(ids):
        rec = {'query_id': qid, 'success': True, 'time_ms': 1.0, 'posture_match': True, 'assignment_match': True,
               'joint_distance': 0.1, 'top_joint_error': 0.1}
        rec.update({k: v[i] for k, v in columns.items()})
        out.append(rec)
    return out


def test_answered_the_same_refuses_other_queries():
    a = Evaluation('a', _records(['q1', 'q2']))
    assert answered_the_same({'a': a, 'b': Evaluation('b', _records(['q1', 'q2']))}) == ['q1', 'q2']
    with pytest.raises(ValueError, match="'c' answered other queries"):
        answered_the_same([a, Evaluation('c', _records(['q1', 'q3']))])
    with pytest.raises(ValueError, match='1 against 2'):
        answered_the_same([a, Evaluation('d', _records(['q1']))])


def test_head_to_head_counts_query_by_query():
    ids = ['q1', 'q2', 'q3', 'q4']
    ref = Evaluation('ref', _records(ids, posture_match=[True, False, True, True],
                                     joint_distance=[0.1, 0.3, 0.2, 0.1], time_ms=[2.0, 2.0, 2.0, 2.0]))
    other = Evaluation('other', _records(ids, posture_match=[False, True, True, None],
                                         joint_distance=[0.2, 0.1, 0.1, None], time_ms=[1.0, 3.0, 1.0, 9.0],
                                         success=[True, True, True, False]))
    h = head_to_head(ref, other)
    assert h['both_solved'] == 3 and h['only_reference_solved'] == 1 and h['only_other_solved'] == 0
    assert h['posture_only_other'] == 1 and h['posture_only_reference'] == 1
    assert h['closer'] == 2 and h['farther'] == 1 and h['closer_same_outcome'] == 1  # q3: same posture outcome
    assert h['faster'] == 2


def test_head_to_head_of_real_methods_on_the_same_queries():
    queries = SOURCE.queries(3, seed=8)
    solver = GraspSolver(ROBOT, None)
    a = evaluate(ROBOT, solver.solve, queries, 'a')
    b = evaluate(ROBOT, solver.with_params(mode='hybrid').solve, queries, 'b')
    h = head_to_head(a, b)
    assert h['queries'] == 3 and h['both_solved'] == 3
    with pytest.raises(ValueError):
        head_to_head(a, evaluate(ROBOT, solver.solve, queries[:2], 'c'))
