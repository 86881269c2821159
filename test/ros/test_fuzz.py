"""Property-based fuzzing of every message converter (grasp_ik_ros.messages); finding 10's cases.

Whatever a message holds, a converter returns a value or raises a GraspIKError, nothing else.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Point32, Pose, PoseArray, Quaternion
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from node_helpers import ROBOT
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Int32MultiArray, String

from grasp_ik_ros import messages
from grasp_ik_ros.errors import GraspIKError, InvalidContactsError
from grasp_ik_ros.ros import demo

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
#: Any float64, the hostile ones included.
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)
#: Floats a Point32 (float32) field accepts.
ANY_FLOAT32 = st.floats(allow_nan=True, allow_infinity=True, width=32)
FRAMES = st.one_of(st.sampled_from(['base_link', '/base_link', '', 'camera']), st.text(max_size=20))
STAMPS = st.builds(Time, sec=st.integers(-2**31, 2**31 - 1), nanosec=st.integers(0, 2**32 - 1))
NEAR = st.floats(-0.6, 0.6)


def _pose(x, y, z, qx, qy, qz, qw) -> Pose:
    return Pose(position=Point(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))


POSES = st.builds(_pose, *([ANY_FLOAT] * 7))
PLANAR_POSES = st.builds(_pose, NEAR, NEAR, st.just(0.0), st.just(0.0), st.just(0.0), ANY_FLOAT, ANY_FLOAT)


def _only_ours(call):
    try:
        return call()
    except GraspIKError:
        return None


@FUZZ
@given(st.lists(st.one_of(POSES, PLANAR_POSES), max_size=6), FRAMES, STAMPS, st.integers(1, 5), st.booleans())
def test_pose_arrays(poses, frame, stamp, fingers, spatial):
    msg = PoseArray(poses=poses)
    msg.header.frame_id, msg.header.stamp = frame, stamp
    contacts = _only_ours(lambda: messages.pose_array_to_contacts(msg, 'base_link', fingers, spatial=spatial))
    if contacts is not None:
        assert contacts.n == fingers and np.all(np.isfinite(contacts.points))
        assert np.allclose(np.linalg.norm(contacts.normals, axis=1), 1.0)


@FUZZ
@given(st.lists(st.builds(Point32, x=ANY_FLOAT32, y=ANY_FLOAT32, z=ANY_FLOAT32), max_size=12), FRAMES, STAMPS)
def test_polygons(points, frame, stamp):
    msg = messages.contour_to_polygon(np.zeros((0, 2)), frame, stamp)
    msg.polygon.points = points
    result = _only_ours(lambda: messages.read_contour(msg, 'base_link'))
    if result is not None:
        vertices, _ = result
        assert vertices.shape[1] == 2 and len(vertices) >= 3 and np.all(np.isfinite(vertices))


@FUZZ
@given(st.lists(st.one_of(st.sampled_from(ROBOT.joint_names), st.text(max_size=8)), max_size=10),
       st.lists(ANY_FLOAT, max_size=10))
def test_joint_states(names, values):
    msg = JointState(name=names, position=values)
    joints = _only_ours(lambda: messages.joint_state_to_dict(msg, ROBOT.joint_names))
    if joints is not None:
        assert set(joints) == set(ROBOT.joint_names) and all(math.isfinite(v) for v in joints.values())


@FUZZ
@given(st.lists(st.integers(-2**31, 2**31 - 1), max_size=6), st.one_of(st.none(), st.integers(0, 6)))
def test_assignments(data, n):
    assignment = _only_ours(lambda: messages.assignment_from_msg(Int32MultiArray(data=data), n))
    if assignment is not None and n is not None:
        assert sorted(assignment) == list(range(n))


JSON = st.recursive(st.one_of(st.none(), st.booleans(), ANY_FLOAT, st.integers(), st.text(max_size=10)),
                    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children,
                                                                                      max_size=4), max_leaves=20)


@FUZZ
@given(st.dictionaries(st.text(max_size=8), JSON, max_size=6))
def test_status_round_trip(body):
    back = messages.status_from_msg(messages.status_to_msg(body))  # non-finite numbers become null
    assert isinstance(back, dict) and set(back) == {str(k) for k in body}


@FUZZ
@given(st.text(max_size=40))
def test_status_from_any_text(text):
    assert isinstance(messages.status_from_msg(String(data=text)), (dict, list, str, int, float, type(None)))


@FUZZ
@given(st.binary(max_size=64))
def test_peek_of_any_bytes(raw):
    peek = messages.peek_stamped_sequence(raw)
    assert peek is None or (len(peek) == 3 and peek[2] >= 0)


@FUZZ
@given(STAMPS)
def test_stamps(stamp):
    key = messages.stamp_key(stamp)
    assert messages.stamp_key(messages.copy_stamp(stamp)) == key
    assert messages.format_stamp(stamp).startswith(str(stamp.sec))
    if 0 <= stamp.nanosec < 10**9 and stamp.sec >= 0:
        messages.check_stamp(stamp, 'x')
    else:
        with pytest.raises(InvalidContactsError):
            messages.check_stamp(stamp, 'x')


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10**6), st.integers(0, 2**62))
def test_contact_sets_round_trip_through_pose_arrays(seed, ns):
    contacts = demo.synthetic_queries(ROBOT, 1, seed=seed)[0][1]
    msg = messages.contacts_to_pose_array(contacts, messages.make_stamp(ns))
    back = messages.pose_array_to_contacts(msg, 'base_link', ROBOT.n_fingers)
    assert np.array_equal(back.points, contacts.points) and np.allclose(back.normals, contacts.normals, atol=1e-12)
    assert messages.stamp_key(msg.header.stamp) == ns


# ------------------------------------------------------------------------------ finding 10
@pytest.mark.parametrize('scale', [1e-300, 1e-7, 1e-3, 1.0, 1e3, 1e200, 1e300])
def test_any_non_zero_quaternion_is_read_whatever_its_norm(scale):
    contacts = demo.synthetic_queries(ROBOT, 1, seed=3)[0][1]
    msg = messages.contacts_to_pose_array(contacts, Time(sec=1))
    for pose in msg.poses:
        o = pose.orientation
        o.x, o.y, o.z, o.w = o.x * scale, o.y * scale, o.z * scale, o.w * scale
    back = messages.pose_array_to_contacts(msg, 'base_link', 3)
    assert np.allclose(back.normals, contacts.normals, atol=1e-9), scale


def test_an_invalid_stamp_is_refused():
    contacts = demo.synthetic_queries(ROBOT, 1, seed=3)[0][1]
    for sec, nanosec, needle in ((1, 4294967295, 'nanosec = 4294967295'), (1, 10**9, 'nanosec = 1000000000'),
                                 (-5, 0, 'sec = -5')):
        msg = messages.contacts_to_pose_array(contacts, Time())
        msg.header.stamp = Time(sec=sec, nanosec=nanosec)
        with pytest.raises(InvalidContactsError, match=needle):
            messages.pose_array_to_contacts(msg, 'base_link', 3)
        polygon = messages.contour_to_polygon([[0, 0], [1, 0], [0, 1]], 'base_link', Time())
        polygon.header.stamp = Time(sec=sec, nanosec=nanosec)
        with pytest.raises(InvalidContactsError, match=needle):
            messages.polygon_to_contour(polygon)


def test_peek_reads_the_count_of_serialized_messages():
    for frame in ('', 'b', 'base_link', 'abcd'):
        for count in (0, 3, 70):
            msg = PoseArray(poses=[Pose() for _ in range(count)])
            msg.header.frame_id, msg.header.stamp = frame, Time(sec=5, nanosec=7)
            assert messages.peek_stamped_sequence(serialize_message(msg)) == (5, 7, count)
    assert messages.peek_stamped_sequence(struct.pack('<4s', b'\x00\x01\x00\x00')) is None
