"""The node as its own process (the console script), driven over DDS by a client in the test process.

One node process serves the whole module (started once; the tests run in file order and the last
one shuts it down with SIGINT, checks the exit status and the teaching bag, then restarts the node
on the same folders and stops it with SIGTERM). Every answer is checked by forward kinematics
against the contact set that was sent, and compared with the in-process GraspSolver on the same bag.
"""

from __future__ import annotations

import math
import signal
import time
from types import SimpleNamespace

import numpy as np
import pytest
from geometry_msgs.msg import Point32, Pose
from node_helpers import (
    EQUAL_TOL,
    ROBOT,
    corrupt_bag,
    examples_and_queries,
    in_process_solver,
    positions,
    running_node,
    through_ros,
)
from sensor_msgs.msg import JointState

from grasp_ik_ros import messages as ros_convert
from grasp_ik_ros.bags.files import find_bags
from grasp_ik_ros.bags.reader import load_examples
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.ros import demo
from grasp_ik_ros.ros.client import GraspIKClient, NodeProcess, answered_stamp, check_answer

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def env(tmp_path_factory):
    workdir = tmp_path_factory.mktemp('node_process')
    bag, queries, description = examples_and_queries(workdir, queries=8)
    teach = workdir / 'teach'
    # contour_max_age 0 (the default): equal stamps only, so a contour of one test never follows the next
    # coherence off: the answers are compared with fresh in-process solves, and the tests send the same sets again
    params = {'examples': str(bag), 'teach_folder': str(teach), 'coherence_tolerance': 0.0}
    proc = NodeProcess(params, workdir, name='node').start()
    client = GraspIKClient(client_name='test_node_process_client')
    try:
        assert client.wait_ready(40.0, process=proc), f'node not ready:\n{proc.log()[-4000:]}'
        yield SimpleNamespace(proc=proc, client=client, bag=bag, queries=queries, description=description,
                              teach=teach, params=params, workdir=workdir, solver=in_process_solver(bag),
                              examples=len(load_examples(bag, ROBOT).examples), state={})
    finally:
        client.close()
        proc.stop(signal.SIGINT)


def _last_status(client, event=None, timeout=3.0, stamp=None):
    """The latest status event (of a kind, for a stamp), waited for: events follow the service's answer."""
    def fits(s):
        return (event is None or s.get('event') == event) and (stamp is None or s.get('stamp') == stamp)

    client.spin_until(lambda: any(fits(s) for s in client.statuses), timeout)
    matching = [s for s in client.statuses if fits(s)]
    return matching[-1] if matching else None


def test_solve_before_any_contact_set(env):
    response = env.client.solve()
    assert response is not None and not response.success
    assert 'no contact set received yet on /contact_points' in response.message
    env.client.spin_for(0.2)
    assert not env.client.solutions and not env.client.assignments
    start = next(s for s in env.client.statuses if s['event'] in ('start', 'solve'))
    assert start['examples'] == env.examples


def test_answers_are_valid_by_fk_stamped_and_equal_to_the_in_process_solver(env):
    client = env.client
    solved = 0
    for label, contacts in env.queries[:6]:
        before = len(client.solutions)
        answer = client.solve_contacts(contacts, timeout=30.0)
        response = answer['response']
        assert response is not None, f'{label}: no answer'
        want = env.solver.solve(through_ros(contacts, answer['stamp'], contacts.contour))
        assert response.success == want.success, (label, response.message, want.reason)
        stamp_text = ros_convert.format_stamp(answer['stamp'])
        assert f'[stamp {stamp_text}; contour: {"same stamp" if contacts.contour is not None else "none"}]' \
            in response.message
        if not want.success:
            assert want.reason in response.message
            assert len(client.solutions) == before
            continue
        solved += 1
        assert not check_answer(ROBOT, contacts, answer), check_answer(ROBOT, contacts, answer)
        assert tuple(answer['assignment'].data) == want.assignment
        assert np.allclose(positions(answer['joint_state']), want.positions, atol=EQUAL_TOL, rtol=0)
        assert f'like example {want.example["id"]} ' in response.message and f'cost {want.cost:.4f}' in response.message
        markers = answer['markers']
        assert markers is not None and all(ros_convert.stamp_key(m.header.stamp) ==
                                           ros_convert.stamp_key(answer['stamp']) for m in markers.markers)
        status = _last_status(client, 'solve', stamp=stamp_text)
        assert status['success'] and status['stamp'] == stamp_text and status['assignment'] == list(want.assignment)
        assert status['source'] == 'service' and status['time_ms'] > 0
    assert solved >= 1, env.description
    env.state['last_stamp'] = answer['stamp']


def test_a_late_subscriber_gets_the_latched_answer(env):
    late = GraspIKClient(client_name='test_late_subscriber')
    try:
        assert late.spin_until(lambda: late.solutions and late.assignments and late.markers and late.statuses, 10.0)
        assert len(late.solutions) == 1  # depth 1: only the latest answer
        last = env.client.solutions[-1]
        assert ros_convert.stamp_key(late.solutions[0].header.stamp) == ros_convert.stamp_key(last.header.stamp)
        assert list(late.solutions[0].position) == list(last.position)
        assert list(late.assignments[0].data) == list(env.client.assignments[-1].data)
    finally:
        late.close()


def test_a_failed_solve_publishes_nothing_stale(env):
    client = env.client
    far = ContactSet.create([[3.0, 0.0], [3.0, 0.05], [3.05, 0.02]], [[1, 0], [0, 1], [-1, 0]])
    answer = client.solve_contacts(far)
    assert answer['response'] is not None and not answer['response'].success
    assert 'out of reach' in answer['response'].message
    client.spin_for(0.3)  # (a first call may have re-solved the set before, which the node had as the latest)
    before = (len(client.solutions), len(client.assignments), len(client.markers))
    again = client.solve()
    assert not again.success and answered_stamp(again.message) == ros_convert.stamp_key(answer['stamp'])
    client.spin_for(0.3)
    assert (len(client.solutions), len(client.assignments), len(client.markers)) == before
    status = _last_status(client, 'solve', stamp=ros_convert.format_stamp(answer['stamp']))
    assert not status['success'] and status['stamp'] == ros_convert.format_stamp(answer['stamp'])
    assert 'out of reach' in status['message']


def _malformed(contacts, stamp):
    def base():
        return ros_convert.contacts_to_pose_array(contacts, stamp)

    cases = []
    m = base()
    m.header.frame_id = 'camera_link'
    cases.append((m, "in frame 'camera_link', not the robot base frame 'base_link'"))
    m = base()
    m.poses = []
    cases.append((m, 'empty'))
    m = base()
    m.poses = m.poses[:2]
    cases.append((m, '2 poses but the hand has 3 fingers'))
    m = base()
    m.poses.append(Pose())
    cases.append((m, '4 poses but the hand has 3 fingers'))
    m = base()
    m.poses[1].position.y = math.nan
    cases.append((m, 'pose 1 of the contact set has a NaN'))
    m = base()
    o = m.poses[2].orientation
    o.x = o.y = o.z = o.w = 0.0
    cases.append((m, 'pose 2 of the contact set has a zero quaternion'))
    return cases


def test_bad_input_is_refused_with_the_reason_and_the_node_keeps_serving(env):
    client = env.client
    label, contacts = env.queries[0]
    for msg, needle in _malformed(contacts, client.next_stamp()):
        msg.header.stamp = client.next_stamp()
        client.pub_contacts.publish(msg)
        text = ros_convert.format_stamp(msg.header.stamp)
        assert client.spin_until(lambda t=text: any(s.get('event') == 'refused' and s.get('stamp') == t
                                                    for s in client.statuses), 5.0), needle
        refused = _last_status(client, 'refused')
        assert needle in refused['message'], refused['message']
        response = client.solve()
        assert not response.success and 'was refused' in response.message and needle in response.message
    # a bad contour is refused too (reported on ~/status), and does not break the next solve
    poly = ros_convert.contour_to_polygon(np.zeros((3, 2)), 'base_link', client.next_stamp())
    poly.polygon.points = [Point32(x=0.0, y=0.0), Point32(x=float('nan'), y=0.0), Point32(x=1.0, y=1.0)]
    client.pub_contour.publish(poly)
    assert client.spin_until(lambda: 'refused the contour' in (_last_status(client, 'refused', 0.01) or {}).get(
        'message', ''), 5.0)
    answer = client.solve_contacts(contacts, contour=False)
    assert answer['response'].success == env.solver.solve(through_ros(contacts, answer['stamp'])).success
    log = env.proc.log()
    assert 'refused the contact set' in log and 'refused the contour' in log
    assert env.proc.alive()


def test_contour_pairing_rules(env):
    client = env.client
    label, with_contour = next((label, q) for label, q in env.queries if q.contour is not None)
    contacts = ContactSet.create(with_contour.points, with_contour.normals)
    answer = client.solve_contacts(with_contour)
    message = answer['response'].message
    assert 'contour: same stamp' in message, message
    want = env.solver.solve(through_ros(contacts, answer['stamp'], with_contour.contour))
    assert answer['response'].success == want.success
    if want.success:
        assert tuple(answer['assignment'].data) == want.assignment
        assert np.allclose(positions(answer['joint_state']), want.positions, atol=EQUAL_TOL, rtol=0)
    else:
        assert want.reason in message
    contour_stamp = ros_convert.format_stamp(answer['stamp'])
    # equal stamps only (the default): a contact set without a contour of its stamp has none
    answer = client.solve_contacts(contacts, contour=False)
    assert 'contour: none' in answer['response'].message
    want = env.solver.solve(through_ros(contacts, answer['stamp']))
    assert answer['response'].success == want.success
    # the latest contour, within a positive contour_max_age
    assert client.set_parameters(contour_max_age=30.0)[0].successful
    try:
        answer = client.solve_contacts(contacts, contour=False)
        assert f'contour: latest (stamp {contour_stamp})' in answer['response'].message
    finally:
        assert client.set_parameters(contour_max_age=0.0)[0].successful


def test_parameters_over_the_ros_parameter_services(env):
    client = env.client
    results = client.set_parameters(search_mode='fast')
    assert not results[0].successful and 'one of imitate, heuristic, hybrid, full' in results[0].reason
    results = client.set_parameters(alpha=2.0)
    assert not results[0].successful and results[0].reason
    results = client.set_parameters(examples_count=env.examples + 1)
    assert not results[0].successful and f'{env.examples} examples loaded' in results[0].reason
    results = client.set_parameters(robot_description='other.urdf')  # refused, the robot kept
    assert not results[0].successful and 'other.urdf does not exist' in results[0].reason
    results = client.set_parameters(contacts_topic='other')
    assert not results[0].successful and 'read-only' in results[0].reason.lower()
    assert client.get_parameters('search_mode', 'alpha') == {'search_mode': 'imitate', 'alpha': 0.5}
    _, contacts = env.queries[2]
    results = client.set_parameters(search_mode='full', examples_count=3, alpha=0.3, resolution=10)
    assert all(r.successful for r in results), [r.reason for r in results]
    try:
        answer = client.solve_contacts(contacts)
        assert '(full)' in answer['response'].message
        want = in_process_solver(env.bag, mode='full', examples_count=3, alpha=0.3, resolution=10).solve(
            through_ros(contacts, answer['stamp'], contacts.contour))
        assert answer['response'].success == want.success
        if want.success:
            assert np.allclose(positions(answer['joint_state']), want.positions, atol=EQUAL_TOL, rtol=0), (
                answer['response'].message, want.summary(), client.get_parameters('search_mode', 'examples_count',
                                                                                  'alpha', 'resolution'))
    finally:
        results = client.set_parameters(search_mode='hybrid', examples_count=5, alpha=0.5, resolution=20)
        assert all(r.successful for r in results)


def test_reload_with_a_bad_bag_keeps_the_examples(env, tmp_path):
    client = env.client
    bad = corrupt_bag(tmp_path / 'corrupt')
    assert client.set_parameters(examples=str(bad))[0].successful
    try:
        response = client.call(client.cli_reload)
        assert not response.success
        assert f'keeping the {env.examples} examples loaded before' in response.message and str(bad) in response.message
        contacts = env.queries[0][1]
        answer = client.solve_contacts(contacts)
        assert answer['response'].success == env.solver.solve(through_ros(contacts, answer['stamp'],
                                                                          contacts.contour)).success
    finally:
        assert client.set_parameters(examples=str(env.bag))[0].successful
    response = client.call(client.cli_reload)
    assert response.success and f'loaded {env.examples} examples' in response.message
    assert _last_status(client, 'reload')['examples'] == env.examples


def _joint_state(q):
    msg = JointState(name=list(ROBOT.joint_names), position=[float(v) for v in q])
    return msg


def test_record_example_teaches_at_once(env):
    client = env.client
    taught = demo.synthetic_examples(ROBOT, 1, seed=4242, id_prefix='teach_source')[0]
    q = taught.joint_vector(ROBOT.joint_names)
    response = client.call(client.cli_record)
    # the latest contact set (from the previous tests) is not held by any joint state yet
    assert not response.success
    client.pub_joint_states.publish(_joint_state(q))
    stamp = client.publish(taught.contacts)
    key = ros_convert.stamp_key(stamp)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        response = client.call(client.cli_record)
        if response.success or not ('does not hold' in response.message or 'no joint state' in response.message):
            break
        client.spin_for(0.01)
    assert response.success, response.message
    assert 'recorded example' in response.message and f'{env.examples + 1} examples now' in response.message
    assert 'saved to' in response.message
    example_id = response.message.split("recorded example '")[1].split("'")[0]
    assert example_id.startswith('teach_')
    # the new example is used at once: solving its own contacts follows it
    response = client.solve()
    assert response.success and f'like example {example_id} ' in response.message
    assert answered_stamp(response.message) == key
    # recording the same contact set twice is refused
    response = client.call(client.cli_record)
    assert not response.success and 'already recorded' in response.message
    # contacts the hand does not hold are refused
    other = env.queries[3][1]
    client.publish(other)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:  # until the node has the new contact set (not the recorded one)
        # the joint state kept fresh (joint_state_max_age 1 s): the refusal must be about the contacts
        # (a fresh-clone CI run got 'the latest joint state is 2.07 s old' here)
        client.pub_joint_states.publish(_joint_state(q))
        client.spin_for(0.01)
        response = client.call(client.cli_record)
        if 'already recorded' not in response.message:
            break
        client.spin_for(0.01)
    assert not response.success and 'does not hold these contacts' in response.message
    env.state['taught'] = (example_id, taught)


def test_shutdown_saves_the_teaching_bag_and_the_next_start_loads_it(env):
    assert env.proc.stop(signal.SIGINT) == 0, env.proc.log()[-3000:]
    log = env.proc.log()
    assert 'saved 1 recorded example(s)' in log
    assert 'Traceback' not in log, log[-3000:]
    found = find_bags(env.teach)
    assert len(found) == 1 and found[0].name.startswith('teach_')
    example_id, taught = env.state['taught']
    report = load_examples(env.teach, ROBOT)
    assert [e.source.id for e in report.examples] == [example_id]
    assert report.examples[0].assignment == taught.assignment
    assert np.allclose(report.examples[0].joint_vector(ROBOT.joint_names), taught.joint_vector(ROBOT.joint_names))
    with running_node(env.workdir, env.params, name='node_restarted') as (proc, client):
        start = _last_status(client, 'start', 10.0)
        assert start['success'] and start['examples'] == env.examples + 1
        assert 'from the teaching folder' in start['message']
        answer = client.solve_contacts(taught.contacts)
        assert answer['response'].success and f'like example {example_id} ' in answer['response'].message
        proc.process.send_signal(signal.SIGTERM)
        assert proc.process.wait(timeout=15) == 0, proc.log()[-3000:]
        assert 'Traceback' not in proc.log()
