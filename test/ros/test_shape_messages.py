"""Object shapes over ROS: Marker TRIANGLE_LIST <-> Shape with rclpy and rosbags messages, refusals, pairing."""

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import Marker

from grasp_ik_ros import messages
from grasp_ik_ros.bags.topics import ROSBAGS, TYPESTORE
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.shapes import Shape, pose_matrix, shape_from_dict
from grasp_ik_ros.errors import GraspIKError, InvalidShapeError
from grasp_ik_ros.ros.inputs import Query, ShapeBuffer

STAMP = Time(sec=12, nanosec=345678901)
POSE = pose_matrix([0.5, -0.1, 0.2], np.array([0.1, 0.3, 0.2, 0.9]) / np.linalg.norm([0.1, 0.3, 0.2, 0.9]))
SHAPE = Shape.capsule(0.02, 0.06, POSE, frame_id='panda_link0', segments=16)


def test_marker_round_trip_with_rclpy_messages():
    msg = messages.marker_from_shape(SHAPE, STAMP)
    assert msg.type == Marker.TRIANGLE_LIST and msg.action == Marker.ADD and msg.header.frame_id == 'panda_link0'
    again = messages.shape_from_marker(deserialize_message(serialize_message(msg), Marker))
    assert again.frame_id == 'panda_link0'
    np.testing.assert_array_equal(again.triangle_list(), SHAPE.triangle_list())
    assert again.volume == pytest.approx(SHAPE.volume, rel=1e-12)


def test_marker_round_trip_with_rosbags_messages_and_across_libraries():
    msg = messages.marker_from_shape(SHAPE, messages.copy_stamp(STAMP, ROSBAGS), ROSBAGS)
    cdr = bytes(TYPESTORE.serialize_cdr(msg, messages.MARKER))
    from_rosbags = messages.shape_from_marker(TYPESTORE.deserialize_cdr(cdr, messages.MARKER))
    from_rclpy = messages.shape_from_marker(deserialize_message(cdr, Marker))
    for shape in (from_rosbags, from_rclpy):
        np.testing.assert_array_equal(shape.triangle_list(), SHAPE.triangle_list())
    rclpy_cdr = bytes(serialize_message(messages.marker_from_shape(SHAPE, STAMP)))
    back = messages.shape_from_marker(TYPESTORE.deserialize_cdr(rclpy_cdr, messages.MARKER))
    np.testing.assert_array_equal(back.triangle_list(), SHAPE.triangle_list())


def test_marker_scale_and_pose_are_applied_as_rviz_draws_them():
    unit = Shape.box([1.0, 1.0, 1.0], frame_id='base')
    msg = messages.marker_from_shape(unit, STAMP)
    msg.scale.x, msg.scale.y, msg.scale.z = 0.1, 0.2, 0.3
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = 1.0, 2.0, 3.0
    msg.pose.orientation.z, msg.pose.orientation.w = np.sin(np.pi / 4), np.cos(np.pi / 4)  # 90 deg about z
    shape = messages.shape_from_marker(msg)
    assert shape.volume == pytest.approx(0.006, rel=1e-12)
    np.testing.assert_allclose(shape.bounds, [[0.9, 1.95, 2.85], [1.1, 2.05, 3.15]], atol=1e-12)


def _bad(**changes):
    msg = messages.marker_from_shape(SHAPE, STAMP)
    for name, value in changes.items():
        if name == 'points':
            msg.points = value(msg.points)
        elif name == 'scale':
            msg.scale.x = value
        elif name == 'frame':
            msg.header.frame_id = value
        elif name == 'nanosec':
            msg.header.stamp.nanosec = value
        elif name == 'quaternion':
            msg.pose.orientation.w = value
        else:
            setattr(msg, name, value)
    return msg


@pytest.mark.parametrize('changes, reason', [
    ({'type': Marker.SPHERE}, 'give a TRIANGLE_LIST'),
    ({'action': Marker.DELETE}, 'action ADD'),
    ({'frame': ''}, 'no header.frame_id'),
    ({'nanosec': 2_000_000_000}, 'nanosec'),
    ({'scale': 0.0}, 'each must be > 0'),
    ({'quaternion': 0.0}, 'zero .or overflowing. quaternion'),
    ({'points': lambda p: []}, 'no triangles'),
    ({'points': lambda p: p[:-1]}, '3 points per triangle'),
    ({'points': lambda p: p[:-3]}, 'the mesh is open there'),
    ({'points': lambda p: p[:3] + p[:3] + p[3:]}, 'not a manifold'),
    ({'points': lambda p: [p[0], p[0], p[1]] + p[3:]}, 'zero area'),
    ({'points': lambda p: [p[0], p[2], p[1]] + p[3:]}, 'orientation is inconsistent'),
])
def test_bad_shape_markers_are_refused_with_the_reason(changes, reason):
    with pytest.raises(InvalidShapeError, match=reason):
        messages.shape_from_marker(_bad(**changes))


def test_a_nan_point_is_refused():
    msg = messages.marker_from_shape(SHAPE, STAMP)
    msg.points[4].y = float('nan')
    with pytest.raises(InvalidShapeError, match='NaN'):
        messages.shape_from_marker(msg)


def _query(seq, sec, contacts):
    return Query(contacts, Time(sec=sec, nanosec=0), seq=seq)


def test_shape_pairing_follows_the_contour_rule_and_ignores_an_unusable_shape():
    sphere = Shape.sphere(0.05, pose_matrix([0.5, 0.0, 0.2]), frame_id='panda_link0')
    contacts = ContactSet.create([[0.55, 0.0, 0.2], [0.45, 0.0, 0.2]], [[1, 0, 0], [-1, 0, 0]],
                                 frame_id='panda_link0', spatial=True)
    buffer = ShapeBuffer()
    assert buffer.pair(_query(1, 10, contacts), 0.0).rule == 'shape: none'
    buffer.add(Time(sec=10), sphere)
    same = buffer.pair(_query(2, 10, contacts), 0.0)
    assert same.contacts.shape is sphere and same.rule.startswith('shape: same stamp')
    np.testing.assert_allclose(same.contacts.com, sphere.centroid)
    assert buffer.pair(_query(3, 11, contacts), 0.0).rule == 'shape: none'  # another stamp: only with max_age
    later = buffer.pair(_query(4, 11, contacts), 2.0)
    assert later.contacts.shape is sphere and 'latest (stamp 10.000000000)' in later.rule
    buffer.refuse(Time(sec=12), 'edge (1, 2) belongs to 1 triangle(s)')
    refused = buffer.pair(_query(5, 12, contacts), 2.0)
    assert refused.contacts.shape is None and refused.ignored
    assert refused.rule == 'shape: same stamp, ignored (it was refused: edge (1, 2) belongs to 1 triangle(s))'
    buffer.add(Time(sec=13), sphere.transformed(pose_matrix([0.2, 0.0, 0.0])))
    far = buffer.pair(_query(6, 13, contacts), 0.0)
    assert far.contacts.shape is None and 'ignored (it does not fit the contacts: contact' in far.rule
    buffer.add(Time(sec=14), sphere.transformed(np.eye(4), frame_id='world'))
    assert 'frame "world"' in buffer.pair(_query(7, 14, contacts), 0.0).rule
    planar = ContactSet.create([[0.55, 0.0], [0.45, 0.0]], [[1, 0], [-1, 0]], frame_id='panda_link0')
    buffer.add(Time(sec=15), sphere)
    assert 'a planar set takes a contour' in buffer.pair(_query(8, 15, planar), 0.0).rule


FUZZ = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)
SMALL_INT = st.integers(-2, 12)


@FUZZ
@given(st.lists(st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT), max_size=15), st.sampled_from([0, 2, 11]),
       st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT), st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT),
       st.sampled_from(['base', '', '/base']))
def test_any_marker_gives_a_shape_or_a_shape_error(points, kind, scale, quaternion, frame):
    msg = _bad()
    msg.type, msg.header.frame_id = kind, frame
    msg.points = [Point(x=x, y=y, z=z) for x, y, z in points] + msg.points[: 3 * (len(points) % 2)]
    msg.scale.x, msg.scale.y, msg.scale.z = scale
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = quaternion
    try:
        shape = messages.shape_from_marker(msg)
    except GraspIKError:
        return
    assert shape.volume > 0.0 and np.all(np.isfinite(shape.vertices))


JSON = st.recursive(st.one_of(st.none(), st.booleans(), ANY_FLOAT, SMALL_INT, st.text(max_size=5)),
                    lambda inner: st.one_of(st.lists(inner, max_size=5),
                                            st.dictionaries(st.sampled_from(
                                                ['vertices', 'faces', 'box', 'sphere', 'size', 'radius', 'pose',
                                                 'position', 'orientation', 'segments', 'length', 'frame_id']),
                                                inner, max_size=4)), max_leaves=20)


@FUZZ
@given(JSON)
def test_any_json_shape_gives_a_shape_or_a_shape_error(document):
    try:
        shape = shape_from_dict(document)
    except GraspIKError:
        return
    assert shape.volume > 0.0
