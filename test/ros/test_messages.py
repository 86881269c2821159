"""Message conversions of the node (grasp_ik_ros.messages): bag convention, refusals, outputs."""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point32, Pose, PoseArray
from node_helpers import ROBOT
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker

from grasp_ik_ros import messages as ros_convert
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.errors import GraspIKError, InvalidContactsError
from grasp_ik_ros.ros import demo
from grasp_ik_ros.ros.markers import result_to_markers

STAMP = Time(sec=12, nanosec=345678901)


def _contacts():
    return demo.synthetic_queries(ROBOT, 1, seed=3)[0][1]


def test_pose_array_round_trip_follows_the_bag_convention():
    cs = _contacts()
    msg = ros_convert.contacts_to_pose_array(cs, STAMP)
    assert msg.header.frame_id == 'base_link'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345678901)
    for pose, point, normal in zip(msg.poses, cs.points, cs.normals):
        assert (pose.position.x, pose.position.y, pose.position.z) == (point[0], point[1], 0.0)
        # the pose's x axis is the outward normal (bags' convention helpers, independently recomputed)
        q = pose.orientation
        x_axis = np.array([1 - 2 * (q.y**2 + q.z**2), 2 * (q.x * q.y + q.w * q.z), 2 * (q.x * q.z - q.w * q.y)])
        assert np.allclose(x_axis[:2], normal, atol=1e-12) and abs(x_axis[2]) < 1e-12
        assert (q.x, q.y, q.z, q.w) == ros_convert.normal_to_quaternion(normal)
    back = ros_convert.pose_array_to_contacts(msg, 'base_link', 3)
    assert np.array_equal(back.points, cs.points)
    assert np.allclose(back.normals, cs.normals, atol=1e-12)
    assert back.stamp == pytest.approx(12.345678901, abs=1e-9)
    assert back.frame_id == 'base_link'


def test_any_nonzero_quaternion_and_leading_slash_are_accepted():
    cs = _contacts()
    msg = ros_convert.contacts_to_pose_array(cs, Time())
    msg.header.frame_id = '/base_link'
    for pose in msg.poses:
        pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (
            0.0, 0.0, 2 * pose.orientation.z, 2 * pose.orientation.w)
    back = ros_convert.pose_array_to_contacts(msg, 'base_link', 3)
    assert np.allclose(back.normals, cs.normals, atol=1e-12)
    assert back.stamp is None  # the zero stamp means "not stamped"


def _bad_messages():
    cs = _contacts()

    def base():
        return ros_convert.contacts_to_pose_array(cs, STAMP)

    out = []
    m = base()
    m.header.frame_id = 'camera_link'
    out.append(('wrong frame', m, "frame 'camera_link'"))
    m = base()
    m.header.frame_id = ''
    out.append(('no frame', m, 'no header.frame_id'))
    m = base()
    m.poses = []
    out.append(('empty', m, 'empty'))
    m = base()
    m.poses = m.poses[:2]
    out.append(('wrong count', m, '2 poses but the hand has 3 fingers'))
    m = base()
    m.poses.append(Pose())
    out.append(('too many', m, '4 poses'))
    m = base()
    m.poses[1].position.x = math.nan
    out.append(('NaN position', m, 'pose 1'))
    m = base()
    m.poses[2].orientation.w = math.inf
    out.append(('inf orientation', m, 'pose 2'))
    m = base()
    m.poses[0].orientation.x = m.poses[0].orientation.y = m.poses[0].orientation.z = m.poses[0].orientation.w = 0.0
    out.append(('zero quaternion', m, 'zero quaternion'))
    m = base()
    m.poses[1].position.z = 0.05
    out.append(('off plane', m, 'off the plane'))
    m = base()
    m.poses[0].orientation.x, m.poses[0].orientation.y = 0.0, math.sqrt(0.5)  # x axis tilted out of plane
    m.poses[0].orientation.z, m.poses[0].orientation.w = 0.0, math.sqrt(0.5)
    out.append(('normal out of plane', m, 'normal'))
    m = base()
    m.poses[1].position = m.poses[0].position
    out.append(('coincident', m, 'coincide'))
    return out


@pytest.mark.parametrize('label,msg,needle', _bad_messages(), ids=[b[0] for b in _bad_messages()])
def test_malformed_contact_sets_are_refused_with_a_reason(label, msg, needle):
    with pytest.raises(InvalidContactsError, match=None) as info:
        ros_convert.pose_array_to_contacts(msg, 'base_link', 3)
    assert needle in str(info.value), str(info.value)


def test_contour_conversion_and_refusals():
    square = np.array([[0.3, 0.0], [0.3, 0.05], [0.35, 0.05], [0.35, 0.0]])  # clockwise
    msg = ros_convert.contour_to_polygon(square, 'base_link', STAMP)
    assert ros_convert.stamp_key(msg.header.stamp) == 12_345_678_901
    poly = ros_convert.polygon_to_contour(msg)
    assert np.allclose(poly, square[::-1], atol=1e-7)  # checked: counter-clockwise; Point32 is float32
    msg.header.frame_id = 'odom'
    with pytest.raises(InvalidContactsError, match="frame 'odom'"):
        ros_convert.polygon_to_contour(msg)
    msg.header.frame_id = 'base_link'
    msg.polygon.points = msg.polygon.points[:2]
    with pytest.raises(InvalidContactsError, match='at least 3'):
        ros_convert.polygon_to_contour(msg)
    msg.polygon.points = [Point32(x=0.0, y=0.0), Point32(x=1.0, y=1.0), Point32(x=2.0, y=2.0)]
    with pytest.raises(InvalidContactsError, match='no area'):
        ros_convert.polygon_to_contour(msg)
    msg.polygon.points = [Point32(x=0.0, y=0.0), Point32(x=float('nan'), y=1.0), Point32(x=2.0, y=0.0)]
    with pytest.raises(InvalidContactsError, match='NaN'):
        ros_convert.polygon_to_contour(msg)


def test_joint_state_to_dict():
    names = list(ROBOT.joint_names)
    msg = JointState(name=['finger_3_abduction'] + names[::-1], position=[9.0] + list(range(len(names)))[::-1])
    values = ros_convert.joint_state_to_dict(msg, ROBOT.joint_names)
    assert values == {n: float(i) for i, n in enumerate(names)}
    with pytest.raises(GraspIKError, match='lacks the robot joints'):
        ros_convert.joint_state_to_dict(JointState(name=names[:3], position=[0.0] * 3), ROBOT.joint_names)
    with pytest.raises(GraspIKError, match='names but'):
        ros_convert.joint_state_to_dict(JointState(name=names, position=[0.0]), ROBOT.joint_names)
    with pytest.raises(GraspIKError, match='NaN'):
        ros_convert.joint_state_to_dict(JointState(name=names, position=[math.nan] * len(names)),
                                        ROBOT.joint_names)


def test_result_messages(tmp_path):
    from grasp_ik_ros.core.database import ExampleDatabase

    examples = demo.synthetic_examples(ROBOT, 20, seed=1)
    solver = GraspSolver(ROBOT, ExampleDatabase(examples, joint_names=ROBOT.joint_names))
    cs = examples[3].contacts
    square = cs.points.mean(axis=0) + 0.2 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    cs = ContactSet.create(cs.points, cs.normals, contour=square)
    result = solver.solve(cs.permuted([0, 1, 2]))
    if not result.success:  # the made-up contour may collide; the markers need a solved grasp
        cs = examples[3].contacts
        result = solver.solve(cs)
    assert result.success, result.reason
    js = ros_convert.result_to_joint_state(result, STAMP)
    assert list(js.name) == list(ROBOT.joint_names)
    assert list(js.position) == list(result.positions)
    assert (js.header.stamp.sec, js.header.stamp.nanosec) == (12, 345678901)
    assert js.header.stamp is not STAMP
    asg = ros_convert.assignment_to_msg(result.assignment)
    assert list(asg.data) == list(result.assignment)
    assert asg.layout.dim[0].label == 'finger' and asg.layout.dim[0].size == 3 and asg.layout.dim[0].stride == 3
    assert asg.layout.data_offset == 0
    assert ros_convert.assignment_from_msg(asg) == result.assignment
    markers = result_to_markers(result, ROBOT, cs, STAMP)
    assert markers.markers[0].action == Marker.DELETEALL
    namespaces = {m.ns for m in markers.markers[1:]}
    assert {'grasp_ik/contacts', 'grasp_ik/normals', 'grasp_ik/fingers', 'grasp_ik/palm', 'grasp_ik/arm'} <= namespaces
    if cs.contour is not None:
        assert 'grasp_ik/contour' in namespaces
    for m in markers.markers:
        assert m.header.frame_id == 'base_link'
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (12, 345678901)
    fingers = next(m for m in markers.markers if m.ns == 'grasp_ik/fingers')
    tips = np.array([[p.x, p.y] for p in fingers.points[1::2]])
    assert np.allclose(tips, cs.points[list(result.assignment)], atol=1e-6)  # the fingertips are on the contacts
    normals = [m for m in markers.markers if m.ns == 'grasp_ik/normals']
    assert len(normals) == 3 and all(m.type == Marker.ARROW and len(m.points) == 2 for m in normals)


def test_stamp_helpers():
    assert ros_convert.stamp_to_seconds(Time()) is None
    assert ros_convert.format_stamp(STAMP) == '12.345678901'
    t = ros_convert.seconds_to_stamp(3.5)
    assert (t.sec, t.nanosec) == (3, 500000000)
    assert ros_convert.stamp_key(ros_convert.seconds_to_stamp(None)) == 0
    assert isinstance(PoseArray(), PoseArray)
