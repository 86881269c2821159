"""Imitation metrics on hand-made cases, and the data sources."""

import sys
import types
from dataclasses import dataclass, field

import numpy as np
import pytest

from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.evaluation import imitation as evaluation
from grasp_ik_ros.evaluation.imitation import (
    DemonstratorSource,
    SyntheticSource,
    data_source,
    evaluate,
    make_query,
    score,
    summarize,
    sweep_examples,
    sweep_params,
)
from grasp_ik_ros.robots.scara.model import RobotModel

ROBOT = RobotModel.from_urdf()
SOURCE = SyntheticSource(ROBOT)
EXAMPLES = SOURCE.examples(25, seed=0)
DB = ExampleDatabase(EXAMPLES, joint_names=ROBOT.joint_names)


@dataclass
class Answer:
    success: bool
    assignment: tuple = None
    positions: tuple = ()
    stats: dict = field(default_factory=lambda: {'time_ms': 1.0})


def _query(i=0, seed=77):
    return SOURCE.queries(i + 1, seed=seed)[i]


def _other_elbow(q):
    """The same palm pose (so the same fingertips) with the other elbow posture."""
    arm = ROBOT.arm_ik(ROBOT.fk(q).palm)
    k = 1 if q[1] < 0 else 0
    out = q.copy()
    out[0], out[1], out[2] = arm.shoulder[k], arm.elbow[k], arm.wrist[k]
    return out


def test_make_query_maps_the_assignment_through_the_shuffle():
    ex = EXAMPLES[3]
    perm = np.array([2, 0, 1])
    shuffled = ex.contacts.permuted(perm)  # contact j of shuffled = contact perm[j] of ex
    query = make_query(ROBOT, shuffled, ex)
    for finger, c in enumerate(query.assignment):
        assert perm[c] == ex.assignment[finger]
    assert query.exists and not query.problems
    assert np.array_equal(query.q, ex.joint_vector(ROBOT.joint_names))


def test_make_query_refuses_other_contacts():
    with pytest.raises(ValueError, match='does not hold'):
        make_query(ROBOT, EXAMPLES[1].contacts, EXAMPLES[2])


def test_make_query_flags_an_invalid_demonstrator_answer():
    ex = EXAMPLES[0]
    bad = Example(ex.contacts, ex.assignment, ROBOT.as_dict(ex.joint_vector(ROBOT.joint_names) + 0.01), ex.source)
    query = make_query(ROBOT, ex.contacts, bad)
    assert not query.exists and query.problems


def test_score_of_the_demonstrator_itself_is_perfect():
    query = _query()
    rec = score(ROBOT, query, Answer(True, query.assignment, tuple(query.q)))
    assert rec['success'] and rec['exists'] and not rec['claimed_invalid']
    assert rec['assignment_match'] and rec['posture_match']
    assert rec['top_joint_error'] == 0.0 and rec['joint_distance'] == 0.0 and rec['joint_distance_raw'] == 0.0
    assert rec['fk_error'] < 1e-12 and rec['time_ms'] == 1.0
    assert rec['query_id'] == query.truth.source.id


def test_score_other_elbow_posture():
    for i in range(6):
        query = _query(i)
        q2 = _other_elbow(query.q)
        if ROBOT.within_limits(q2):
            break
    else:
        pytest.skip('no query with both elbow postures within the limits')
    rec = score(ROBOT, query, Answer(True, query.assignment, tuple(q2)))
    assert rec['success'] and rec['assignment_match'] and not rec['posture_match']
    assert rec['top_joint_error'] == pytest.approx(0.0, abs=1e-12)
    span = ROBOT.upper - ROBOT.lower
    assert rec['joint_distance'] == pytest.approx(np.sqrt(np.mean(((q2 - query.q) / span) ** 2)))
    assert rec['joint_distance_raw'] == pytest.approx(np.linalg.norm(q2 - query.q))


def test_score_failures_and_invalid_claims():
    query = _query()
    rec = score(ROBOT, query, Answer(False))
    assert not rec['success'] and rec['assignment_match'] is None and rec['joint_distance'] is None
    wrong = tuple(query.q + 0.05)
    rec = score(ROBOT, query, Answer(True, query.assignment, wrong))
    assert not rec['success'] and rec['claimed'] and rec['claimed_invalid']


def test_summarize_hand_made_records():
    base = {'claimed': True, 'time_ms': 1.0, 'object_class': ''}
    recs = [
        {**base, 'exists': True, 'success': True, 'assignment_match': True, 'posture_match': True,
         'top_joint_error': 0.0, 'joint_distance': 0.1, 'joint_distance_raw': 0.2, 'fk_error': 1e-9},
        {**base, 'exists': True, 'success': True, 'assignment_match': False, 'posture_match': True,
         'top_joint_error': 0.2, 'joint_distance': 0.3, 'joint_distance_raw': 0.4, 'fk_error': 2e-9, 'time_ms': 3.0},
        {**base, 'exists': True, 'success': False, 'claimed': False, 'assignment_match': None, 'posture_match': None,
         'top_joint_error': None, 'joint_distance': None, 'joint_distance_raw': None, 'fk_error': None},
        {**base, 'exists': False, 'success': False, 'claimed_invalid': True, 'assignment_match': None,
         'posture_match': None, 'top_joint_error': None, 'joint_distance': None, 'joint_distance_raw': None,
         'fk_error': None, 'time_ms': 5.0},
    ]
    s = summarize(recs)
    assert s['queries'] == 4 and s['exists'] == 3 and s['solved'] == 2
    assert s['success_rate'] == 0.5 and s['success_when_exists'] == pytest.approx(2 / 3)
    assert s['claimed_invalid'] == 1
    assert s['assignment_match'] == 0.5 and s['posture_match'] == 1.0
    assert s['top_joint_error_median'] == pytest.approx(0.1) and s['top_joint_error_mean'] == pytest.approx(0.1)
    assert s['joint_distance_median'] == pytest.approx(0.2) and s['fk_error_max'] == 2e-9
    assert s['time_ms_median'] == 2.0  # times 1, 3, 1, 5
    empty = summarize([])
    assert empty['queries'] == 0 and empty['success_rate'] is None and empty['time_ms_median'] is None


def test_evaluate_the_solver_on_synthetic_queries():
    queries = SOURCE.queries(4, seed=5)
    solver = GraspSolver(ROBOT, DB, SolverParams())
    ev = evaluate(ROBOT, solver.solve, queries, 'hybrid', keep_results=True)
    assert len(ev.records) == len(ev.results) == 4
    s = ev.summary
    assert s['success_when_exists'] == 1.0 and s['claimed_invalid'] == 0 and s['fk_error_max'] < 1e-6
    rows = sweep_params(ROBOT, solver, queries[:2], 'alpha', [0.0, 1.0])
    assert [r['alpha'] for r in rows] == [0.0, 1.0] and all(r['nodes_median'] > 0 for r in rows)
    rows = sweep_examples(ROBOT, EXAMPLES, [3, 10, 100], queries[:2])
    assert [r['examples'] for r in rows] == [3, 10]  # sizes above the pool are left out


def test_synthetic_source_is_deterministic_and_shuffled():
    a = SOURCE.queries(5, seed=9)
    b = SOURCE.queries(5, seed=9)
    assert all(np.array_equal(x.contacts.points, y.contacts.points) for x, y in zip(a, b))
    assert all(q.exists for q in a)
    assert any(q.assignment != (0, 1, 2) for q in a)


def test_data_source_switch(monkeypatch):
    assert isinstance(data_source(ROBOT, source='synthetic'), SyntheticSource)
    monkeypatch.setattr(evaluation, 'demonstrator_available', lambda: False)
    assert isinstance(data_source(ROBOT, source='auto'), SyntheticSource)


def test_demonstrator_source_caches(tmp_path, monkeypatch):
    """A stand-in demonstrator module: recordings are made once and then read from the cache."""
    calls = {'record': 0, 'held_out': 0}
    mod_file = tmp_path / 'fake_demonstrator.py'
    mod_file.write_text('# stand-in\n')

    class FakeDemonstrator:
        def __init__(self, robot, seed):
            self.robot = robot

        def record(self, count, seed):
            calls['record'] += 1
            return SOURCE.examples(count, seed)

        def held_out_queries(self, count, seed):
            calls['held_out'] += 1
            return [(None, q.contacts, q.truth) for q in SOURCE.queries(count, seed)]

    fake = types.ModuleType('grasp_ik_ros.sim.demonstrator')
    fake.__file__ = str(mod_file)
    fake.Demonstrator = FakeDemonstrator
    monkeypatch.setitem(sys.modules, 'grasp_ik_ros.sim.demonstrator', fake)
    for _ in range(2):
        src = DemonstratorSource(ROBOT, tmp_path)
        ex = src.examples(4, seed=1)
        qs = src.queries(3, seed=2)
        assert len(ex) == 4 and len(qs) == 3 and all(q.exists for q in qs)
    assert calls == {'record': 1, 'held_out': 1}
    mod_file.write_text('# changed demonstrator\n')
    DemonstratorSource(ROBOT, tmp_path).examples(4, seed=1)
    assert calls['record'] == 2  # a changed demonstrator is re-run


@pytest.mark.skipif(not evaluation.demonstrator_available(), reason='grasp_ik_ros.sim.demonstrator not installed')
def test_real_demonstrator_queries():
    """The demonstrator's held-out answers are valid and their assignment maps onto the shuffled contacts."""
    src = DemonstratorSource(ROBOT, None)
    queries = src.queries(4, seed=3)
    assert len(queries) == 4
    for q in queries:
        assert q.exists, q.problems
        assert q.object is not None and q.object_class
        assert q.assignment == tuple(q.truth.assignment)  # the example is given in the query's contact order
        rec = score(ROBOT, q, Answer(True, q.assignment, tuple(q.q)))
        assert rec['success'] and rec['joint_distance'] == 0.0
