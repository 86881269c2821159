"""The findings of issue 12 that an in-process node shows; each test failed before the fix.

The node's handlers are called directly; the faults of real processes are in test_faults.py.
"""

from __future__ import annotations

import math
import re
import struct
import threading
import time

import numpy as np
import pytest
from conftest import NAMESPACE
from node_helpers import ROBOT, send_contacts, write_synthetic_bag
from sensor_msgs.msg import JointState

from grasp_ik_ros.bags.reader import load_examples
from grasp_ik_ros.core.contacts import MAX_CONTOUR_VERTICES, ContactSet
from grasp_ik_ros.core.database import ExampleDatabase
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.ros import demo, receivers
from grasp_ik_ros.ros.client import GraspIKClient
from grasp_ik_ros.ros.node import MAX_CONTOUR_MESSAGE_VERTICES
from grasp_ik_ros.ros.running import NodeRunner
from grasp_ik_ros.ros.teaching import extended

pytestmark = pytest.mark.ros


def _with_contour(data):
    return next(q for _, q in data['queries'] if q.contour is not None)


def _joint_state(joints: dict) -> JointState:
    return JointState(name=list(joints), position=[float(v) for v in joints.values()])


def _teach(node, example, sec: float) -> tuple[bool, str]:
    node.handle_joint_state(_joint_state(example.joints))
    send_contacts(node, example.contacts, sec=sec)
    return node.record_example()


def bare(query: ContactSet) -> ContactSet:
    """The contacts of a query, without its contour."""
    return ContactSet.create(query.points, query.normals)


def _dense(contour: np.ndarray, count: int) -> np.ndarray:
    """The same outline with ``count`` vertices (points along its edges)."""
    closed = np.vstack([contour, contour[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], count, endpoint=False)
    return np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], axis=1)


# ------------------------------------------------------------------------------ 1: one large contour
def test_a_large_contour_is_resampled_said_and_bounded_in_time(make_node, data):
    node = make_node(examples=str(data['bag']))
    query = _with_contour(data)
    t0 = time.perf_counter()
    send_contacts(node, bare(query), sec=10, contour=_dense(query.contour, 100_000))
    ok, message = node.solve_latest()
    took = time.perf_counter() - t0
    assert f'contour resampled from 100000 to {MAX_CONTOUR_VERTICES} vertices' in message, message
    # bounded: a quadratic step in 100 000 vertices would take minutes (the bound leaves a loaded machine room)
    assert 'contour: same stamp' in message and took < 30.0, (took, message)
    # the next set without a contour of its own does not inherit it (equal stamps only, the default)
    send_contacts(node, bare(query), sec=11)
    assert 'contour: none]' in node.solve_latest()[1]


def test_a_contour_message_beyond_the_bound_is_refused_before_it_is_decoded(make_node, data, monkeypatch):
    node = make_node(examples=str(data['bag']))
    monkeypatch.setattr(receivers, 'deserialize_message', lambda *a: pytest.fail('the message was decoded'))
    frame = b'base_link\x00'
    header = struct.pack('<4siII', b'\x00\x01\x00\x00', 12, 0, len(frame)) + frame + b'\x00\x00'
    raw = header + struct.pack('<I', MAX_CONTOUR_MESSAGE_VERTICES + 1)  # the vertices themselves never read
    node._receive_contour(raw)
    monkeypatch.undo()
    send_contacts(node, bare(_with_contour(data)), sec=12)
    ok, message = node.solve_latest()  # the contour is ignored with the reason, the contacts solved alone (issue 24)
    assert 'contour: same stamp, ignored (it was refused: it has' in message, message
    assert f'{MAX_CONTOUR_MESSAGE_VERTICES + 1} vertices, more than the {MAX_CONTOUR_MESSAGE_VERTICES}' in message


def test_parameters_and_other_services_answer_during_a_long_solve(make_node, data, monkeypatch):
    node = make_node(examples=str(data['bag']))
    started = threading.Event()
    real_solve = GraspSolver.solve

    def slow_solve(self, contacts, **kw):
        started.set()
        deadline = time.perf_counter() + 1.0
        while time.perf_counter() < deadline:  # busy, as a long solve is (it holds the GIL most of the time)
            sum(range(1000))
        return real_solve(self, contacts, **kw)

    monkeypatch.setattr(GraspSolver, 'solve', slow_solve)
    runner = NodeRunner(node)
    spinning = threading.Thread(target=runner.spin, daemon=True)
    spinning.start()
    client = GraspIKClient(node_name=f'/{NAMESPACE}/grasp_ik_node', contacts_topic=f'/{NAMESPACE}/contact_points',
                           contour_topic=f'/{NAMESPACE}/object_contour',
                           joint_states_topic=f'/{NAMESPACE}/joint_states', client_name='test_long_solve_client',
                           subscribe_outputs=False)
    try:
        assert client.wait_ready(20.0)
        client.publish(data['queries'][0][1], contour=False)
        client.spin_for(0.2)
        solving = client.cli_solve.call_async(client.cli_solve.srv_type.Request())
        assert client.spin_until(started.is_set, 5.0)
        t0 = time.perf_counter()
        assert client.get_parameters('search_mode', timeout=5.0) == {'search_mode': 'imitate'}
        record = client.call(client.cli_record, timeout=5.0)
        answered = time.perf_counter() - t0
        assert record is not None and not record.success and 'no joint state' in record.message
        assert not solving.done() and answered < 1.0, answered
        assert client.spin_until(solving.done, 10.0) and solving.result().success
    finally:
        client.close()
        runner.stop()
        spinning.join(5.0)


# ------------------------------------------------------------------------------ 3, 4: contours
def test_a_contour_away_from_the_contacts_or_crossing_itself_is_not_used(make_node, data):
    # issue 24: ignored with the reason, the contacts solved alone (as an unusable shape is)
    node = make_node(examples=str(data['bag']))
    contacts = bare(data['queries'][0][1])
    send_contacts(node, contacts, sec=19)
    alone = _untimed(node.solve_latest()[1])
    far = contacts.points.mean(axis=0) + np.array([1.5, 0.0]) + 0.05 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    send_contacts(node, contacts, sec=20, contour=far)
    ok, message = node.solve_latest()
    assert 'contour: same stamp, ignored (it does not fit the contacts: contact' in message, message
    assert 'from the contour (at most 0.005 m)' in message
    bow_tie = contacts.points.mean(axis=0) + 0.1 * np.array([[-1, -1], [1, 1], [1, -1], [-1, 1]])
    send_contacts(node, contacts, sec=21, contour=bow_tie)
    ok, crossing = node.solve_latest()
    assert 'contour: same stamp, ignored (it was refused:' in crossing and 'cross' in crossing, crossing
    for answer in (message, crossing):  # the same answer as the contacts without a contour
        assert _untimed(answer) == alone, (answer, alone)


def _untimed(message: str) -> str:
    """The answer of a solve message: its assignment (or failure) and posture, not the times or the notes."""
    posture = re.search(r'posture (\S+) \[', message)
    return f'{message.split(";")[0]}; posture {posture.group(1) if posture else None}'


def test_a_refused_contour_is_never_replaced_by_an_older_one(make_node, data):
    node = make_node(examples=str(data['bag']), contour_max_age=100.0)
    query = _with_contour(data)
    send_contacts(node, bare(query), sec=30, contour=query.contour)
    assert 'contour: same stamp' in node.solve_latest()[1]
    bad = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])  # no area
    send_contacts(node, bare(query), sec=31, contour=bad)
    ok, message = node.solve_latest()
    assert 'contour: same stamp, ignored (it was refused' in message and 'latest (stamp 30' not in message
    send_contacts(node, bare(query), sec=32)  # no contour of its own: the latest was refused
    ok, message = node.solve_latest()
    assert 'contour: latest (stamp 31.000000000), ignored (it was refused' in message, message
    node.set_parameters([_parameter('contour_max_age', 0.0)])  # the default: equal stamps only
    send_contacts(node, bare(query), sec=33)
    assert node.solve_latest()[1].endswith('contour: none]')


def _parameter(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value)


# ------------------------------------------------------------------------------ 5: stale joint states
def test_a_refused_or_old_joint_state_is_not_recorded(make_node, data, tmp_path):
    node = make_node(examples=str(data['bag']), joint_state_max_age=0.3)
    example = demo.synthetic_examples(ROBOT, 1, seed=77)[0]
    node.handle_joint_state(_joint_state(example.joints))
    send_contacts(node, example.contacts, sec=40)
    nan = dict(example.joints, elbow=math.nan)
    node.handle_joint_state(_joint_state(nan))
    ok, message = node.record_example()
    assert not ok and 'the latest joint state was refused' in message and 'NaN' in message
    node.handle_joint_state(_joint_state(example.joints))
    time.sleep(0.35)
    ok, message = node.record_example()
    assert not ok and 's old (joint_state_max_age 0.3 s)' in message
    node.handle_joint_state(_joint_state(example.joints))
    ok, message = node.record_example()
    assert ok, message


# ------------------------------------------------------------------------------ 6: T beyond the examples
def test_examples_count_beyond_the_examples_is_clamped_and_said(make_node, data, tmp_path):
    small = write_synthetic_bag(tmp_path / 'three', count=3, seed=5)
    node = make_node(examples=str(small), examples_count=40)
    ok, message = node.reload_examples()
    assert ok and 'examples_count T = 40 is larger than the 3 examples loaded: solves use T = 3' in message
    send_contacts(node, data['queries'][0][1], sec=50)
    ok, message = node.solve_latest()
    assert 'note: T (examples_count) = 40 is larger than the 3 examples loaded: used T = 3' in message, message
    # a reload to a smaller bag while T is large keeps answering, and says so
    node = make_node(examples=str(data['bag']), examples_count=40)
    node.set_parameters([_parameter('examples', str(small))])
    ok, message = node.reload_examples()
    assert ok and 'solves use T = 3' in message
    send_contacts(node, data['queries'][1][1], sec=51)
    assert 'used T = 3' in node.solve_latest()[1]


# ------------------------------------------------------------------------------ 7: two sets, one stamp
def test_two_contact_sets_with_one_stamp_can_both_be_taught(make_node, data, tmp_path):
    teach = tmp_path / 'teach'
    node = make_node(examples=str(data['bag']), teach_folder=str(teach))
    first, second = demo.synthetic_examples(ROBOT, 2, seed=78)
    assert _teach(node, first, sec=60)[0]
    ok, message = _teach(node, second, sec=60)
    assert ok and 'stamp moved by 1 µs: another example of this session has its stamp' in message, message
    node.close()
    examples = load_examples(teach, ROBOT).examples
    assert len(examples) == 2 and examples[1].source.stamp - examples[0].source.stamp == pytest.approx(1e-6, abs=3e-7)


# ------------------------------------------------------------------------------ 10: records do not slow down
def test_each_record_costs_the_same_and_extends_the_database(make_node, data, tmp_path, monkeypatch):
    """A record computes the new example's features only (the database is extended, never rebuilt).

    Counted, not timed: the features evaluated per record stay one example's, whatever the database's size.
    """
    import grasp_ik_ros.core.database as database_module
    import grasp_ik_ros.ros.teaching as teaching_module

    node = make_node(examples=str(data['bag']), teach_folder=str(tmp_path / 'teach'))
    loaded = len(node._database)
    examples = demo.synthetic_examples(ROBOT, 40, seed=79)
    evaluated = []
    real = database_module.evaluate
    for module in (database_module, teaching_module):  # every way to the features of a contact set
        monkeypatch.setattr(module, 'evaluate', lambda *a, **k: evaluated.append(1) or real(*a, **k))
    per_record = []
    for i, example in enumerate(examples):
        node.handle_joint_state(_joint_state(example.joints))
        send_contacts(node, example.contacts, sec=100 + i)
        before = len(evaluated)
        ok, message = node.record_example()
        assert ok, message
        per_record.append(len(evaluated) - before)
    assert min(per_record) >= 1 and max(per_record) <= 2, per_record  # one example's, not the database's
    grown = node._database
    assert len(grown) == loaded + len(examples)
    rebuilt = ExampleDatabase(grown.examples, joint_names=ROBOT.joint_names)
    query = data['queries'][2][1]
    want, got = GraspSolver(ROBOT, rebuilt).solve(query), GraspSolver(ROBOT, grown).solve(query)
    assert got.success == want.success and got.positions == want.positions


def test_the_extended_database_equals_the_rebuilt_one():
    examples = demo.synthetic_examples(ROBOT, 12, seed=80)
    grown = None
    for example in examples:
        grown = extended(grown, example, ROBOT.joint_names)
    rebuilt = ExampleDatabase(examples, joint_names=ROBOT.joint_names)
    assert np.array_equal(grown.example_local_hat, rebuilt.example_local_hat)
    assert np.array_equal(grown.example_global_hat, rebuilt.example_global_hat)
    assert np.array_equal(grown.joints, rebuilt.joints)
