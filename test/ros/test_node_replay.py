"""Bag replay into the node in auto_solve mode; the node's outputs recorded to a bag and checked.

Held-out contact sets (the demonstrator's, else synthetic) are written to a rosbag2 bag with rosbags
(PoseArray on /contact_points and PolygonStamped on /object_contour, at increasing times, header
stamps = log times, as a perception recording would be), replayed in time order into a node process
started with ``auto_solve: true``, and the node's answers (JointState, assignment, status) are
recorded to a new bag with rosbags' own serializer. Read back, every answer must be FK-valid for the
contact set with its stamp and equal to what GraspSolver gives in-process for the same input.
"""

from __future__ import annotations

import json
import signal
import time
from types import SimpleNamespace

import numpy as np
import pytest
from geometry_msgs.msg import PolygonStamped, PoseArray
from node_helpers import EQUAL_TOL, ROBOT, examples_and_queries, in_process_solver, through_ros
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader, Writer
from rosbags.typesys import Stores, get_typestore

from grasp_ik_ros.ros import messages as ros_convert
from grasp_ik_ros.ros.client import GraspIKClient, NodeProcess, answered_stamp

pytestmark = pytest.mark.ros

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
NS = 10**9
CONTACTS, CONTOUR = '/contact_points', '/object_contour'
OUT_SOLUTION, OUT_ASSIGNMENT, OUT_STATUS = ('/grasp_ik_node/joint_solution', '/grasp_ik_node/assignment',
                                           '/grasp_ik_node/status')
SPACING_NS = 200_000_000  # 5 Hz: the node keeps up (a solve takes some ms)


@pytest.fixture(scope='module')
def env(tmp_path_factory):
    workdir = tmp_path_factory.mktemp('node_replay')
    bag, queries, description = examples_and_queries(workdir, queries=10, seed=11)
    params = {'examples': str(bag), 'auto_solve': True, 'contour_max_age': 1e-9}
    proc = NodeProcess(params, workdir, name='node_auto').start()
    client = GraspIKClient(client_name='test_node_replay_client')
    try:
        assert client.wait_ready(40.0, process=proc), f'node not ready:\n{proc.log()[-4000:]}'
        yield SimpleNamespace(proc=proc, client=client, bag=bag, queries=queries, description=description,
                              workdir=workdir, solver=in_process_solver(bag))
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
    """Publish the bag's messages in log-time order, at the recorded pace."""
    types = {CONTACTS: PoseArray, CONTOUR: PolygonStamped}
    publishers = {CONTACTS: client.pub_contacts, CONTOUR: client.pub_contour}
    t0_wall, t0_bag = None, None
    count = 0
    with Reader(path) as reader:
        for connection, log_ns, raw in reader.messages():
            if t0_wall is None:
                t0_wall, t0_bag = time.monotonic(), log_ns
            delay = (log_ns - t0_bag) / NS - (time.monotonic() - t0_wall)
            if delay > 0:
                client.spin_for(delay)
            publishers[connection.topic].publish(deserialize_message(bytes(raw), types[connection.topic]))
            count += connection.topic == CONTACTS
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
    """Also keep the raw status messages (to record them to the output bag)."""
    client = env.client
    if not hasattr(client, 'raw_statuses'):
        from std_msgs.msg import String

        client.raw_statuses = []
        client.node.create_subscription(String, OUT_STATUS, client.raw_statuses.append, 10)
        client.spin_for(0.5)
    return client


def _expected(env, contacts, ns):
    stamp = ros_convert.seconds_to_stamp(ns / NS)
    return env.solver.solve(through_ros(contacts, stamp, contacts.contour))


def test_replayed_bag_answers_equal_the_in_process_solver(env, raw_status_client, tmp_path):
    client = raw_status_client
    replay_bag = tmp_path / 'held_out_contacts'
    stamps = write_replay_bag(replay_bag, env.queries)
    marks = (len(client.solutions), len(client.assignments), len(client.raw_statuses))
    sent = replay(client, replay_bag)
    assert sent == len(env.queries)
    keys = set(stamps)

    def answered():
        done = {s['stamp'] for s in client.statuses if s.get('event') == 'solve'}
        return all(f'{k // NS}.{k % NS:09d}' in done for k in keys)

    assert client.spin_until(answered, 30.0), env.proc.log()[-3000:]
    client.spin_for(0.2)
    out_bag = tmp_path / 'node_outputs'
    record_outputs(client, out_bag, *marks)
    outputs = read_outputs(out_bag)
    solutions = {ros_convert.stamp_key(m.header.stamp): m for m in outputs[OUT_SOLUTION]}
    events = [json.loads(m.data) for m in outputs[OUT_STATUS]]
    solve_events = {e['stamp']: e for e in events if e.get('event') == 'solve'}
    assert len(outputs[OUT_ASSIGNMENT]) == len(outputs[OUT_SOLUTION])
    solved = 0
    for (label, contacts), ns in zip(env.queries, stamps):
        want = _expected(env, contacts, ns)
        event = solve_events[f'{ns // NS}.{ns % NS:09d}']
        assert event['source'] == 'auto_solve'
        assert event['success'] == want.success, (label, event['message'], want.reason)
        if not want.success:
            assert ns not in solutions
            continue
        solved += 1
        js = solutions[ns]
        assert list(js.name) == list(ROBOT.joint_names)
        q = np.array(js.position)
        assert np.allclose(q, want.positions, atol=EQUAL_TOL, rtol=0), label
        assert tuple(event['assignment']) == want.assignment
        cs = through_ros(contacts, ros_convert.seconds_to_stamp(ns / NS), contacts.contour)
        assert not ROBOT.violations(q, cs, want.assignment, tol=1e-6), label
    # the assignments were published in the same order as the joint states
    order = [tuple(solve_events[f'{ros_convert.stamp_key(m.header.stamp) // NS}.'
                                f'{ros_convert.stamp_key(m.header.stamp) % NS:09d}']['assignment'])
             for m in outputs[OUT_SOLUTION]]
    assert order == [tuple(int(v) for v in m.data) for m in outputs[OUT_ASSIGNMENT]]
    assert all(m.layout.dim[0].label == 'finger' for m in outputs[OUT_ASSIGNMENT])
    assert solved >= len(env.queries) // 2, env.description
    last = [e for e in events if e.get('event') == 'solve'][-1]
    assert last['counters']['dropped'] == 0  # at 5 Hz the node keeps up


def test_a_burst_drops_to_the_latest_and_counts_the_dropped(env):
    client = env.client
    assert client.spin_until(lambda: any('counters' in s for s in client.statuses), 10.0)
    before = [s for s in client.statuses if 'counters' in s][-1]['counters']
    sets = [contacts for _, contacts in env.queries] * 3
    stamps = []
    for contacts in sets:  # 1 ms apart: faster than the solver
        stamps.append(client.publish(contacts, contour=False))
        client.spin_for(0.001)
    last_text = ros_convert.format_stamp(stamps[-1])
    assert client.spin_until(lambda: any(s.get('event') == 'solve' and s['stamp'] == last_text
                                         for s in client.statuses), 30.0), 'the newest set must be solved'
    client.spin_for(0.3)
    texts = {ros_convert.format_stamp(s): (s, c) for s, c in zip(stamps, sets)}
    answered = [s for s in client.statuses if s.get('event') == 'solve' and s['stamp'] in texts]
    after = [s for s in client.statuses if 'counters' in s][-1]['counters']
    dropped = after['dropped'] - before['dropped']
    received = after['received'] - before['received']
    # DDS keeps the last 10 samples per reader: a burst may lose some before the node sees them;
    # every set the node received is either answered or counted as dropped
    print(f'\nburst: {len(sets)} sent, {received} received, {len(answered)} answered, {dropped} dropped')
    assert len(sets) // 2 <= received <= len(sets), received
    assert len(answered) + dropped == received, (len(answered), dropped, received)
    assert dropped > 0, 'a back-to-back burst should be faster than the solver'
    assert 'auto_solve: dropped the contact set' in env.proc.log()
    # every answer that was published is right for its own stamp
    by_stamp = {ros_convert.format_stamp(m.header.stamp): m for m in client.solutions}
    for event in answered:
        stamp, contacts = texts[event['stamp']]
        want = env.solver.solve(through_ros(contacts, stamp))
        assert event['success'] == want.success
        if want.success:
            assert np.allclose(np.array(by_stamp[event['stamp']].position), want.positions, atol=EQUAL_TOL, rtol=0)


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
