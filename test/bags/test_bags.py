"""rosbag2 example bags: round trip, bags written another way, bad input, nothing lost."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import (
    ASSIGNMENT,
    CONTACTS,
    CONTOUR,
    INFO,
    JOINTS,
    NS,
    assert_examples_equal,
    assignment_msg,
    example_entries,
    joint_state,
    make_example,
    make_examples,
    make_read_only,
    make_writable,
    polygon,
    pose_array,
    random_q,
    snapshot,
    storage_file,
    string_msg,
    write_raw_bag,
)

from grasp_ik_ros.bags.reader import load_examples
from grasp_ik_ros.bags.topics import TYPESTORE, BagTopics
from grasp_ik_ros.bags.writer import ExampleBagWriter, write_examples
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.errors import BagError, ExampleError, InvalidParameterError
from grasp_ik_ros.robots.scara.model import RobotModel

HERE = Path(__file__).resolve().parent
STORAGES = ['mcap', 'sqlite3']


@pytest.fixture(scope='module')
def robot():
    return RobotModel.from_urdf()


@pytest.fixture(params=STORAGES)
def storage(request):
    return request.param


def leftovers(folder: Path) -> list[str]:
    """Hidden temporary entries a writer might have left behind."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith('.'))


# ------------------------------------------------------------------------------------------ round trip
def test_round_trip_is_exact(tmp_path, robot, storage):
    examples = make_examples(robot, 8, extra={'posture': 'elbow_up', 'abduction': np.float64(0.25),
                                              'spread': np.array([1.0, 2.0]), 'unserializable': object()})
    examples.append(make_example(robot, np.random.default_rng(9), 8, stamp=12.5, contour=False))
    examples.append(make_example(robot, np.random.default_rng(10), 9, stamp=13.0, contour=False,
                                 com=[0.5, 0.1]))
    calls = []
    out = write_examples(tmp_path / 'bag', examples, storage=storage,
                         progress=lambda d, n: calls.append((d, n)))
    assert out == tmp_path / 'bag'
    assert calls == [(i + 1, len(examples)) for i in range(len(examples))]
    assert (out / 'metadata.yaml').is_file() and storage_file(out, storage).is_file()
    assert leftovers(tmp_path) == []
    report = load_examples(out, robot)
    assert report.warnings == [] and report.skipped == [] and report.bags == [out]
    assert len(report.examples) == len(examples)
    for exp, got in zip(examples, report.examples, strict=True):
        assert_examples_equal(exp, got, bag=out)
    assert report.examples[0].extra == {'posture': 'elbow_up', 'abduction': 0.25, 'spread': [1.0, 2.0]}
    assert report.examples[-1].contacts.contour is None
    # The bare storage file reads the same (rosbags supports it); ids then come from the info topic anyway.
    bare = load_examples(storage_file(out, storage), robot)
    for exp, got in zip(examples, bare.examples, strict=True):
        assert_examples_equal(exp, got)


def test_metadata_and_messages_follow_the_convention(tmp_path, robot, storage):
    """Standard types on the documented topics, one stamp per example, normal = pose x axis."""
    from rosbags.rosbag2 import Reader

    examples = make_examples(robot, 3)
    out = write_examples(tmp_path / 'bag', examples, storage=storage)
    with Reader(out) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {CONTACTS: 'geometry_msgs/msg/PoseArray', CONTOUR: 'geometry_msgs/msg/PolygonStamped',
                         JOINTS: 'sensor_msgs/msg/JointState', ASSIGNMENT: 'std_msgs/msg/Int32MultiArray',
                         INFO: 'std_msgs/msg/String'}
        msgs = [(c.topic, t, TYPESTORE.deserialize_cdr(d, c.msgtype)) for c, t, d in reader.messages()]
    meta = (out / 'metadata.yaml').read_text()
    assert 'version: 9' in meta and f'storage_identifier: {storage}' in meta
    for _, log, msg in msgs:
        if hasattr(msg, 'header'):
            assert msg.header.stamp.sec * NS + msg.header.stamp.nanosec == log
            assert msg.header.frame_id == 'base_link'
    pa = next(m for t, _, m in msgs if t == CONTACTS)
    ex = examples[0]
    for pose, p, n in zip(pa.poses, ex.contacts.points, ex.contacts.normals, strict=True):
        assert (pose.position.x, pose.position.y, pose.position.z) == (p[0], p[1], 0.0)
        q = pose.orientation
        assert q.x == 0.0 and q.y == 0.0
        x_axis = math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z)
        assert math.isclose(x_axis, math.atan2(n[1], n[0]), abs_tol=1e-12)
    arr = next(m for t, _, m in msgs if t == ASSIGNMENT)
    assert arr.data.tolist() == list(ex.assignment)
    assert (arr.layout.dim[0].label, arr.layout.dim[0].size, arr.layout.dim[0].stride) == ('finger', 3, 3)
    info = json.loads(next(m for t, _, m in msgs if t == INFO).data)
    assert (info['id'], info['object_name'], info['object_class']) == ('demo:0', 'disc_00', 'disc')


def test_hand_built_bag_of_the_convention_loads(tmp_path, robot, storage):
    """A bag built from the documented convention alone (no exact copies) loads with derived ids."""
    examples = make_examples(robot, 4)
    entries = []
    for ex in examples:
        entries += example_entries(ex, info=False)
    bag = write_raw_bag(tmp_path / 'handmade', storage, entries)
    report = load_examples(bag, robot)
    assert [e.source.id for e in report.examples] == [f'handmade:{i}' for i in range(4)]
    for exp, got in zip(examples, report.examples, strict=True):
        assert np.array_equal(exp.contacts.points, got.contacts.points)
        assert np.allclose(exp.contacts.normals, got.contacts.normals, atol=1e-12, rtol=0)
        # Point32 is float32
        assert np.allclose(exp.contacts.contour, got.contacts.contour, atol=1e-6, rtol=0)
        assert exp.assignment == got.assignment and exp.joints == got.joints
        assert got.source.stamp == exp.contacts.stamp


def test_a_recording_of_the_nodes_input_topics_loads(tmp_path, robot, storage):
    """``ros2 bag record /contact_points /object_contour /joint_states`` of a teaching session: no convention names."""
    examples = make_examples(robot, 4)
    rename = {CONTACTS: '/contact_points', CONTOUR: '/object_contour', JOINTS: '/joint_states'}
    entries = [(rename[topic], *rest) for ex in examples
               for topic, *rest in example_entries(ex, assignment=False, info=False)]
    bag = write_raw_bag(tmp_path / 'session', storage, entries)
    report = load_examples(bag, robot)
    for exp, got in zip(examples, report.examples, strict=True):
        assert np.array_equal(exp.contacts.points, got.contacts.points)
        assert np.allclose(exp.contacts.contour, got.contacts.contour, atol=1e-6, rtol=0)
        assert exp.assignment == got.assignment and exp.joints == got.joints  # (the assignment by FK)
    # a contact set while the hand was 2 cm away (its joint state the first example's): no example, the reason said
    first = examples[0]
    away = replace(first, contacts=replace(first.contacts, points=first.contacts.points + 0.02,
                                           stamp=examples[-1].contacts.stamp + 1.0))
    extra = [(rename[t], *rest) for t, *rest in example_entries(away, assignment=False, info=False, contour=False)]
    report = load_examples(write_raw_bag(tmp_path / 'away', storage, entries + extra), robot)
    assert len(report.examples) == 4 and any('does not hold these contacts' in w for w, _t in report.skipped)
    renamed = [(('/other_contacts' if topic == '/contact_points' else topic), *rest) for topic, *rest in entries]
    with pytest.raises(BagError, match='no contacts topic /grasp_examples/contacts'):
        load_examples(write_raw_bag(tmp_path / 'other', storage, renamed), robot)


def test_examples_without_stamps_get_one_second_apart(tmp_path, robot):
    rng = np.random.default_rng(3)
    examples = [make_example(robot, rng, k, stamp=None) for k in range(3)]
    report = load_examples(write_examples(tmp_path / 'bag', examples), robot)
    assert [e.contacts.stamp for e in report.examples] == [1.0, 2.0, 3.0]
    assert [e.source.stamp for e in report.examples] == [1.0, 2.0, 3.0]


# ---------------------------------------------------------------------------------- written another way
def _teleop_spec(robot, out: Path, storage: str, mode: str, contacts_topic: str, joints_topic: str):
    """Five contact sets off the joint-state grid, joint states streamed at 100 Hz, extra topics."""
    rng = np.random.default_rng(42)
    names = list(robot.joint_names)
    holds, truth, messages = [], [], []
    for k in range(5):
        t = (100 + 2 * k) * NS + 12_300_000  # x.0123 s: never on the 10 ms joint-state grid
        q = random_q(robot, rng)
        kin = robot.fk(q)
        perm = rng.permutation(robot.n_fingers)
        points, normals = kin.tips[perm], -kin.directions[perm]
        truth.append((t, q, points, normals, tuple(int(np.flatnonzero(perm == i)[0]) for i in range(3))))
        holds.append((t, q))
        messages.append({'kind': 'contacts', 'topic': contacts_topic, 'stamp': t, 'log': t + 1_100_000,
                         'points': points.tolist(), 'normals': normals.tolist(), 'frame': 'base_link'})
    # The arm holds each grasp for +-0.2 s and moves linearly in between; joint states at 100 Hz.
    order = [6, 2, 0, 4, 1, 5, 3]  # published in another order than the robot's, plus the mimic joint
    t0, t1 = 99 * NS, 110 * NS
    for ts in range(t0, t1, NS // 100):
        q = _trajectory(holds, ts)
        names_out = [names[i] for i in order] + ['finger_3_abduction']
        values = [float(q[i]) for i in order] + [-float(q[3])]
        messages.append({'kind': 'joints', 'topic': joints_topic, 'stamp': ts, 'log': ts + 400_000,
                         'names': names_out, 'positions': values})
        if ts % (NS // 10) == 0:
            messages.append({'kind': 'joints', 'topic': '/other_robot/joint_states', 'stamp': ts, 'log': ts,
                             'names': ['x1', 'x2'], 'positions': [0.0, 1.0]})
    for s in range(99, 110):
        messages.append({'kind': 'string', 'topic': '/chatter', 'data': f'hello {s}', 'log': s * NS + 5})
        messages.append({'kind': 'pose', 'topic': '/goal_pose', 'stamp': s * NS, 'log': s * NS + 7})
    messages.sort(key=lambda m: m['log'])
    spec = {'out': str(out), 'storage': storage, 'mode': mode, 'messages': messages}
    return spec, truth


def _trajectory(holds, ts):
    for t, q in holds:
        if abs(ts - t) <= 0.2 * NS:
            return q
    before = [h for h in holds if h[0] < ts]
    after = [h for h in holds if h[0] > ts]
    if not before:
        return after[0][1]
    if not after:
        return before[-1][1]
    (ta, qa), (tb, qb) = before[-1], after[0]
    ta, tb = ta + 0.2 * NS, tb - 0.2 * NS
    w = (ts - ta) / (tb - ta)
    return qa + w * (qb - qa)


def _run_rclpy_helper(env: dict[str, str], *args: str) -> str:
    """Run bag_rclpy_writer.py in its own process (rclpy stays out of the pytest process).

    ``env`` is conftest's ``ros_env``: DDS on loopback, in the session's own ROS domain.
    """
    if importlib.util.find_spec('rclpy') is None:
        pytest.skip('rclpy is not installed')
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST' and env['ROS_DOMAIN_ID']
    proc = subprocess.run([sys.executable, str(HERE / 'bag_rclpy_writer.py'), *args], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _run_rclpy_writer(env: dict[str, str], tmp_path: Path, *specs: dict) -> None:
    """Write the bags of the specs with rclpy's serializer, all in one process."""
    paths = []
    for k, spec in enumerate(specs):
        paths.append(tmp_path / f'spec_{k}.json')
        paths[-1].write_text(json.dumps(spec), encoding='utf-8')
    _run_rclpy_helper(env, *map(str, paths))


STREAMING_MODES, STREAMING_JOINT_TOPICS = ('reencode', 'raw'), ('/joint_states', '/arm/joint_states')


@pytest.fixture(scope='module')
def streaming_bags(tmp_path_factory, robot):
    """The teleoperation bags of every storage, mode and joint-state topic, written by one rclpy process.

    Returns:
        ``{(storage, mode, joints topic): bag path}`` and the truth (the same five grasps in each).
    """
    tmp = tmp_path_factory.mktemp('teleop')
    bags, specs, truth = {}, [], None
    for storage in STORAGES:
        for mode in STREAMING_MODES:
            for joints_topic in STREAMING_JOINT_TOPICS:
                out = tmp / f'{storage}_{mode}{joints_topic.replace("/", "_")}' / 'teleop'  # ids 'teleop:k'
                spec, truth = _teleop_spec(robot, out, storage, mode, '/teleop/grasp_contacts', joints_topic)
                specs.append(spec)
                bags[storage, mode, joints_topic] = out
    _run_rclpy_writer(dict(os.environ), tmp, *specs)  # conftest's ros_env (a function fixture): os.environ
    return bags, truth


def test_our_bags_decode_with_rclpy(tmp_path, robot, storage, ros_env):
    """The deserializer of rclpy (what ros2 bag play hands to subscribers) reads every message we write."""
    examples = make_examples(robot, 3)
    bag = write_examples(tmp_path / 'bag', examples, storage=storage)
    out = json.loads(_run_rclpy_helper(ros_env, '--check', str(bag)))
    assert out['counts'] == {CONTACTS: 3, CONTOUR: 3, JOINTS: 3, ASSIGNMENT: 3, INFO: 3}
    assert out['contacts']['stamp'] == [10, 0] and out['contacts']['log'] == 10 * NS
    assert out['contacts']['frame'] == 'base_link'
    assert out['contacts']['points'] == [[x, y, 0.0] for x, y in examples[0].contacts.points.tolist()]
    assert out['joints'] == examples[0].joints
    assert out['assignment'] == list(examples[0].assignment)
    assert json.loads(out['info'])['id'] == 'demo:0'


@pytest.mark.parametrize('mode', STREAMING_MODES)
@pytest.mark.parametrize('joints_topic', STREAMING_JOINT_TOPICS)
def test_bag_written_with_rclpy_streaming_joint_states(robot, storage, mode, joints_topic, streaming_bags):
    """A bag written with rclpy messages loads with the documented pairing.

    Joint states at 100 Hz off the contact stamps, no assignment/contour/info, extra topics, renamed
    topics: the nearest joint state is used and the assignment is derived by FK.
    """
    bags, truth = streaming_bags
    out = bags[storage, mode, joints_topic]
    topics = BagTopics(contacts='/teleop/grasp_contacts')
    if joints_topic != '/joint_states':  # '/joint_states' is found by the fallback, others are mapped
        with pytest.raises(BagError, match='no joint_states topic'):
            load_examples(out, robot, topics=topics)
        topics = BagTopics(contacts='/teleop/grasp_contacts', joint_states=joints_topic)
    before = snapshot(out)
    report = load_examples(out, robot, topics=topics)
    assert snapshot(out) == before
    assert report.skipped == [] and report.warnings == []
    assert any('derived by forward kinematics' in n for n in report.notes)
    assert len(report.examples) == len(truth)
    for k, (ex, (t, q, points, normals, assignment)) in enumerate(zip(report.examples, truth, strict=True)):
        assert ex.source.id == f'teleop:{k}'
        assert ex.source.stamp == t / NS and ex.contacts.stamp == t / NS
        assert ex.joints == {n: float(v) for n, v in zip(robot.joint_names, q, strict=True)}
        assert ex.assignment == assignment
        assert np.array_equal(ex.contacts.points, points)
        assert np.allclose(ex.contacts.normals, normals, atol=1e-12, rtol=0)
        assert ex.contacts.contour is None
    # With a tolerance below the 2.3 ms offset to the nearest joint state nothing pairs.
    with pytest.raises(BagError, match='no usable joint state within 0.001 s'):
        load_examples(out, robot, topics=topics, tolerance=0.001)


def test_contour_pairing_latest_at_or_before(tmp_path, robot, storage):
    ex = make_examples(robot, 3)
    entries = []
    for i, e in enumerate(ex):
        ns = round(e.contacts.stamp * NS)
        entries += example_entries(e, contour=False, info=False)
        # contour 20 ms before (used), 20 ms after (not: only at or before), 80 ms before (beyond tolerance)
        offset = {0: -20_000_000, 1: 20_000_000, 2: -80_000_000}[i]
        entries.append((CONTOUR, 'geometry_msgs/msg/PolygonStamped', polygon(ns + offset, e.contacts.contour),
                        ns + offset))
    report = load_examples(write_raw_bag(tmp_path / 'b', storage, entries), robot)
    c = [e.contacts.contour for e in report.examples]
    assert c[0] is not None and c[1] is None and c[2] is None
    assert np.allclose(c[0], ex[0].contacts.contour, atol=1e-6)
    report = load_examples(tmp_path / 'b', robot, tolerance=0.1)
    assert report.examples[2].contacts.contour is not None and report.examples[1].contacts.contour is None


def test_exact_copies_are_ignored_when_the_standard_message_disagrees(tmp_path, robot, storage):
    ex = make_examples(robot, 2)
    out = write_examples(tmp_path / 'ours', ex, storage=storage)
    from rosbags.rosbag2 import Reader

    entries = []
    with Reader(out) as reader:
        for conn, log, data in reader.messages():
            msg = TYPESTORE.deserialize_cdr(data, conn.msgtype)
            if conn.topic == CONTACTS and log == round(ex[1].contacts.stamp * NS):
                rot = np.array([[np.cos(0.1), np.sin(0.1)], [-np.sin(0.1), np.cos(0.1)]])
                rotated = ex[1].contacts.normals @ rot
                msg = pose_array(log, ex[1].contacts.points, rotated)
            entries.append((conn.topic, conn.msgtype, msg, log))
    report = load_examples(write_raw_bag(tmp_path / 'edited', storage, entries), robot)
    assert_examples_equal(ex[0], report.examples[0])
    got = report.examples[1].contacts.normals
    assert not np.allclose(got, ex[1].contacts.normals, atol=1e-3)
    want = ex[1].contacts.normals
    assert np.allclose(np.arctan2(got[:, 1], got[:, 0]), np.arctan2(want[:, 1], want[:, 0]) + 0.1, atol=1e-9)
    assert any('float64 copies' in w for w in report.warnings)


# ------------------------------------------------------------------------------------------- bad input
def test_missing_path(tmp_path, robot):
    with pytest.raises(BagError, match='no such bag or folder: .*nowhere'):
        load_examples(tmp_path / 'nowhere', robot)


def test_not_a_bag(tmp_path, robot):
    (tmp_path / 'notes.txt').write_text('hi')
    with pytest.raises(BagError, match='notes.txt is not a bag'):
        load_examples(tmp_path / 'notes.txt', robot)
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='holds no rosbag2 bags'):
        load_examples(tmp_path / 'empty', robot)


@pytest.mark.parametrize('damage', ['truncate', 'garbage', 'empty', 'no_metadata', 'bad_metadata'])
def test_corrupt_bag(tmp_path, robot, storage, damage):
    bag = write_examples(tmp_path / 'bag', make_examples(robot, 5), storage=storage)
    f = storage_file(bag, storage)
    data = f.read_bytes()
    if damage == 'truncate':
        f.write_bytes(data[: len(data) * 2 // 3])
    elif damage == 'garbage':
        f.write_bytes(np.random.default_rng(0).bytes(len(data)))
    elif damage == 'empty':
        f.write_bytes(b'')
    elif damage == 'no_metadata':
        (bag / 'metadata.yaml').unlink()
    else:
        (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9\n')
    with pytest.raises(BagError) as info:
        load_examples(bag, robot)
    text = str(info.value)
    assert str(bag) in text
    if damage == 'no_metadata':
        assert 'no metadata.yaml' in text and f.name in text
    else:
        assert 'cannot open it' in text and ('truncated or corrupt' in text)
    if damage in ('truncate', 'garbage', 'empty'):  # the bare file is refused as clearly
        with pytest.raises(BagError, match='cannot open it'):
            load_examples(f, robot)


def test_bag_with_none_of_the_expected_topics(tmp_path, robot, storage):
    entries = [('/chatter', 'std_msgs/msg/String', string_msg('x'), 5)]
    bag = write_raw_bag(tmp_path / 'other', storage, entries)
    with pytest.raises(BagError, match=r'bag .*other: it has none of the expected topics .*/chatter '
                                       r'\(std_msgs/msg/String\).*map them'):
        load_examples(bag, robot)


def test_missing_joint_state_topic(tmp_path, robot, storage):
    ex = make_examples(robot, 2)
    entries = [e for x in ex for e in example_entries(x) if e[0] != JOINTS]
    bag = write_raw_bag(tmp_path / 'nojs', storage, entries)
    with pytest.raises(BagError, match=f'nojs: it has no joint_states topic {JOINTS}'):
        load_examples(bag, robot)


@pytest.mark.parametrize('topic', [CONTACTS, JOINTS, CONTOUR, ASSIGNMENT, INFO])
def test_wrong_message_type_on_an_expected_topic(tmp_path, robot, storage, topic):
    ex = make_examples(robot, 2)
    entries = [e for x in ex for e in example_entries(x) if e[0] != topic]
    entries.append((topic, 'geometry_msgs/msg/PoseStamped',
                    TYPESTORE.types['geometry_msgs/msg/PoseStamped'](
                        header=pose_array(5, [], []).header,
                        pose=TYPESTORE.types['geometry_msgs/msg/Pose'](
                            position=TYPESTORE.types['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0),
                            orientation=TYPESTORE.types['geometry_msgs/msg/Quaternion'](
                                x=0.0, y=0.0, z=0.0, w=1.0))), 5))
    bag = write_raw_bag(tmp_path / 'wrongtype', storage, entries)
    with pytest.raises(BagError, match=f'wrongtype: topic {topic} has messages of type '
                                       'geometry_msgs/msg/PoseStamped, but the convention expects'):
        load_examples(bag, robot)


def test_joint_names_that_do_not_match_the_robot(tmp_path, robot, storage):
    ex = make_examples(robot, 3)
    renamed = [type(e)(e.contacts, e.assignment, {f'j{i}': v for i, v in enumerate(e.joints.values())},
                       e.source) for e in ex]
    bag = write_examples(tmp_path / 'names', renamed, storage=storage)
    with pytest.raises(BagError) as info:
        load_examples(bag, robot)
    text = str(info.value)
    assert f'names: joint names on {JOINTS} do not match the robot' in text
    assert "'shoulder'" in text and "'j0'" in text
    # One bad joint state among good ones: that example is skipped and counted.
    mixed = [ex[0], renamed[1], ex[2]]
    bag = write_examples(tmp_path / 'mixed', mixed, storage=storage)
    report = load_examples(bag, robot)
    assert [e.source.id for e in report.examples] == ['demo:0', 'demo:2']
    assert len(report.skipped) == 1
    reason, stamp = report.skipped[0]
    assert stamp == ex[1].contacts.stamp and JOINTS in reason and 'lack the robot joints' in reason
    assert any('skipped 1 of 3 contact sets' in w for w in report.warnings)


def test_extra_joint_names_are_ignored(tmp_path, robot):
    ex = make_examples(robot, 2)
    extended = [type(e)(e.contacts, e.assignment, {**e.joints, 'finger_3_abduction': -e.joints['abduction']},
                        e.source) for e in ex]
    report = load_examples(write_examples(tmp_path / 'b', extended), robot)
    assert [e.joints for e in report.examples] == [e.joints for e in ex]


def test_pose_array_size_differs_from_finger_count(tmp_path, robot, storage):
    rng = np.random.default_rng(1)
    good = make_examples(robot, 3)

    def two_contacts(e):
        cs = e.contacts
        two = ContactSet.create(cs.points[:2], cs.normals[:2], stamp=cs.stamp)
        return type(e)(two, (1, 0), e.joints, e.source)

    bag = write_examples(tmp_path / 'all2', [two_contacts(e) for e in good], storage=storage)
    with pytest.raises(BagError, match=f'all2: none of its 3 contact sets can be used: .*{CONTACTS} at '
                                       't=10.0+ s: PoseArray has 2 poses but the robot has 3 fingers'):
        load_examples(bag, robot)
    mixed = [good[0], two_contacts(good[1]), good[2], make_example(robot, rng, 7, stamp=20.0)]
    report = load_examples(write_examples(tmp_path / 'mixed', mixed, storage=storage), robot)
    assert [e.source.id for e in report.examples] == ['demo:0', 'demo:2', 'demo:7']
    assert [s for _, s in report.skipped] == [10.25]
    assert 'PoseArray has 2 poses' in report.skipped[0][0] and 'mixed' in report.skipped[0][0]
    assert any('skipped 1 of 4' in w for w in report.warnings)


def test_bad_messages_among_good_ones_skip_their_example(tmp_path, robot, storage):
    ex = make_examples(robot, 9)
    entries = []
    for i, e in enumerate(ex):
        ns = round(e.contacts.stamp * NS)
        parts = example_entries(e)
        if i == 1:  # NaN in a contact point
            pts = e.contacts.points.copy()
            pts[2, 0] = np.nan
            parts[0] = (CONTACTS, parts[0][1], pose_array(ns, pts, e.contacts.normals), ns)
        elif i == 2:  # NaN in a joint position
            values = list(e.joints.values())
            values[3] = float('nan')
            parts = [p if p[0] != JOINTS else (JOINTS, p[1], joint_state(ns, list(e.joints), values), ns)
                     for p in parts]
        elif i == 3:  # undecodable bytes on the contacts topic
            parts[0] = (CONTACTS, parts[0][1], b'\x00\x01\x00\x00\xff\xff', ns)
        elif i == 4:  # an assignment that is not a permutation
            parts = [p if p[0] != ASSIGNMENT else (ASSIGNMENT, p[1], assignment_msg([0, 0, 1]), ns)
                     for p in parts]
        elif i == 5:  # info that is not JSON
            parts = [p if p[0] != INFO else (INFO, p[1], string_msg('{not json'), ns) for p in parts]
        elif i == 6:  # contact set in another frame
            moved = pose_array(ns, e.contacts.points, e.contacts.normals, 'map')
            parts[0] = (CONTACTS, parts[0][1], moved, ns)
        elif i == 7:  # NaN in the contour
            poly = e.contacts.contour.copy()
            poly[0, 1] = np.inf
            parts = [p if p[0] != CONTOUR else (CONTOUR, p[1], polygon(ns, poly), ns) for p in parts]
        entries += parts
    bag = write_raw_bag(tmp_path / 'mixed', storage, entries)
    report = load_examples(bag, robot)
    assert [e.source.id for e in report.examples] == ['demo:0', 'demo:8']
    reasons = [r for r, _ in report.skipped]
    assert [s for _, s in report.skipped] == [e.contacts.stamp for e in ex[1:8]]
    expected = [(CONTACTS, 'NaN'), (JOINTS, 'NaN'), (CONTACTS, 'cannot decode'),
                (ASSIGNMENT, 'not a permutation'), (INFO, 'not JSON'), (CONTACTS, "frame_id is 'map'"),
                (CONTOUR, 'NaN or infinite')]
    for reason, (topic, words) in zip(reasons, expected, strict=True):
        assert f'bag {bag}: {topic} at t=' in reason and words in reason, reason
    assert any('skipped 7 of 9 contact sets' in w for w in report.warnings)
    assert any(f'1 of 9 messages on {JOINTS} are unusable' in w for w in report.warnings)


def test_duplicate_contact_stamps_and_unpaired_joint_states(tmp_path, robot, storage):
    ex = make_examples(robot, 3)
    entries = [p for e in ex for p in example_entries(e)]
    ns = round(ex[0].contacts.stamp * NS)
    entries.append((CONTACTS, 'geometry_msgs/msg/PoseArray',
                    pose_array(ns, ex[1].contacts.points, ex[1].contacts.normals), ns + 1))
    late = 30 * NS  # a contact set with no joint state within the tolerance
    entries.append((CONTACTS, 'geometry_msgs/msg/PoseArray',
                    pose_array(late, ex[1].contacts.points, ex[1].contacts.normals), late))
    report = load_examples(write_raw_bag(tmp_path / 'dup', storage, entries), robot)
    assert [e.source.id for e in report.examples] == ['demo:0', 'demo:1', 'demo:2']
    reasons = sorted(r for r, _ in report.skipped)
    assert any('same stamp' in r for r in reasons)
    assert any(f'{JOINTS} at t=30.000000000 s: no usable joint state within 0.05 s' in r for r in reasons)


def test_invalid_parameters(tmp_path, robot):
    with pytest.raises(InvalidParameterError, match='tolerance'):
        load_examples(tmp_path, robot, tolerance=-1)
    with pytest.raises(InvalidParameterError, match='both'):
        BagTopics(contour='/x', info='/x')
    with pytest.raises(InvalidParameterError, match='contacts is required'):
        BagTopics(contacts='')


# ------------------------------------------------------------------------------------ reading is read-only
def test_reading_never_modifies_a_bag(tmp_path, robot, storage):
    bag = write_examples(tmp_path / 'bag', make_examples(robot, 5), storage=storage)
    before = snapshot(tmp_path)
    load_examples(bag, robot)
    load_examples(storage_file(bag, storage), robot)
    load_examples(tmp_path, robot)
    assert snapshot(tmp_path) == before
    assert sorted(p.name for p in bag.iterdir()) == sorted(['metadata.yaml', storage_file(bag, storage).name])
    make_read_only(tmp_path)
    try:
        before = snapshot(tmp_path)
        report = load_examples(bag, robot)
        assert len(report.examples) == 5
        assert snapshot(tmp_path) == before  # no -wal/-shm/journal files, no touched mtimes
    finally:
        make_writable(tmp_path)


def test_failed_reads_do_not_modify_the_bag(tmp_path, robot, storage):
    bag = write_examples(tmp_path / 'bag', make_examples(robot, 3), storage=storage)
    f = storage_file(bag, storage)
    data = f.read_bytes()
    f.write_bytes(data[: len(data) * 2 // 3])
    before = snapshot(tmp_path)
    with pytest.raises(BagError):
        load_examples(bag, robot)
    assert snapshot(tmp_path) == before


# ------------------------------------------------------------------------------------- writing loses nothing
def test_refuses_to_overwrite_without_force(tmp_path, robot, storage):
    bag = write_examples(tmp_path / 'bag', make_examples(robot, 2), storage=storage)
    before = snapshot(tmp_path)
    with pytest.raises(BagError, match='exists already; refusing to overwrite it .use --force'):
        write_examples(bag, make_examples(robot, 3, seed=1), storage=storage)
    with pytest.raises(BagError, match='use --force'):
        ExampleBagWriter(bag, storage=storage)
    assert snapshot(tmp_path) == before


def test_force_replaces_the_bag(tmp_path, robot, storage):
    bag = write_examples(tmp_path / 'bag', make_examples(robot, 2), storage='mcap')
    new = make_examples(robot, 3, seed=1, id_prefix='new')
    write_examples(bag, new, storage=storage, force=True)
    assert leftovers(tmp_path) == [] and sorted(p.name for p in tmp_path.iterdir()) == ['bag']
    report = load_examples(bag, robot)
    assert [e.source.id for e in report.examples] == ['new:0', 'new:1', 'new:2']
    assert sorted(p.name for p in bag.iterdir()) == sorted(['metadata.yaml', storage_file(bag, storage).name])


def test_force_refuses_to_delete_what_is_not_a_bag(tmp_path, robot):
    precious = tmp_path / 'thesis'
    precious.mkdir()
    (precious / 'chapter1.tex').write_text('...')
    (tmp_path / 'file').write_text('x')
    before = snapshot(tmp_path)
    for target in (precious, tmp_path / 'file'):
        with pytest.raises(BagError, match='not a rosbag2 bag directory'):
            write_examples(target, make_examples(robot, 1), force=True)
    assert snapshot(tmp_path) == before


def test_a_failure_while_writing_leaves_nothing_and_keeps_the_old_bag(tmp_path, robot, storage):
    examples = make_examples(robot, 5)

    def boom(done, total):
        if done == 3:
            raise RuntimeError('disk full (simulated)')

    with pytest.raises(RuntimeError, match='simulated'):
        write_examples(tmp_path / 'bag', examples, storage=storage, progress=boom)
    assert list(tmp_path.iterdir()) == []
    bag = write_examples(tmp_path / 'bag', examples[:2], storage=storage)
    before = snapshot(bag)
    with pytest.raises(RuntimeError, match='simulated'):
        write_examples(bag, examples, storage=storage, force=True, progress=boom)
    assert snapshot(bag) == before
    assert [p.name for p in tmp_path.iterdir()] == ['bag']


def test_invalid_examples_are_refused_before_anything_is_written(tmp_path, robot):
    ex = make_examples(robot, 3)
    bad = type(ex[1])(ex[1].contacts, (0, 1), ex[1].joints, ex[1].source)
    with pytest.raises(ExampleError, match=r'example 1: assignment \[0, 1\] is not a permutation'):
        write_examples(tmp_path / 'bag', [ex[0], bad, ex[2]])
    nan = type(ex[1])(ex[1].contacts, ex[1].assignment, {**ex[1].joints, 'wrist': float('nan')}, ex[1].source)
    with pytest.raises(ExampleError, match="joint 'wrist' has value nan"):
        write_examples(tmp_path / 'bag', [nan])
    with pytest.raises(BagError, match='already used by example'):
        write_examples(tmp_path / 'bag', [ex[0], ex[0]])
    with pytest.raises(BagError, match='without the .mcap suffix'):
        write_examples(tmp_path / 'bag.mcap', ex)
    with pytest.raises(BagError, match='unknown storage'):
        write_examples(tmp_path / 'bag', ex, storage='rosbag1')
    assert list(tmp_path.iterdir()) == []


def test_incremental_writer(tmp_path, robot, storage):
    examples = make_examples(robot, 4)
    target = tmp_path / 'session'
    writer = ExampleBagWriter(target, storage=storage)
    for i, ex in enumerate(examples):
        assert writer.add(ex) == ex.contacts.stamp
        assert writer.count == i + 1
        assert not target.exists()  # only the hidden temporary bag exists while writing
        assert leftovers(tmp_path) and writer.temporary_path.is_dir()
    assert writer.close() == target
    assert writer.closed and writer.close() == target  # closing twice is harmless
    with pytest.raises(BagError, match='closed'):
        writer.add(examples[0])
    assert leftovers(tmp_path) == []
    for exp, got in zip(examples, load_examples(target, robot).examples, strict=True):
        assert_examples_equal(exp, got)
    # An exception inside the with block aborts: nothing under the name, no temporary left.
    with pytest.raises(KeyError):
        with ExampleBagWriter(tmp_path / 'aborted', storage=storage) as w:
            w.add(examples[0])
            raise KeyError('shutdown')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['session']
    # A name taken while the session was written: the finished bag is kept, and the error says where.
    writer = ExampleBagWriter(tmp_path / 'taken', storage=storage)
    writer.add(examples[0])
    (tmp_path / 'taken').mkdir()
    with pytest.raises(BagError, match='created by someone else while writing.*kept at') as info:
        writer.close()
    kept = writer.temporary_path
    assert str(kept) in str(info.value)
    assert_examples_equal(examples[0], load_examples(kept, robot).examples[0])
    shutil.rmtree(kept.parent)
    (tmp_path / 'taken').rmdir()
    # An empty session is a valid bag that loads with a warning (no examples) in a folder with others.
    with ExampleBagWriter(tmp_path / 'empty', storage=storage):
        pass
    report = load_examples(tmp_path, robot)
    assert len(report.examples) == 4 and any('no examples' in w for w in report.warnings)


def test_folder_of_bags(tmp_path, robot):
    folder = tmp_path / 'recordings'
    write_examples(folder / 'a_mcap', make_examples(robot, 3, id_prefix='a'), storage='mcap')
    write_examples(folder / 'day2' / 'b_sqlite', make_examples(robot, 2, seed=5, id_prefix='b'),
                   storage='sqlite3')
    (folder / 'README.txt').write_text('not a bag')
    (folder / '.c.partial-1234abcd').mkdir()  # a writer's temporary: ignored
    report = load_examples(folder, robot)
    assert report.bags == [folder / 'a_mcap', folder / 'day2' / 'b_sqlite']
    assert [e.source.id for e in report.examples] == ['a:0', 'a:1', 'a:2', 'b:0', 'b:1']
    assert [Path(e.source.bag).name for e in report.examples] == ['a_mcap'] * 3 + ['b_sqlite'] * 2
    # The same bag twice: the second copy's examples are duplicates, skipped with a warning.
    shutil.copytree(folder / 'a_mcap', folder / 'z_copy')
    report = load_examples(folder, robot)
    assert len(report.examples) == 5 and len(report.skipped) == 3
    assert any('already loaded' in w and 'z_copy' in w for w in report.warnings)
    # A bag directory without metadata.yaml inside the folder is an error, not silently ignored.
    (folder / 'z_copy' / 'metadata.yaml').unlink()
    with pytest.raises(BagError, match='z_copy is incomplete: it holds a_mcap.mcap but no metadata.yaml'):
        load_examples(folder, robot)


def test_module_imports_no_rclpy():
    code = 'import sys, grasp_ik_ros.bags.reader, grasp_ik_ros.bags.writer, grasp_ik_ros.bags.solver; ' \
           'print(sorted(m for m in sys.modules if m.split(".")[0] in ' \
           '("rclpy", "rosidl_runtime_py", "std_msgs", "sensor_msgs", "geometry_msgs")))'
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == '[]'


def test_load_solver_is_warm_unless_asked_not_to_be(robot):
    from grasp_ik_ros.bags.solver import load_solver

    solver, _report = load_solver(robot=robot)
    assert solver.warm and solver._model is not None  # the model fitted, one solve made (GraspSolver.prepare)
    lazy, _report = load_solver(robot=robot, warm=False)
    assert not lazy.warm and lazy._model is None
    contacts = lazy.database.examples[3].contacts
    assert lazy.solve(contacts).positions == solver.solve(contacts).positions  # warming up changes no answer
