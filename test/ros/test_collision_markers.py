"""Collision geometry in the markers (links red in collision) and obstacles from a MarkerArray."""

import numpy as np
from visualization_msgs.msg import Marker, MarkerArray

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.result import SolveResult
from grasp_ik_ros.messages import obstacles_from_marker_array
from grasp_ik_ros.robots.urdf.examples import example_robot
from grasp_ik_ros.ros.markers import COLLISION_COLOUR, LINK_COLOUR, result_to_markers


def _panda_result(red=()):
    robot = example_robot('panda')
    q = robot.home()
    tips = robot.fingertips(q)
    contacts = ContactSet.create(tips.points, -tips.pressing, frame_id=robot.base_frame, spatial=True)
    result = SolveResult(True, '', (0, 1), robot.joint_names, tuple(q), tips.points, 0.0,
                         stats={'collision': {'links_in_collision': list(red)}}, finger_names=robot.finger_names)
    return robot, q, contacts, result


def test_links_are_drawn_where_the_check_places_them_and_red_in_collision():
    robot, q, contacts, result = _panda_result(red=('panda_hand',))
    from builtin_interfaces.msg import Time

    array = result_to_markers(result, robot, contacts, stamp=Time(sec=1, nanosec=0))
    links = [m for m in array.markers if m.ns == 'grasp_ik/links']
    assert len(links) == len(robot.collision.geometries)
    placed = robot.collision.placements(q)
    for m, pose, geometry in zip(links, placed, robot.collision.geometries):
        assert m.text == geometry.link
        x, y, z, w = m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w
        rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        assert np.allclose(rot, pose[:3, :3], atol=1e-9)
        assert np.allclose([m.pose.position.x, m.pose.position.y, m.pose.position.z], pose[:3, 3], atol=1e-12)
        colour = (m.color.r, m.color.g, m.color.b, m.color.a)
        want = COLLISION_COLOUR if geometry.link == 'panda_hand' else LINK_COLOUR
        assert np.allclose(colour, want, atol=1e-6), geometry.link
        if m.type == Marker.TRIANGLE_LIST:
            assert len(m.points) % 3 == 0 and m.points
    assert any(m.type == Marker.CUBE for m in links)  # the finger pads are boxes


def _marker(kind, ns, mid, scale, frame='panda_link0', position=(0.5, 0.0, 0.1), action=Marker.ADD):
    m = Marker(ns=ns, id=mid, type=kind, action=action)
    m.header.frame_id = frame
    m.scale.x, m.scale.y, m.scale.z = scale
    m.pose.position.x, m.pose.position.y, m.pose.position.z = position
    m.pose.orientation.w = 1.0
    return m


def test_obstacle_markers_a_bad_one_refused_with_its_reason_the_others_kept():
    array = MarkerArray(markers=[
        _marker(Marker.CUBE, 'table', 0, (1.0, 1.0, 0.02)),
        _marker(Marker.CYLINDER, 'post', 1, (0.1, 0.1, 0.5)),
        _marker(Marker.SPHERE, 'ball', 2, (0.1, 0.2, 0.3)),
        _marker(Marker.CUBE, 'flat', 3, (1.0, 0.0, 0.02)),
        _marker(Marker.CUBE, 'elsewhere', 4, (1.0, 1.0, 1.0), frame='world'),
        _marker(Marker.ARROW, 'arrow', 5, (1.0, 1.0, 1.0)),
        _marker(Marker.CYLINDER, 'oval', 6, (0.1, 0.2, 0.5)),
        _marker(Marker.CUBE, 'gone', 7, (1.0, 1.0, 1.0), action=Marker.DELETE),
    ])
    shapes, names, refused = obstacles_from_marker_array(array, 'panda_link0')
    assert names == ('table/0', 'post/1', 'ball/2')
    assert np.allclose(shapes[0].bounds, [[0.0, -0.5, 0.09], [1.0, 0.5, 0.11]])
    assert abs(shapes[1].volume - np.pi * 0.05 ** 2 * 0.5) < 0.05 * shapes[1].volume
    assert len(refused) == 4 and all('\n' not in r for r in refused)
    assert 'flat/3' in refused[0] and 'scale' in refused[0]
    assert 'elsewhere/4' in refused[1] and "frame 'world'" in refused[1]
    assert 'arrow/5' in refused[2] and 'CUBE' in refused[2]
    assert 'oval/6' in refused[3] and 'scale.x = scale.y' in refused[3]
    robot = example_robot('panda')
    found = robot.collision.check(robot.home(), obstacles=shapes, names=names, clearance=False).collisions
    assert all(h.second in names for h in found)
