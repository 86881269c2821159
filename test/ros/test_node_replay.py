"""Bag replay into the node in auto_solve mode; the node's outputs recorded to a bag and checked.

Held-out contact sets (the demonstrator's, else synthetic) are written to a rosbag2 bag with rosbags
(PoseArray on /contact_points and PolygonStamped on /object_contour, at increasing times, header
stamps = log times, as a perception recording would be), replayed in time order into a node process
started with ``auto_solve: true``, and the node's answers (JointState, assignment, status) are
recorded to a new bag with rosbags' own serializer. Read back, every answer must be FK-valid for the
contact set with its stamp and equal to what GraspSolver gives in-process for the same input.

Nothing here counts on how fast DDS, the node or the scheduler are: the tests wait (spin_once loops
with generous deadlines) for the answers the node promises; the replay keeps the recorded gaps
but sends a set only once the node has answered the one before (so auto_solve has nothing to drop);
the burst runs against a node whose every solve takes SLOW_SOLVE_SECONDS (the tests' fault injection),
so the burst is faster than the solver by construction.
"""

from __future__ import annotations

import json
import os
import signal
import time
from types import SimpleNamespace

import numpy as np
import pytest
from geometry_msgs.msg import PolygonStamped, PoseArray
from node_helpers import FAULT_INJECTION, ROBOT, examples_and_queries, in_process_solver, through_ros
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader, Writer
from rosbags.typesys import Stores, get_typestore

from grasp_ik_ros import messages as ros_convert
from grasp_ik_ros.ros.client import GraspIKClient, NodeProcess, answered_stamp

pytestmark = pytest.mark.ros

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
NS = 10**9
CONTACTS, CONTOUR = '/contact_points', '/object_contour'
OUT_SOLUTION, OUT_ASSIGNMENT, OUT_STATUS = ('/grasp_ik_node/joint_solution', '/grasp_ik_node/assignment',
                                           '/grasp_ik_node/status')
SPACING_NS = 200_000_000  # 5 Hz (a solve takes some ms)
#: Generous bounds (s) of every wait: a slow, loaded machine takes longer, never a different path.
READY_TIMEOUT = 120.0
ANSWER_TIMEOUT = 60.0
#: Answers of the node and of the in-process solver agree to this relative to the answer's size: the same
#: code on the same input (bit for bit when both processes run the same source files).
ANSWER_RTOL = 1e-9
#: Each solve of the burst's node first computes this long (s): the ~30 ms burst arrives during one solve.
SLOW_SOLVE_SECONDS = 0.2


def same_answer(q, want, label):
    """The node's joint vector ``q`` is the in-process one (to ANSWER_RTOL of each value or of the largest)."""
    want = np.asarray(want, dtype=float)
    np.testing.assert_allclose(np.asarray(q, dtype=float), want, rtol=ANSWER_RTOL,
                               atol=ANSWER_RTOL * float(np.max(np.abs(want), initial=0.0)), err_msg=str(label))


def solve_event(client, text):
    """The ``solve`` status event of the contact set with stamp ``text`` that the client has, or None."""
    return next((s for s in client.statuses if s.get('event') == 'solve' and s.get('stamp') == text), None)


def latest_counters(client):
    """The counters of the latest status event the client has (every event carries them)."""
    return [s for s in client.statuses if 'counters' in s][-1]['counters']


def wait_answer(client, stamp, assignments: int) -> dict:
    """Wait for the node's whole answer to the contact set with ``stamp``.

    That is its ``solve`` event and, on success, its joint state and the assignment after the first
    ``assignments`` the client had.

    Returns:
        The ``solve`` event.
    """
    text, key = ros_convert.format_stamp(stamp), ros_convert.stamp_key(stamp)

    def arrived():
        event = solve_event(client, text)
        return event is not None and (not event['success'] or (len(client.assignments) > assignments and any(
            ros_convert.stamp_key(m.header.stamp) == key for m in client.solutions)))

    assert client.spin_until(arrived, ANSWER_TIMEOUT), f'no answer to the contact set at stamp {text}'
    return solve_event(client, text)


def prime(client, queries):
    """Solve held-out sets one by one until one succeeds and its answer is on every output of the client.

    Then the node's latched writers have matched this client's readers: an answer published after
    that is not lost (a transient-local reader that matched late gets only the latest sample before).
    """
    for _, contacts in queries:
        if wait_answer(client, client.publish(contacts), len(client.assignments))['success']:
            return
    pytest.fail('none of the held-out sets was solved')


@pytest.fixture(scope='module')
def env(tmp_path_factory):
    workdir = tmp_path_factory.mktemp('node_replay')
    bag, queries, description = examples_and_queries(workdir, queries=10, seed=11)
    # the in-process solver first: on a fresh machine this process compiles the numeric code to the disk cache
    # before the node starts, instead of the node compiling it while the test waits for it to be ready
    solver = in_process_solver(bag)
    params = {'examples': str(bag), 'auto_solve': True, 'coherence_tolerance': 0.0}  # compared with fresh solves
    proc = NodeProcess(params, workdir, name='node_auto').start()
    client = GraspIKClient(client_name='test_node_replay_client')
    try:
        assert client.wait_ready(READY_TIMEOUT, process=proc), f'node not ready:\n{proc.log()[-4000:]}'
        prime(client, queries)
        yield SimpleNamespace(proc=proc, client=client, bag=bag, queries=queries, description=description,
                              workdir=workdir, solver=solver)
    finally:
        client.close()
        code = proc.stop(signal.SIGINT)
        assert code == 0, proc.log()[-3000:]


# ------------------------------------------------------------------------------ rosbags messages
def _header(ns: int, frame: str = 'base_link'):
    sec, nanosec = divmod(ns, NS)
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=frame)


def _pose_array(contacts, ns):
    poses = []
    for p, n in zip(contacts.points, contacts.normals):
        theta = np.arctan2(n[1], n[0])
        poses.append(T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=float(p[0]), y=float(p[1]), z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=float(np.sin(theta / 2)),
                                                          w=float(np.cos(theta / 2)))))
    return T['geometry_msgs/msg/PoseArray'](header=_header(ns), poses=poses)


def _polygon(contour, ns):
    pts = [T['geometry_msgs/msg/Point32'](x=float(x), y=float(y), z=0.0) for x, y in contour]
    return T['geometry_msgs/msg/PolygonStamped'](header=_header(ns), polygon=T['geometry_msgs/msg/Polygon'](points=pts))


def _to_rosbags(msg, msgtype):
    """An rclpy output message as a rosbags message (written with rosbags' own serializer)."""
    if msgtype == 'sensor_msgs/msg/JointState':
        return T[msgtype](header=_header(ros_convert.stamp_key(msg.header.stamp), msg.header.frame_id),
                          name=list(msg.name), position=np.array(msg.position, dtype=np.float64),
                          velocity=np.array(msg.velocity, dtype=np.float64),
                          effort=np.array(msg.effort, dtype=np.float64))
    if msgtype == 'std_msgs/msg/Int32MultiArray':
        dims = [T['std_msgs/msg/MultiArrayDimension'](label=d.label, size=d.size, stride=d.stride)
                for d in msg.layout.dim]
        return T[msgtype](layout=T['std_msgs/msg/MultiArrayLayout'](dim=dims, data_offset=msg.layout.data_offset),
                          data=np.array(msg.data, dtype=np.int32))
    return T[msgtype](data=msg.data)


def write_replay_bag(path, queries, start_ns=1_000 * NS):
    """The held-out contact sets as a recording: contour then contacts, at increasing times."""
    stamps = []
    with Writer(path, version=9) as writer:
        c_contacts = writer.add_connection(CONTACTS, 'geometry_msgs/msg/PoseArray', typestore=TS)
        c_contour = writer.add_connection(CONTOUR, 'geometry_msgs/msg/PolygonStamped', typestore=TS)
        for i, (_, contacts) in enumerate(queries):
            ns = start_ns + i * SPACING_NS
            if contacts.contour is not None:
                writer.write(c_contour, ns, TS.serialize_cdr(_polygon(contacts.contour, ns),
                                                             'geometry_msgs/msg/PolygonStamped'))
            writer.write(c_contacts, ns + 1, TS.serialize_cdr(_pose_array(contacts, ns), 'geometry_msgs/msg/PoseArray'))
            stamps.append(ns)
    return stamps


def replay(client, path):
    """Publish the bag's messages in log-time order, each at least its recorded gap after the one before.

    The message after a contact set waits for the node's whole answer to that set too
    (:func:`wait_answer`): the node never holds two sets at once, however slowly it or this process
    runs, so auto_solve has none to drop, and no output has two samples in flight.
    """
    types = {CONTACTS: PoseArray, CONTOUR: PolygonStamped}
    publishers = {CONTACTS: client.pub_contacts, CONTOUR: client.pub_contour}
    last_wall = last_log = None
    pending = None  # (stamp, assignments before) of the contact set last sent, until it is answered
    count = 0
    with Reader(path) as reader:
        for connection, log_ns, raw in reader.messages():
            msg = deserialize_message(bytes(raw), types[connection.topic])
            if pending is not None:
                wait_answer(client, *pending)
                pending = None
            if last_wall is not None:
                delay = (log_ns - last_log) / NS - (time.monotonic() - last_wall)
                if delay > 0:
                    client.spin_for(delay)
            assignments = len(client.assignments)
            publishers[connection.topic].publish(msg)
            last_wall, last_log = time.monotonic(), log_ns
            if connection.topic == CONTACTS:
                count += 1
                pending = (msg.header.stamp, assignments)
    return count


def record_outputs(client, path, first_solution=0, first_assignment=0, first_status=0):
    """Write what the client received from the node to a new bag (rosbags serializer)."""
    rows = [(OUT_SOLUTION, 'sensor_msgs/msg/JointState', m) for m in client.solutions[first_solution:]]
    rows += [(OUT_ASSIGNMENT, 'std_msgs/msg/Int32MultiArray', m) for m in client.assignments[first_assignment:]]
    statuses = client.raw_statuses[first_status:]
    rows += [(OUT_STATUS, 'std_msgs/msg/String', m) for m in statuses]
    with Writer(path, version=9) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=TS)
                 for topic, msgtype in {(r[0], r[1]) for r in rows}}
        # keep the arrival order of each topic: log times increase by 1 ns per message
        for k, (topic, msgtype, msg) in enumerate(rows):
            writer.write(conns[topic], 1 + k, TS.serialize_cdr(_to_rosbags(msg, msgtype), msgtype))


def read_outputs(path):
    out = {OUT_SOLUTION: [], OUT_ASSIGNMENT: [], OUT_STATUS: []}
    with Reader(path) as reader:
        for connection, _, raw in reader.messages():
            out[connection.topic].append(TS.deserialize_cdr(raw, connection.msgtype))
    return out


@pytest.fixture
def raw_status_client(env):
    """Also keep the raw status messages (to record them to the output bag).

    The reader is transient local: the first message it gets is the node's latest event, from then on
    it gets every event (so none of the test's is lost to a reader that matched late).
    """
    client = env.client
    if not hasattr(client, 'raw_statuses'):
        from std_msgs.msg import String

        client.raw_statuses = []
        latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        client.node.create_subscription(String, OUT_STATUS, client.raw_statuses.append, latched)
        assert client.spin_until(lambda: client.raw_statuses, READY_TIMEOUT), 'the status reader did not match'
    return client


def _as_solved(event, contacts, ns):
    """The contact set as the node solved it: through its messages, with the contour when it says it paired one.

    The contour is published first, with the set's stamp, but on a topic of its own: DDS may hand it to the
    node after the contact set, which is then solved alone (``contour: none``) and must be answered so.
    """
    paired = 'contour: same stamp' in event['message']
    if contacts.contour is not None:
        assert paired or 'contour: none' in event['message'], event['message']
    return through_ros(contacts, ros_convert.seconds_to_stamp(ns / NS), contacts.contour if paired else None)


def test_replayed_bag_answers_equal_the_in_process_solver(env, raw_status_client, tmp_path):
    client = raw_status_client
    replay_bag = tmp_path / 'held_out_contacts'
    stamps = write_replay_bag(replay_bag, env.queries)
    texts = [f'{ns // NS}.{ns % NS:09d}' for ns in stamps]
    before = latest_counters(client)
    marks = (len(client.solutions), len(client.assignments), len(client.raw_statuses))
    sent = replay(client, replay_bag)
    assert sent == len(env.queries)

    def arrived():
        """Every set's solve event on both status readers, and each success's joint state and assignment."""
        events = [solve_event(client, t) for t in texts]
        if any(e is None for e in events):
            return False
        raw = {json.loads(m.data).get('stamp') for m in client.raw_statuses[marks[2]:]}
        solved = {ros_convert.stamp_key(m.header.stamp) for m in client.solutions[marks[0]:]}
        successes = [ns for ns, e in zip(stamps, events) if e['success']]
        return (set(texts) <= raw and set(successes) <= solved
                and len(client.assignments) - marks[1] >= len(successes))

    assert client.spin_until(arrived, ANSWER_TIMEOUT), env.proc.log()[-3000:]
    out_bag = tmp_path / 'node_outputs'
    record_outputs(client, out_bag, *marks)
    outputs = read_outputs(out_bag)
    solutions = {ros_convert.stamp_key(m.header.stamp): m for m in outputs[OUT_SOLUTION]}
    events = [json.loads(m.data) for m in outputs[OUT_STATUS]]
    solve_events = {e['stamp']: e for e in events if e.get('event') == 'solve'}
    assert set(solve_events) == set(texts)  # one answer per set, nothing else solved meanwhile
    assert len(outputs[OUT_ASSIGNMENT]) == len(outputs[OUT_SOLUTION])
    solved = paired = 0
    for (label, contacts), ns, text in zip(env.queries, stamps, texts):
        event = solve_events[text]
        cs = _as_solved(event, contacts, ns)
        paired += cs.contour is not None
        want = env.solver.solve(cs)
        assert event['source'] == 'auto_solve'
        assert event['success'] == want.success, (label, event['message'], want.reason)
        if not want.success:
            assert ns not in solutions
            continue
        solved += 1
        js = solutions[ns]
        assert list(js.name) == list(ROBOT.joint_names)
        q = np.array(js.position)
        same_answer(q, want.positions, (label, event['message']))
        same_answer(event['positions'], want.positions, (label, 'the status event', event['message']))
        assert tuple(event['assignment']) == want.assignment
        assert not ROBOT.violations(q, cs, want.assignment, tol=1e-6), label
    # the assignments were published in the same order as the joint states
    order = [tuple(solve_events[ros_convert.format_stamp(m.header.stamp)]['assignment'])
             for m in outputs[OUT_SOLUTION]]
    assert order == [tuple(int(v) for v in m.data) for m in outputs[OUT_ASSIGNMENT]]
    assert all(m.layout.dim[0].label == 'finger' for m in outputs[OUT_ASSIGNMENT])
    assert solved >= len(env.queries) // 2, env.description
    contoured = sum(c.contour is not None for _, c in env.queries)
    print(f'\nreplay: {len(stamps)} sets, {solved} solved, {paired} of {contoured} paired with their contour')
    assert paired > 0 or contoured == 0, 'the replay pairs contours by stamp'
    # the counters of the last set's answer: every set received and solved (or failed), none dropped
    after = solve_events[texts[-1]]['counters']
    delta = {k: after[k] - before[k] for k in ('received', 'refused', 'solved', 'failed', 'dropped')}
    assert delta == {'received': len(stamps), 'refused': 0, 'solved': solved, 'failed': len(stamps) - solved,
                     'dropped': 0}, delta


@pytest.fixture
def slow_node(env, tmp_path, ros_env):
    """A second auto_solve node on the same examples whose every solve takes SLOW_SOLVE_SECONDS more.

    It runs in a name space of its own (its inputs and outputs apart from the module's node).
    """
    pythonpath = os.pathsep.join(p for p in (str(FAULT_INJECTION), ros_env.get('PYTHONPATH')) if p)
    node_env = dict(ros_env, GRASP_IK_TEST_SOLVE_SECONDS=str(SLOW_SOLVE_SECONDS), PYTHONPATH=pythonpath)
    # the parameters on the command line: the params file names the node without the name space
    proc = NodeProcess({}, tmp_path, env=node_env, name='slow_auto',
                       extra_ros_args=['-r', '__ns:=/burst', '-p', f'examples:={env.bag}', '-p', 'auto_solve:=true']
                       ).start()
    client = GraspIKClient(node_name='/burst/grasp_ik_node', contacts_topic='/burst/contact_points',
                           contour_topic='/burst/object_contour', joint_states_topic='/burst/joint_states',
                           client_name='test_node_replay_burst_client')
    try:
        assert client.wait_ready(READY_TIMEOUT, process=proc), f'node not ready:\n{proc.log()[-4000:]}'
        assert client.spin_until(lambda: f'from {env.bag}' in proc.log(), READY_TIMEOUT), proc.log()[-3000:]
        yield proc, client
    finally:
        client.close()
        code = proc.stop(signal.SIGINT)
        assert code == 0, proc.log()[-3000:]


def test_a_burst_drops_to_the_latest_and_counts_the_dropped(env, slow_node):
    proc, client = slow_node
    assert client.spin_until(lambda: any('counters' in s for s in client.statuses), READY_TIMEOUT)
    before = latest_counters(client)
    sets = [contacts for _, contacts in env.queries] * 3
    stamps = []
    for contacts in sets:  # 1 ms apart: all of them arrive during the first solve (SLOW_SOLVE_SECONDS)
        stamps.append(client.publish(contacts, contour=False))
        client.spin_for(0.001)
    last_text = ros_convert.format_stamp(stamps[-1])
    # DDS may lose older sets of a burst before the node sees them (a reader keeps the last 10), never the
    # newest: the node answers it last, however many it received
    assert client.spin_until(lambda: solve_event(client, last_text) is not None, ANSWER_TIMEOUT), \
        f'the newest set must be solved:\n{proc.log()[-3000:]}'
    # a refused set after the burst: its event's counters are taken once the node has handled every set of
    # the burst (one input callback at a time, in order) and after the newest one's solve
    refused = ros_convert.contacts_to_pose_array(sets[0], client.next_stamp())
    refused.poses = refused.poses[:2]
    client.pub_contacts.publish(refused)
    refused_text = ros_convert.format_stamp(refused.header.stamp)
    assert client.spin_until(lambda: any(s.get('event') == 'refused' and s.get('stamp') == refused_text
                                         for s in client.statuses), ANSWER_TIMEOUT), 'the refused set'
    after = [s for s in client.statuses if s.get('event') == 'refused' and s.get('stamp') == refused_text][0]
    delta = {k: after['counters'][k] - before[k] for k in ('received', 'refused', 'solved', 'failed', 'dropped')}
    received = delta['received'] - 1  # of the burst
    texts = {ros_convert.format_stamp(s): (s, c) for s, c in zip(stamps, sets)}
    answered = [s for s in client.statuses if s.get('event') == 'solve' and s['stamp'] in texts]
    print(f'\nburst: {len(sets)} sent, {received} received, {delta["solved"] + delta["failed"]} solved '
          f'({len(answered)} answers seen), {delta["dropped"]} dropped')
    # every set the node received is answered (solved or failed) or counted as dropped
    assert 1 <= received <= len(sets) and delta['refused'] == 1, delta
    assert delta['solved'] + delta['failed'] + delta['dropped'] == received, delta
    assert delta['dropped'] > 0, 'the burst arrives while the first set is solved: the sets between are dropped'
    assert client.spin_until(lambda: 'auto_solve: dropped the contact set' in proc.log(), ANSWER_TIMEOUT)
    # the newest set is the one solved last, and its answer the latest on the latched outputs
    solves = [s for s in client.statuses if s.get('event') == 'solve']
    assert solves[-1]['stamp'] == last_text
    stamp, contacts = texts[last_text]
    want = env.solver.solve(through_ros(contacts, stamp))
    assert solves[-1]['success'] == want.success, (solves[-1]['message'], want.reason)
    if want.success:
        key = ros_convert.stamp_key(stamp)
        assert client.spin_until(lambda: client.solutions and ros_convert.stamp_key(
            client.solutions[-1].header.stamp) == key, ANSWER_TIMEOUT), 'the newest answer is the latched one'
        same_answer(client.solutions[-1].position, want.positions, 'the newest set')
    # every answer this client saw is right for its own stamp
    for event in answered:
        stamp, contacts = texts[event['stamp']]
        want = env.solver.solve(through_ros(contacts, stamp))
        assert event['success'] == want.success, (event['message'], want.reason)
        if want.success:
            same_answer(event['positions'], want.positions, event['message'])


def test_auto_solve_can_be_switched_off_at_run_time(env):
    client = env.client
    assert client.set_parameters(auto_solve=False)[0].successful
    try:
        _, contacts = env.queries[0]
        stamp = client.publish(contacts, contour=False)
        text = ros_convert.format_stamp(stamp)
        client.spin_for(0.5)
        assert not any(s.get('event') == 'solve' and s['stamp'] == text for s in client.statuses)
        answer = client.solve_contacts(contacts, contour=False)
        assert answer['response'] is not None
        assert answered_stamp(answer['response'].message) == ros_convert.stamp_key(answer['stamp'])
    finally:
        assert client.set_parameters(auto_solve=True)[0].successful
