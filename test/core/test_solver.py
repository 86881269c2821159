"""The tree and its search (issue 3): self-consistency, modes, determinism, failures, bad input."""

import json
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.core.tree import IKTree
from grasp_ik_ros.errors import GraspIKError, InvalidContactsError, InvalidParameterError
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.robots.scara.partial_ik import PlanarHandIK

ROBOT = RobotModel.from_urdf()


def random_examples(count, seed=0, parallel_every=4):
    """Examples from random reachable configurations (contacts recorded in shuffled order)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        q = rng.uniform(ROBOT.lower, ROBOT.upper)
        q[4:] = rng.uniform(0.01, 0.10, 3)
        if len(out) % parallel_every == 0:
            q[3] = 0.0
        k = ROBOT.fk(q)
        pts = k.tips
        gaps = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(3)
        if gaps.min() < 0.01:
            continue
        order = rng.permutation(3)  # contact j is the tip of finger order[j]
        cs = ContactSet.create(pts[order], -k.directions[order], com=pts.mean(axis=0))
        assignment = tuple(int(np.flatnonzero(order == i)[0]) for i in range(3))
        src = ExampleSource(f'synthetic:{len(out)}', object_class='parallel' if q[3] == 0 else 'spread')
        out.append(Example(cs, assignment, ROBOT.as_dict(q), src))
    return out


EXAMPLES = random_examples(40)
DB = ExampleDatabase(EXAMPLES, joint_names=ROBOT.joint_names)


@pytest.fixture(scope='module')
def solvers():
    return {mode: GraspSolver(ROBOT, DB, SolverParams(mode=mode)) for mode in ('heuristic', 'hybrid', 'full')}


@pytest.mark.parametrize('mode', ['heuristic', 'hybrid', 'full'])
def test_self_consistency(solvers, mode):
    """Solving an example's own contacts returns its assignment and joints (within a step)."""
    solver = solvers[mode]
    step = (ROBOT.upper[3] - ROBOT.lower[3]) / (solver.params.resolution - 1)
    for ex in EXAMPLES[:12]:
        res = solver.solve(ex.contacts)
        assert res.success, res.reason
        assert res.assignment == ex.assignment
        assert res.example['id'] == ex.source.id
        q = np.array(res.positions)
        q_ex = ex.joint_vector(ROBOT.joint_names)
        assert abs(q[3] - q_ex[3]) <= step + 1e-9
        assert np.sign(q[1]) == np.sign(q_ex[1]) or abs(q_ex[1]) < 1e-3  # same elbow posture
        if q_ex[3] == 0.0:  # parallel grasp: the slide range is discretized, the rest follows
            assert q[3] == 0.0
        else:
            assert np.max(np.abs(q - q_ex)) < 0.2
        assert res.max_error < 1e-9
        assert not ROBOT.violations(q, ex.contacts, res.assignment, tol=1e-9)


def test_modes_ordering_and_full_is_optimal(solvers):
    """Total cost: full <= hybrid <= heuristic on the same queries (same cost function)."""
    rng = np.random.default_rng(5)
    queries = random_examples(10, seed=99)
    agree = 0
    for ex in queries:
        cs = ex.contacts.permuted(rng.permutation(3))
        costs = {m: solvers[m].solve(cs) for m in solvers}
        assert all(r.success for r in costs.values())
        assert costs['full'].cost <= costs['hybrid'].cost + 1e-12
        assert costs['hybrid'].cost <= costs['heuristic'].cost + 1e-12
        agree += costs['hybrid'].assignment == costs['full'].assignment
    assert agree >= 5


def test_deterministic_and_order_free(solvers):
    """Same input, same answer; permuting the query's contacts permutes the assignment alike."""
    solver = solvers['hybrid']
    ex = random_examples(1, seed=7)[0]
    a = solver.solve(ex.contacts)
    b = solver.solve(ex.contacts)
    assert a.assignment == b.assignment and a.positions == b.positions and a.cost == b.cost
    perm = np.array([2, 0, 1])
    c = solver.solve(ex.contacts.permuted(perm))
    # contact j of the permuted set is contact perm[j] of the original
    assert tuple(int(perm[j]) for j in c.assignment) == a.assignment
    assert np.allclose(c.positions, a.positions, atol=1e-9)


def test_lazy_tree_generates_far_fewer_nodes_than_full():
    ex = EXAMPLES[1]
    ik = PlanarHandIK(ROBOT)
    full = IKTree(ik, ex.contacts, 20)
    stats = full.build_full()
    leaves = list(full.leaves())
    assert stats.leaves == len(leaves) > 0
    for leaf in leaves[:50]:
        q = full.solution(leaf)
        assert not ROBOT.violations(q, ex.contacts, leaf.assignment, tol=1e-9)
    res = GraspSolver(ROBOT, DB, SolverParams(mode='heuristic')).solve(ex.contacts)
    assert res.stats['nodes'] < stats.nodes
    # a heuristic descent expands one node per joint level: at most one node's children each
    assert res.stats['nodes_per_level'][-1] <= 2


def test_hybrid_stats_and_summary(solvers):
    res = solvers['hybrid'].solve(EXAMPLES[2].contacts)
    d = res.to_dict()
    for key in ('success', 'reason', 'assignment', 'joints', 'fingertips', 'max_error', 'cost', 'example', 'stats'):
        assert key in d
    assert d['stats']['ik_calls'] > 0 and d['stats']['time_ms'] > 0
    assert len(d['stats']['nodes_per_level']) == len(d['stats']['level_names']) == 2 + 7
    json.dumps(d)
    assert 'solved' in res.summary() and 'finger_1->contact' in res.summary()


def test_k_best_distinct(solvers):
    solver = solvers['hybrid'].with_params(k_best=4)
    res = solver.solve(EXAMPLES[3].contacts)
    assert res.success
    keys = {(tuple(a['assignment']), a['posture']) for a in res.alternatives}
    assert len(keys) == len(res.alternatives)
    assert (tuple(res.assignment), 'elbow_up' if res.positions[1] < 0 else 'elbow_down') not in keys
    for alt in res.alternatives:
        q = ROBOT.vector(alt['joints'])
        assert not ROBOT.violations(q, EXAMPLES[3].contacts, alt['assignment'], tol=1e-6)
        assert alt['cost'] >= res.cost


def test_cold_start_without_examples_answers_towards_the_home_posture():
    res = GraspSolver(ROBOT, None).solve(EXAMPLES[0].contacts)
    assert res.success and res.stats['cold_start'] and res.example['id'] == 'home'
    assert any('cold start' in note for note in res.stats['notes'])
    assert not ROBOT.violations(res.positions, EXAMPLES[0].contacts, res.assignment, tol=1e-9)
    # the home posture decides: moved onto another solution (another posture), the answer follows it
    alts = GraspSolver(ROBOT, None).solve(EXAMPLES[0].contacts, k_best=4).alternatives
    other = next(a for a in alts if a['posture'] != ROBOT.posture(res.positions))
    robot = replace(ROBOT)
    object.__setattr__(robot, 'home', lambda: robot.vector(other['joints']))
    moved = GraspSolver(robot, None).solve(EXAMPLES[0].contacts)
    assert moved.success and ROBOT.posture(moved.positions) == other['posture']


def test_t_larger_than_the_database_is_clamped_and_said():
    small = ExampleDatabase(EXAMPLES[:3], joint_names=ROBOT.joint_names)
    res = GraspSolver(ROBOT, small).solve(EXAMPLES[0].contacts, examples_count=40)
    assert res.success and res.stats['T'] == 3
    assert any('used T = 3' in note for note in res.stats['notes'])


def test_failure_reasons():
    solver = GraspSolver(ROBOT, DB)
    far = ContactSet.create([[2.0, 0, 0], [2.05, 0.0, 0], [2.0, 0.05, 0]], [[1, 0, 0], [0, 1, 0], [-1, 0, 0]])
    res = solver.solve(far)
    assert not res.success and 'out of reach' in res.reason
    same = ContactSet.create([[0.5, 0, 0], [0.52, 0.0, 0], [0.5, 0.02, 0]], [[1, 0, 0], [1, 0, 0], [1, 0, 0]])
    res = solver.solve(same)
    assert not res.success and 'friction' in res.reason


@pytest.mark.parametrize('bad', [
    {'alpha': 1.5}, {'alpha': -0.1}, {'alpha': float('nan')}, {'resolution': 1}, {'resolution': 2.5},
    {'examples_count': 0}, {'mode': 'greedy'}, {'friction': -1}, {'k_best': 0},
])
def test_bad_parameters(bad):
    with pytest.raises(InvalidParameterError) as err:
        SolverParams(**bad).validated()
    assert str(err.value)
    with pytest.raises(InvalidParameterError):
        GraspSolver(ROBOT, DB).solve(EXAMPLES[0].contacts, **bad)


def test_bad_contacts_and_database():
    solver = GraspSolver(ROBOT, DB)
    two = ContactSet.create([[0.5, 0, 0], [0.52, 0.0, 0]], [[1, 0, 0], [0, 1, 0]])
    with pytest.raises(InvalidContactsError, match='3 fingers'):
        solver.solve(two)
    other = ContactSet.create(EXAMPLES[0].contacts.points, EXAMPLES[0].contacts.normals, frame_id='camera')
    with pytest.raises(InvalidContactsError, match='base frame'):
        solver.solve(other)
    with pytest.raises(GraspIKError):
        ContactSet.create([[np.nan, 0, 0], [0.52, 0.0, 0], [0.5, 0.1, 0]], [[1, 0, 0]] * 3)
    renamed = [Example(e.contacts, e.assignment, {f'x_{k}': v for k, v in e.joints.items()}, e.source)
               for e in EXAMPLES[:3]]
    with pytest.raises(GraspIKError):
        GraspSolver(ROBOT, ExampleDatabase(renamed, joint_names=[f'x_{n}' for n in ROBOT.joint_names]))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.floats(-0.75, 0.75), st.floats(-0.75, 0.75), st.floats(-math.pi, math.pi)),
                min_size=3, max_size=3))
def test_property_valid_or_reasoned_failure(raw):
    """Random contact sets: a FK-valid answer or a failure with a reason, never an exception."""
    pts = np.array([[x, y] for x, y, _ in raw])
    nrm = np.array([[math.cos(a), math.sin(a)] for _, _, a in raw])
    try:
        cs = ContactSet.create(pts, nrm)
    except InvalidContactsError:
        return  # coincident points: refused at construction with a reason
    res = GraspSolver(ROBOT, DB).solve(cs)
    if res.success:
        assert not ROBOT.violations(res.positions, cs, res.assignment, tol=1e-6)
    else:
        assert res.reason


def test_property_near_feasible_queries():
    """Perturbed example contact sets: valid answers whenever the solver claims success."""
    rng = np.random.default_rng(11)
    solver = GraspSolver(ROBOT, DB)
    for ex in random_examples(15, seed=3):
        pts = ex.contacts.points + rng.normal(0, 0.003, (3, 2))
        cs = ContactSet.create(pts, ex.contacts.normals)
        res = solver.solve(cs)
        if res.success:
            assert not ROBOT.violations(res.positions, cs, res.assignment, tol=1e-6)
        else:
            assert res.reason


def test_cli_solve_json(tmp_path):
    from grasp_ik_ros.bags import writer as bags

    bag = tmp_path / 'ex'
    bags.write_examples(bag, EXAMPLES[:10], storage='mcap')
    query = tmp_path / 'q.json'
    query.write_text(json.dumps(EXAMPLES[4].contacts.to_dict()))
    out = subprocess.run([sys.executable, '-m', 'grasp_ik_ros.cli.main', 'solve', '--examples', str(bag), '--contacts',
                          str(query), '--json', '-T', '3'], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d['success'] and d['assignment'] == list(EXAMPLES[4].assignment)
    assert set(d['joints']) == set(ROBOT.joint_names)
    bad = tmp_path / 'bad.json'
    bad.write_text('{"points": [[0, 0, 0]]}')
    out = subprocess.run([sys.executable, '-m', 'grasp_ik_ros.cli.main', 'solve', '--examples', str(bag), '--contacts',
                          str(bad)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and 'normals' in out.stderr


def test_leave_one_out_on_the_shipped_examples():
    """Each demonstrated example solved from the other 49: always FK-valid, mostly the same grasp."""
    from grasp_ik_ros.bags import reader as bags
    from grasp_ik_ros.resources import default_examples_bag

    examples = bags.load_examples(default_examples_bag(), ROBOT).examples
    assert len(examples) == 50
    same_assignment = 0
    for i, ex in enumerate(examples):
        rest = examples[:i] + examples[i + 1:]
        res = GraspSolver(ROBOT, ExampleDatabase(rest, joint_names=ROBOT.joint_names)).solve(ex.contacts)
        assert res.success, (ex.source.id, res.reason)
        assert not ROBOT.violations(res.positions, ex.contacts, res.assignment, tol=1e-6), ex.source.id
        assert res.max_error < 1e-9
        same_assignment += res.assignment == ex.assignment
    assert same_assignment >= 45
